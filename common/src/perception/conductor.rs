//! Conductors and earth wires hanging from a tower: thin, long, near-horizontal
//! catenaries. A point is wire-like when its neighbourhood is a line (one
//! principal direction holds nearly all the spread) that runs near the
//! horizontal; wire-like points joined into a run longer than any member between
//! two nodes of a lattice are a wire. A lattice member is a line too, but its
//! nodes, where braces meet it every metre or two, are not: the tower's members
//! break into short runs, while a wire runs on past the tower.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use super::cluster::{euclidean_clusters, ClusterParams};
use super::pca::pca;
use crate::msg::PointXYZI;

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ConductorParams {
    /// Neighbourhood radius of the line test, m: about a lattice's node spacing,
    /// and wide enough that a bundle of sub-conductors (0.4-0.5 m apart) is still
    /// a line.
    pub radius_m: f32,
    /// Share of the spread along the main direction, (l1 - l2) / l1.
    pub min_linearity: f32,
    /// Steepest slope of a wire, deg (a catenary near its support).
    pub max_slope_deg: f32,
    /// Shortest wire run, m: longer than a lattice member between two nodes.
    pub min_length_m: f32,
}

impl Default for ConductorParams {
    fn default() -> Self {
        Self {
            radius_m: 1.5,
            min_linearity: 0.8,
            max_slope_deg: 30.0,
            min_length_m: 8.0,
        }
    }
}

/// Which points of `points` are on a wire.
pub fn conductor_mask(points: &[PointXYZI], params: &ConductorParams) -> Vec<bool> {
    let xyz: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let mut mask = vec![false; points.len()];
    if xyz.len() < 3 || xyz.iter().flatten().any(|v| !v.is_finite()) {
        return mask;
    }
    let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(&xyz) else {
        return mask;
    };
    let r2 = params.radius_m * params.radius_m;
    let max_z = params.max_slope_deg.to_radians().sin() as f64;
    let mut near = Vec::new();
    let wire_like: Vec<u32> = (0..xyz.len())
        .filter(|&i| {
            near.clear();
            tree.query(&xyz[i])
                .within::<SquaredEuclidean<f32>>(r2)
                .unsorted()
                .visit(|nb| near.push(nb.item));
            if near.len() < 4 {
                return false;
            }
            let Some(shape) = pca(points, &near) else {
                return false;
            };
            let [l1, l2, _] = shape.eigenvalues.map(f64::from);
            l1 > 0.0
                && (l1 - l2) / l1 >= params.min_linearity as f64
                && (shape.main_axis[2] as f64).abs() <= max_z
        })
        .map(|i| i as u32)
        .collect();
    let runs_of: Vec<PointXYZI> = wire_like.iter().map(|&i| points[i as usize]).collect();
    let runs = euclidean_clusters(
        &runs_of,
        &ClusterParams {
            tolerance_m: params.radius_m,
            min_points: 2,
            max_points: usize::MAX,
            ..Default::default()
        },
    );
    for run in runs.iter() {
        let Some((lo, hi)) = super::bounds(run.iter().map(|&k| runs_of[k as usize].xyz())) else {
            continue;
        };
        if (hi[0] - lo[0]).hypot(hi[1] - lo[1]) >= params.min_length_m {
            for &k in run {
                mask[wire_like[k as usize] as usize] = true;
            }
        }
    }
    mask
}

/// `points` without the wires [`conductor_mask`] finds, with default parameters.
pub fn without_conductors(points: &[PointXYZI]) -> Vec<PointXYZI> {
    let mask = conductor_mask(points, &ConductorParams::default());
    points
        .iter()
        .zip(&mask)
        .filter(|(_, &wire)| !wire)
        .map(|(p, _)| *p)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_sagging_wire_is_cut_and_a_braced_mast_is_kept() {
        let mut pts = Vec::new();
        // A mast: four legs 1 m apart with X braces every metre, 20 m tall.
        for k in 0..200 {
            let z = k as f32 * 0.1;
            for (x, y) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
                pts.push(PointXYZI::new(x, y, z, 0.0));
            }
            let f = (k % 10) as f32 / 10.0;
            pts.push(PointXYZI::new(f, 0.0, z.floor() + f, 0.0));
            pts.push(PointXYZI::new(0.0, f, z.floor() + f, 0.0));
        }
        let mast = pts.len();
        // A catenary from the top, 40 m long, 0.2 m point spacing.
        for k in 0..200 {
            let x = 1.2 + k as f32 * 0.2;
            pts.push(PointXYZI::new(x, 0.5, 19.0 - 0.002 * x * x, 0.0));
        }
        let mask = conductor_mask(&pts, &ConductorParams::default());
        let cut_wire = mask[mast..].iter().filter(|&&w| w).count();
        let cut_mast = mask[..mast].iter().filter(|&&w| w).count();
        assert!(cut_wire >= 190, "{cut_wire} of 200 wire points cut");
        assert!(
            cut_mast <= mast / 100,
            "{cut_mast} of {mast} mast points cut"
        );
    }
}
