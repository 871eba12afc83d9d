//! Exact nearest-neighbour lookup in a fixed cloud (a tower model) for queries
//! near it: a grid whose every cell lists the only points that can be nearest to
//! a location inside it. ICP asks tens of thousands of these per scan, most of them
//! while the cluster is still far from its fit, where a k-d tree backtracks through
//! many leaves; here a query reads one short list.
//!
//! A cell with centre c and half-diagonal h, whose nearest point is at d_c from c:
//! any location q in it has a point within d_c + h, so a point farther than
//! d_c + 2h from c is never nearest to q. A cell with d_c - h beyond the reach has
//! no point within the reach of any location in it, and lists nothing.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use super::bounds;

/// Edge of a grid cell, m: smaller cells list fewer points each, but more cells
/// cost memory and build time.
const CELL_M: f32 = 0.5;
/// Grids larger than this are not built (a large outdoor frame): the tree serves.
const MAX_CELLS: usize = 1 << 21;
/// Slack on the listing radius against f32 rounding, m.
const SLACK_M: f32 = 1e-3;

pub struct NearestGrid {
    origin: [f32; 3],
    dims: [usize; 3],
    reach2: f32,
    /// Per cell, the range of `listed` that holds its points.
    spans: Vec<(u32, u32)>,
    listed: Vec<u32>,
}

/// What a lookup found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lookup {
    /// The nearest point, as (index, squared distance).
    Nearest(usize, f32),
    /// No point within the grid's reach.
    Beyond,
}

impl NearestGrid {
    /// The grid over `points` (indexed by `tree`) for queries up to `reach_m` from
    /// them; `None` when that grid would be too large.
    pub fn new(points: &[[f32; 3]], tree: &ImmutableKdTree<f32, 3>, reach_m: f32) -> Option<Self> {
        let (lo, hi) = bounds(points.iter().copied())?;
        let origin = lo.map(|v| v - reach_m);
        let dims = [0, 1, 2].map(|a| ((hi[a] - lo[a] + 2.0 * reach_m) / CELL_M) as usize + 1);
        let cells = dims.iter().try_fold(1usize, |n, &d| n.checked_mul(d))?;
        if cells > MAX_CELLS {
            return None;
        }
        let h = CELL_M * 3f32.sqrt() / 2.0;
        let mut spans = Vec::with_capacity(cells);
        let mut listed = Vec::new();
        for iz in 0..dims[2] {
            for iy in 0..dims[1] {
                for ix in 0..dims[0] {
                    let c = [ix, iy, iz].map(|i| i as f32 + 0.5);
                    let c = [0, 1, 2].map(|a| origin[a] + c[a] * CELL_M);
                    let start = listed.len() as u32;
                    let nn = tree
                        .query(&c)
                        .nearest_one::<SquaredEuclidean<f32>>()
                        .execute();
                    let d = nn.distance.sqrt();
                    if d - h <= reach_m {
                        let r = d + 2.0 * h + SLACK_M;
                        let within = tree
                            .query(&c)
                            .within::<SquaredEuclidean<f32>>(r * r)
                            .unsorted()
                            .execute();
                        listed.extend(within.iter().map(|n| n.item));
                    }
                    spans.push((start, listed.len() as u32));
                }
            }
        }
        Some(Self {
            origin,
            dims,
            reach2: reach_m * reach_m,
            spans,
            listed,
        })
    }

    /// Whether lookups answer for a correspondence radius with squared value `r2`.
    pub fn covers(&self, r2: f32) -> bool {
        r2 <= self.reach2
    }

    /// The nearest of `points` (the cloud the grid was built on) to `p`, or that
    /// none is within the reach.
    pub fn nearest(&self, points: &[[f32; 3]], p: &[f32; 3]) -> Lookup {
        let mut cell = 0;
        for a in (0..3).rev() {
            let i = ((p[a] - self.origin[a]) / CELL_M).floor();
            // Outside the grid is farther than the reach from every point; NaN too.
            if !(i >= 0.0 && (i as usize) < self.dims[a]) {
                return Lookup::Beyond;
            }
            cell = cell * self.dims[a] + i as usize;
        }
        let (start, end) = self.spans[cell];
        let mut best = (usize::MAX, f32::INFINITY);
        for &j in &self.listed[start as usize..end as usize] {
            let q = points[j as usize];
            let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
            if d2 < best.1 {
                best = (j as usize, d2);
            }
        }
        if best.0 == usize::MAX {
            Lookup::Beyond
        } else {
            Lookup::Nearest(best.0, best.1)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::Rng;

    #[test]
    fn every_lookup_equals_the_trees_nearest_within_the_reach() {
        let mut rng = Rng::new(3);
        // Thin members, as a lattice tower has: the hard case for the bound.
        let mut points = Vec::new();
        for i in 0..400 {
            let t = i as f32 * 0.05;
            points.push([0.3 * t.sin(), 0.0, t]);
            points.push([2.0, 1.5 * (t * 0.7).cos(), t * 0.5]);
            points.push([rng.uniform() as f32 * 4.0, rng.uniform() as f32 * 4.0, 8.0]);
        }
        let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&points).unwrap();
        let reach = 3.0;
        let grid = NearestGrid::new(&points, &tree, reach).unwrap();
        let (mut near, mut beyond) = (0, 0);
        for _ in 0..20_000 {
            let p = [0, 1, 2].map(|a| {
                let (lo, hi) = [(-5.0, 9.0), (-5.0, 9.0), (-5.0, 25.0)][a];
                lo + (hi - lo) * rng.uniform() as f32
            });
            let nn = tree
                .query(&p)
                .nearest_one::<SquaredEuclidean<f32>>()
                .execute();
            match grid.nearest(&points, &p) {
                Lookup::Nearest(j, d2) => {
                    near += 1;
                    // Equal distance (a tie may name another point).
                    assert!(
                        (d2 - nn.distance).abs() <= 1e-4 * nn.distance.max(1.0),
                        "{p:?}: {j}"
                    );
                }
                Lookup::Beyond => {
                    beyond += 1;
                    assert!(nn.distance > reach * reach, "{p:?}: {} within", nn.distance);
                }
            }
        }
        assert!(
            near > 3_000 && beyond > 3_000,
            "{near} near, {beyond} beyond"
        );
    }

    #[test]
    fn a_cloud_too_large_for_a_grid_gets_none_and_nan_or_far_is_beyond() {
        let far: Vec<[f32; 3]> = (0..100)
            .map(|i| [i as f32 * 100.0, i as f32 * 100.0, 0.0])
            .collect();
        let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&far).unwrap();
        assert!(NearestGrid::new(&far, &tree, 3.0).is_none());
        let near = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&near).unwrap();
        let grid = NearestGrid::new(&near, &tree, 3.0).unwrap();
        assert_eq!(grid.nearest(&near, &[f32::NAN, 0.0, 0.0]), Lookup::Beyond);
        assert_eq!(grid.nearest(&near, &[0.0, 0.0, 5.0]), Lookup::Beyond);
        assert!(matches!(
            grid.nearest(&near, &[0.9, 0.1, 0.0]),
            Lookup::Nearest(1, _)
        ));
    }
}
