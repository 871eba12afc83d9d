//! Where a tower stands in its cluster. Conductors hang from a tower into its
//! cluster and run tens of metres from it, bushes grow into its base and trees
//! as tall as a pole stand a few metres from it, so the mean or median of the
//! cluster is pulled off the tower, and a column of the cluster that merely
//! covers the most heights may be a tree's crown. What only the tower does is
//! fit the map's profile (`profile.rs`): at each height its points lie within
//! the reach of a model of that height, and the ring just beyond is clear. A
//! crown fills that ring, a wire or a bush crosses it at a few heights only.

use super::profile::Widened;
use crate::msg::PointXYZI;

/// Horizontal cell of the axis search, m.
const CELL_M: f32 = 0.25;
/// Clusters that would need more cells are searched on a coarser grid (ground
/// clutter hundreds of metres across).
const MAX_CELLS: usize = 1 << 14;
/// Height slices of the search, m; at most `MAX_SLICES` (towers up to 128 m).
const SLICE_M: f32 = 1.0;
const MAX_SLICES: usize = 128;
/// Width of the ring beyond the profile that must be clear at a height for the
/// tower to fit there, m, and the share of the points inside it may hold: a
/// wire or a bush crosses it, a crown's edge fills it.
const RING_M: f32 = 1.0;
const RING_SHARE: u32 = 2;

/// The search's buffers, kept between clusters.
#[derive(Debug, Default)]
pub struct AxisScratch {
    /// Per slice, a summed-area table of point counts over the grid.
    sums: Vec<u32>,
    /// Per slice, the profile's reach and the ring's outer edge, in cells.
    reach: Vec<(usize, usize)>,
    slices: Vec<(i32, f32, f32)>,
    medians: Vec<f32>,
}

/// Where a tower stands: its vertical axis and the height its profile is
/// measured from (the cluster's lowest point).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    pub xy: [f32; 2],
    pub base_z: f32,
}

impl Axis {
    /// Whether `p` lies within the widened profile's reach at its height.
    pub fn holds(&self, p: &PointXYZI, profile: &Widened) -> bool {
        let r = profile.reach(p.z - self.base_z);
        (p.x - self.xy[0]).powi(2) + (p.y - self.xy[1]).powi(2) <= r * r
    }
}

/// The axis of the cluster `idx` of `points` that `profile` fits at the most
/// heights, refined to the balanced centre of the points it holds; `None` for
/// an empty cluster.
pub fn tower_axis(
    points: &[PointXYZI],
    idx: &[u32],
    profile: &Widened,
    scratch: &mut AxisScratch,
) -> Option<Axis> {
    let (lo, hi) = super::bounds(idx.iter().map(|&i| points[i as usize].xyz()))?;
    let base_z = lo[2];
    let mut cell = CELL_M;
    let dims = |cell: f32| {
        (
            ((hi[0] - lo[0]) / cell) as usize + 1,
            ((hi[1] - lo[1]) / cell) as usize + 1,
        )
    };
    while dims(cell).0 * dims(cell).1 > MAX_CELLS {
        cell *= 2.0;
    }
    let (nx, ny) = dims(cell);
    let nz = (((hi[2] - lo[2]) / SLICE_M) as usize + 1).min(MAX_SLICES);
    // Summed-area tables, one row and column of zeros ahead of each.
    let (w, h) = (nx + 1, ny + 1);
    let sums = &mut scratch.sums;
    sums.clear();
    sums.resize(w * h * nz, 0);
    for &i in idx {
        let p = &points[i as usize];
        let cx = (((p.x - lo[0]) / cell) as usize).min(nx - 1);
        let cy = (((p.y - lo[1]) / cell) as usize).min(ny - 1);
        let k = (((p.z - lo[2]) / SLICE_M) as usize).min(nz - 1);
        sums[k * w * h + (cy + 1) * w + cx + 1] += 1;
    }
    for table in sums.chunks_exact_mut(w * h) {
        for y in 1..h {
            for x in 1..w {
                table[y * w + x] +=
                    table[y * w + x - 1] + table[(y - 1) * w + x] - table[(y - 1) * w + x - 1];
            }
        }
    }
    // Points of slice `table` in the square of cells `cx, cy` +- `r`.
    let count = |table: &[u32], cx: usize, cy: usize, r: usize| {
        let (x0, y0) = (cx.saturating_sub(r), cy.saturating_sub(r));
        let (x1, y1) = ((cx + r + 1).min(nx), (cy + r + 1).min(ny));
        table[y1 * w + x1] + table[y0 * w + x0] - table[y0 * w + x1] - table[y1 * w + x0]
    };
    // Each slice's reach and ring, in cells.
    scratch.reach.clear();
    scratch.reach.extend((0..nz).map(|k| {
        let r = profile.reach((k as f32 + 0.5) * SLICE_M);
        (
            (r / cell).round() as usize,
            ((r + RING_M) / cell).round() as usize,
        )
    }));
    // The most heights fitted; of those, the clearest ring (the tower centred
    // in its profile, not at the edge of it).
    let mut best = ((0u32, std::cmp::Reverse(u32::MAX)), 0usize, 0usize);
    for cy in 0..ny {
        for cx in 0..nx {
            let (mut fitted, mut ring) = (0u32, 0u32);
            for (table, &(r_in, r_out)) in sums.chunks_exact(w * h).zip(&scratch.reach) {
                let inside = count(table, cx, cy, r_in);
                let around = count(table, cx, cy, r_out) - inside;
                if inside > 0 && around * RING_SHARE <= inside {
                    fitted += 1;
                    ring += around;
                }
            }
            let fit = (fitted, std::cmp::Reverse(ring));
            if fit > best.0 {
                best = (fit, cx, cy);
            }
        }
    }
    let (_, cx, cy) = best;
    let found = Axis {
        xy: [
            lo[0] + (cx as f32 + 0.5) * cell,
            lo[1] + (cy as f32 + 0.5) * cell,
        ],
        base_z,
    };
    let held = idx
        .iter()
        .copied()
        .filter(|&i| found.holds(&points[i as usize], profile));
    let xy = balanced_centre(points, held, scratch)?;
    Some(Axis { xy, base_z })
}

/// Where the points of `idx` stand, horizontally, with every height slice
/// weighing the same: the median over slices of each slice's median. A bush at a
/// pole's foot fills a few slices with many points, a wire one or two; the tower
/// fills all of them, so its axis wins where the mean would be pulled metres off.
pub fn balanced_centre(
    points: &[PointXYZI],
    idx: impl Iterator<Item = u32>,
    scratch: &mut AxisScratch,
) -> Option<[f32; 2]> {
    let AxisScratch {
        slices, medians, ..
    } = scratch;
    slices.clear();
    slices.extend(idx.map(|i| {
        let p = &points[i as usize];
        ((p.z / SLICE_M).floor() as i32, p.x, p.y)
    }));
    slices.sort_unstable_by_key(|s| s.0);
    let mut centre = [0.0; 2];
    for (axis, out) in centre.iter_mut().enumerate() {
        medians.clear();
        for run in slices.chunk_by_mut(|a, b| a.0 == b.0) {
            let at = run.len() / 2;
            let key = |s: &(i32, f32, f32)| if axis == 0 { s.1 } else { s.2 };
            run.select_nth_unstable_by(at, |a, b| key(a).total_cmp(&key(b)));
            medians.push(key(&run[at]));
        }
        if medians.is_empty() {
            return None;
        }
        let at = medians.len() / 2;
        medians.select_nth_unstable_by(at, f32::total_cmp);
        *out = medians[at];
    }
    Some(centre)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::profile::Profile;

    /// A 20 m mast at (3, 4), 0.3 m thick, as a model.
    fn mast(at: [f32; 2]) -> Vec<PointXYZI> {
        (0..100)
            .flat_map(|k| {
                let z = k as f32 * 0.2;
                [0.0f32, 0.3].map(|d| PointXYZI::new(at[0] + d, at[1], z, 0.0))
            })
            .collect()
    }

    /// The axis of all of `pts` as the mast's profile, 1 m wider, finds it.
    fn mast_axis(pts: &[PointXYZI]) -> Axis {
        let profile = Profile::of(&mast([0.0, 0.0]));
        let idx: Vec<u32> = (0..pts.len() as u32).collect();
        let widened = profile.widened(0.0, 1.0);
        tower_axis(pts, &idx, &widened, &mut AxisScratch::default()).unwrap()
    }

    #[test]
    fn the_axis_is_the_mast_not_the_middle_of_its_wires() {
        let mut pts = mast([3.0, 4.0]);
        // A 60 m wire from it to one side, denser than it.
        for k in 0..600 {
            pts.push(PointXYZI::new(3.0 + k as f32 * 0.1, 4.0, 18.0, 0.0));
        }
        let axis = mast_axis(&pts);
        let [x, y] = axis.xy;
        assert!((x - 3.15).abs() <= 0.2 && (y - 4.0).abs() <= 0.2, "{x} {y}");
        assert_eq!(axis.base_z, 0.0);
    }

    #[test]
    fn the_axis_is_the_pole_not_the_tree_as_tall_beside_it() {
        let mut pts = mast([0.0, 0.0]);
        // A crown 5 m across from 2 m to 22 m high, 2 m east of the pole:
        // ten times its points, in every height slice.
        let mut k = 0u32;
        while pts.len() < 2200 {
            k += 1;
            let (a, b, c) = (k as f32 * 0.618, k as f32 * 0.414, k as f32 * 0.732);
            let (u, v, z) = (a.fract() - 0.5, b.fract() - 0.5, c.fract());
            pts.push(PointXYZI::new(4.5 + 5.0 * u, 5.0 * v, 2.0 + 20.0 * z, 0.0));
        }
        let axis = mast_axis(&pts);
        let [x, y] = axis.xy;
        assert!(x.hypot(y) < 0.5, "{x} {y}");
    }

    #[test]
    fn the_balanced_centre_is_the_pole_not_the_bush_at_its_foot() {
        let mut pts: Vec<PointXYZI> = (0..150)
            .map(|k| PointXYZI::new(2.0, -1.0, k as f32 * 0.1, 0.0))
            .collect();
        // 1,000 bush points 1.5-2.5 m east of it, up to 2 m high: the mean would
        // lie 1.7 m east.
        for k in 0..1000 {
            let a = k as f32 * 0.37;
            let r = 1.5 + (k % 10) as f32 * 0.1;
            pts.push(PointXYZI::new(
                2.0 + r,
                -1.0 + 0.5 * a.sin(),
                (k % 20) as f32 * 0.1,
                0.0,
            ));
        }
        let c = balanced_centre(&pts, 0..pts.len() as u32, &mut AxisScratch::default()).unwrap();
        assert!(
            (c[0] - 2.0).abs() < 0.05 && (c[1] + 1.0).abs() < 0.05,
            "{c:?}"
        );
    }
}
