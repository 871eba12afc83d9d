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
        let top = points.iter().map(|p| p.z).fold(0.0, f32::max);
        let n = (top / SLICE_M) as usize + 1;
        let mut own = vec![0.0f32; n];
        for p in points.iter().filter(|p| p.z >= 0.0) {
            let k = ((p.z / SLICE_M) as usize).min(n - 1);
            own[k] = own[k].max(p.x.hypot(p.y));
        }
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
        let k = (z / SLICE_M + DILATE_SLICES as f32).floor();
        (k >= 0.0)
            .then(|| self.reach_m.get(k as usize).copied())
            .flatten()
    }

    /// Whether a point of the tower frame lies within `margin_m` of the profile.
    pub fn contains(&self, p: [f64; 3], margin_m: f32) -> bool {
        self.reach_at(p[2] as f32)
            .is_some_and(|r| p[0].hypot(p[1]) <= (r + margin_m) as f64)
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
    }
}
