//! pylonloc's own procedural lattice transmission tower: four tapered corner legs,
//! horizontal rings, X-bracing on every face, two levels of truss cross-arms. The
//! output (points sampled along every member) is the model file in `models/`.

use super::geometry::V3;
use super::tower_model::TowerModel;

#[derive(Debug, Clone, PartialEq)]
pub struct LatticeParams {
    pub height_m: f32,
    pub base_half_width_m: f32,
    pub top_half_width_m: f32,
    /// Height where the body stops tapering and the peak begins.
    pub waist_m: f32,
    pub ring_spacing_m: f32,
    /// (height, half span) of each cross-arm level.
    pub arms: Vec<(f32, f32)>,
    pub point_spacing_m: f32,
    pub member_radius_m: f32,
}

impl Default for LatticeParams {
    fn default() -> Self {
        Self {
            height_m: 24.0,
            base_half_width_m: 2.2,
            top_half_width_m: 0.6,
            waist_m: 20.0,
            ring_spacing_m: 2.0,
            arms: vec![(12.0, 7.0), (17.0, 5.0)],
            point_spacing_m: 0.12,
            member_radius_m: 0.06,
        }
    }
}

pub fn generate(p: &LatticeParams) -> TowerModel {
    let mut members: Vec<(V3, V3)> = Vec::new();
    let half = |z: f32| {
        if z <= p.waist_m {
            p.base_half_width_m + (p.top_half_width_m - p.base_half_width_m) * z / p.waist_m
        } else {
            p.top_half_width_m
        }
    };
    let corners = |z: f32| {
        let h = half(z);
        [
            V3::new(h, h, z),
            V3::new(-h, h, z),
            V3::new(-h, -h, z),
            V3::new(h, -h, z),
        ]
    };
    let rings = (p.waist_m / p.ring_spacing_m).round() as usize;
    for r in 0..rings {
        let (z0, z1) = (
            r as f32 * p.ring_spacing_m,
            (r + 1) as f32 * p.ring_spacing_m,
        );
        let (lo, hi) = (corners(z0), corners(z1));
        for i in 0..4 {
            let j = (i + 1) % 4;
            members.push((lo[i], hi[i])); // leg
            members.push((hi[i], hi[j])); // ring
            members.push((lo[i], hi[j])); // X-bracing
            members.push((lo[j], hi[i]));
        }
    }
    // The peak above the waist.
    let top = corners(p.waist_m);
    let apex = V3::new(0.0, 0.0, p.height_m);
    for c in top {
        members.push((c, apex));
    }
    let mut attach = Vec::new();
    for &(z, span) in &p.arms {
        let h = half(z);
        for side in [1.0f32, -1.0] {
            let tip = V3::new(0.0, side * span, z);
            let (b0, b1) = (V3::new(h, side * h, z), V3::new(-h, side * h, z));
            let t0 = V3::new(0.0, side * h, z + 1.5);
            members.push((b0, tip));
            members.push((b1, tip));
            members.push((t0, tip));
            members.push((b0, t0));
            members.push((b1, t0));
            // Diagonals of the arm truss.
            let steps = ((span - h) / 1.5).ceil() as usize;
            for k in 1..steps {
                let s = k as f32 / steps as f32;
                let bottom = V3::new(0.0, side * (h + (span - h) * s), z);
                let upper = t0 + (tip - t0) * s;
                members.push((bottom, upper));
            }
            attach.push(tip);
            attach.push(V3::new(0.0, side * (h + (span - h) * 0.55), z));
        }
    }
    let mut points = Vec::new();
    for (a, b) in &members {
        let n = ((b - a).norm() / p.point_spacing_m).ceil().max(1.0) as usize;
        // Exclude the end point: it is the start of the next member.
        for k in 0..n {
            points.push(a + (b - a) * (k as f32 / n as f32));
        }
    }
    // Members are sampled without their far end; the free ends would be missing.
    points.push(apex);
    points.extend(
        p.arms
            .iter()
            .flat_map(|&(z, span)| [V3::new(0.0, span, z), V3::new(0.0, -span, z)]),
    );
    TowerModel {
        lines: Vec::new(),
        line_radius_m: 0.05,
        name: "pylonloc-lattice".into(),
        points,
        disc_radius_m: p.member_radius_m,
        attach,
        symmetry: 2,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lattice_tower_has_its_dimensions_and_is_two_fold_symmetric() {
        let t = generate(&LatticeParams::default());
        assert!((t.height_m() - 24.0).abs() < 1e-4);
        let max_y = t.points.iter().map(|p| p.y.abs()).fold(0.0, f32::max);
        assert!((max_y - 7.0).abs() < 1e-4);
        let max_x = t.points.iter().map(|p| p.x.abs()).fold(0.0, f32::max);
        assert!((max_x - 2.2).abs() < 1e-4);
        // Rotating by 180 deg maps every point onto (close to) another.
        for p in t.points.iter().step_by(37) {
            let q = V3::new(-p.x, -p.y, p.z);
            let nearest = t
                .points
                .iter()
                .map(|r| (r - q).norm())
                .fold(f32::INFINITY, f32::min);
            assert!(nearest < 0.1, "{p:?}");
        }
        assert_eq!(t.attach.len(), 8);
    }
}
