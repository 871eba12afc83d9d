//! A tower's profile: how far it reaches from its vertical axis at each height.
//! Aligned to a cluster, it says which of the cluster's points the tower can
//! explain at all: a bush at the foot of a pole, a tree beside a lattice tower
//! or a conductor beyond the cross-arms lies outside it, though all of them join
//! the tower's cluster. Measured from the model, so it holds for a 15 m pole and
//! a 60 m double-circuit tower alike.

use crate::msg::PointXYZI;

/// Height of a slice, m.
const SLICE_M: f32 = 1.0;
/// Each slice takes the widest reach of this many slices above and below: the
/// prior's height is a few metres off, and a scanned tower's members are not
/// where the model's are to the centimetre.
const DILATE_SLICES: usize = 2;

/// The reach of a model (tower frame: axis at x = y = 0, base at z = 0) by height.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Profile {
    /// Slice k covers heights `(k - DILATE_SLICES) * SLICE_M ..` one slice up.
    reach_m: Vec<f32>,
}

impl Profile {
    pub fn of(points: &[PointXYZI]) -> Self {
        let own = slice_reach(points.iter().map(PointXYZI::xyz));
        let n = own.len();
        // Dilated: slice k of `reach_m` is own slice k - DILATE_SLICES, widened.
        let reach_m = (0..n + 2 * DILATE_SLICES)
            .map(|k| {
                let lo = k.saturating_sub(2 * DILATE_SLICES);
                let hi = k.min(n - 1);
                own.get(lo..=hi)
                    .map_or(0.0, |s| s.iter().copied().fold(0.0, f32::max))
            })
            .collect();
        Self { reach_m }
    }

    /// The model's reach at height `z`, m; `None` above and below it.
    pub fn reach_at(&self, z: f32) -> Option<f32> {
        let k = slice_of(z);
        (k >= 0.0)
            .then(|| self.reach_m.get(k as usize).copied())
            .flatten()
    }

    /// The reach at height `z`, with heights below and above the profile taken
    /// at its lowest and highest slice: where a cluster's base is not the
    /// tower's (a slope, a base out of view) a tower is not cut off, and what
    /// stands above it is still judged, by the reach of its top.
    pub fn reach_clamped(&self, z: f32) -> f32 {
        let k = slice_of(z);
        let last = self.reach_m.len().saturating_sub(1);
        self.reach_m
            .get((k.max(0.0) as usize).min(last))
            .copied()
            .unwrap_or(0.0)
    }

    /// The widest of two profiles at each height: what any of a map's models
    /// can explain.
    pub fn widest(mut self, other: &Profile) -> Self {
        if other.reach_m.len() > self.reach_m.len() {
            self.reach_m.resize(other.reach_m.len(), 0.0);
        }
        for (r, o) in self.reach_m.iter_mut().zip(&other.reach_m) {
            *r = r.max(*o);
        }
        self
    }

    /// This profile widened by `share` of its reach and then `margin_m`.
    pub fn widened(&self, share: f32, margin_m: f32) -> Widened<'_> {
        Widened {
            profile: self,
            share,
            margin_m,
        }
    }

    /// Whether a point of the tower frame lies within `margin_m` of the profile.
    pub fn contains(&self, p: [f64; 3], margin_m: f32) -> bool {
        self.reach_at(p[2] as f32)
            .is_some_and(|r| p[0].hypot(p[1]) <= (r + margin_m) as f64)
    }
}

/// How far points of the tower frame (axis at x = y = 0, base at z = 0) reach
/// from the axis in each slice from the base to the highest of them, undilated.
pub fn slice_reach(points: impl Iterator<Item = [f32; 3]> + Clone) -> Vec<f32> {
    let top = points.clone().map(|p| p[2]).fold(0.0, f32::max);
    let n = (top / SLICE_M) as usize + 1;
    let mut reach = vec![0.0f32; n];
    for p in points.filter(|p| p[2] >= 0.0) {
        let k = ((p[2] / SLICE_M) as usize).min(n - 1);
        reach[k] = reach[k].max(p[0].hypot(p[1]));
    }
    reach
}

/// The index into `reach_m` of height `z` (negative below the profile).
fn slice_of(z: f32) -> f32 {
    (z / SLICE_M + DILATE_SLICES as f32).floor()
}

/// A profile with tolerances: an axis found a little off a lattice tower's
/// centre moves its far side by as much, more at its wide cross-arms than at a
/// pole's thin shaft, so the tolerance grows with the reach; a fixed width
/// beyond a pole would take in the tree a metre from it.
#[derive(Debug, Clone, Copy)]
pub struct Widened<'a> {
    pub profile: &'a Profile,
    /// Fraction of the reach added.
    pub share: f32,
    /// Added after that, m.
    pub margin_m: f32,
}

impl Widened<'_> {
    /// The widened reach at height `z` ([`Profile::reach_clamped`]), m.
    pub fn reach(&self, z: f32) -> f32 {
        self.profile.reach_clamped(z) * (1.0 + self.share) + self.margin_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pole_with_arms_reaches_far_only_near_its_arms() {
        // A 20 m pole, 0.2 m thick, with 3 m arms at 18 m.
        let mut pts: Vec<PointXYZI> = (0..200)
            .map(|k| PointXYZI::new(0.2, 0.0, k as f32 * 0.1, 0.0))
            .collect();
        pts.extend((-30..=30).map(|k| PointXYZI::new(k as f32 * 0.1, 0.0, 18.0, 0.0)));
        let p = Profile::of(&pts);
        assert!((p.reach_at(5.0).unwrap() - 0.2).abs() < 1e-6);
        assert!((p.reach_at(18.5).unwrap() - 3.0).abs() < 1e-6);
        // Two slices either side take the arms' reach, and no farther.
        assert!((p.reach_at(16.0).unwrap() - 3.0).abs() < 1e-6);
        assert!((p.reach_at(15.9).unwrap() - 0.2).abs() < 1e-6);
        assert!(p.reach_at(-1.5).is_some() && p.reach_at(-2.5).is_none());
        assert!(p.reach_at(21.5).is_some() && p.reach_at(23.5).is_none());
        // A bush 1.5 m from the pole is outside; the pole itself is in.
        assert!(!p.contains([1.5, 0.0, 1.0], 1.0));
        assert!(p.contains([0.5, 0.5, 1.0], 1.0));
        assert!(p.contains([2.5, 2.0, 18.0], 1.0));
        // Above and below, the nearest slice's reach.
        assert!((p.reach_clamped(40.0) - 0.2).abs() < 1e-6);
        assert!((p.reach_clamped(-9.0) - 0.2).abs() < 1e-6);
        // Widened by a fifth and 0.5 m: 0.74 m at the shaft, 4.1 m at the arms.
        let w = p.widened(0.2, 0.5);
        assert!((w.reach(5.0) - 0.74).abs() < 1e-6 && (w.reach(18.0) - 4.1).abs() < 1e-6);
    }

    #[test]
    fn the_widest_of_a_pole_and_a_lattice_tower_is_each_ones_reach_where_wider() {
        let pole: Vec<PointXYZI> = (0..150)
            .map(|k| PointXYZI::new(0.3, 0.0, k as f32 * 0.1, 0.0))
            .collect();
        // A 40 m tower narrowing from 5 m at its base to 1 m at its top.
        let tower: Vec<PointXYZI> = (0..400)
            .map(|k| {
                let z = k as f32 * 0.1;
                PointXYZI::new(5.0 - z * 0.1, 0.0, z, 0.0)
            })
            .collect();
        let both = Profile::of(&pole).widest(&Profile::of(&tower));
        assert!((both.reach_at(10.0).unwrap() - 4.2).abs() < 0.05);
        assert!((both.reach_at(38.0).unwrap() - 1.4).abs() < 0.05);
        assert_eq!(both, Profile::of(&tower).widest(&Profile::of(&pole)));
    }
}
