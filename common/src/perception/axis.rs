//! Where a tower stands in its cluster: the vertical axis around which the
//! cluster's points cover the most heights. Conductors hang from a tower into its
//! cluster and run tens of metres from it, and vegetation grows into its base, so
//! the mean or median of the cluster is pulled off the tower; but in any column a
//! few metres wide a wire covers a metre or two of height, a bush the lowest few,
//! and only the tower covers the heights from its base to its top.

use crate::msg::PointXYZI;

/// Horizontal cell of the height-coverage grid, m.
const CELL_M: f32 = 1.0;
/// Half width of the column judged around each cell, in cells: the top of a
/// tower's body is a metre or two across, its base up to twenty.
const WINDOW_CELLS: i64 = 2;
/// Height slices of the coverage masks, m (128 slices: towers up to 128 m).
const SLICE_M: f32 = 1.0;
/// Grids larger than this fall back to a coarser cell (a cluster of ground
/// clutter hundreds of metres across).
const MAX_CELLS: usize = 1 << 18;

/// The grid's buffers, kept between clusters.
#[derive(Debug, Default)]
pub struct AxisScratch {
    masks: Vec<u128>,
    slices: Vec<(i32, f32, f32)>,
    medians: Vec<f32>,
}

/// The horizontal position (x, y) of the cluster `idx` of `points` whose column
/// covers the most height slices; `None` for an empty cluster.
pub fn tower_axis(
    points: &[PointXYZI],
    idx: &[u32],
    scratch: &mut AxisScratch,
) -> Option<[f32; 2]> {
    let (lo, hi) = super::bounds(idx.iter().map(|&i| points[i as usize].xyz()))?;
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
    let masks = &mut scratch.masks;
    masks.clear();
    masks.resize(nx * ny, 0);
    for &i in idx {
        let p = &points[i as usize];
        let cx = ((p.x - lo[0]) / cell) as usize;
        let cy = ((p.y - lo[1]) / cell) as usize;
        let slice = (((p.z - lo[2]) / SLICE_M) as u32).min(127);
        masks[cy.min(ny - 1) * nx + cx.min(nx - 1)] |= 1u128 << slice;
    }
    let mut best = (0u32, 0usize, 0usize);
    for cy in 0..ny {
        for cx in 0..nx {
            if masks[cy * nx + cx] == 0 {
                continue;
            }
            let mut column = 0u128;
            for dy in -WINDOW_CELLS..=WINDOW_CELLS {
                for dx in -WINDOW_CELLS..=WINDOW_CELLS {
                    let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                    if x >= 0 && y >= 0 && (x as usize) < nx && (y as usize) < ny {
                        column |= masks[y as usize * nx + x as usize];
                    }
                }
            }
            let covered = column.count_ones();
            if covered > best.0 {
                best = (covered, cx, cy);
            }
        }
    }
    let (_, cx, cy) = best;
    Some([
        lo[0] + (cx as f32 + 0.5) * cell,
        lo[1] + (cy as f32 + 0.5) * cell,
    ])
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

    #[test]
    fn the_axis_is_the_mast_not_the_middle_of_its_wires() {
        let mut pts = Vec::new();
        // A 20 m mast at (3, 4) and a 60 m wire from it to one side, denser than it.
        for k in 0..100 {
            pts.push(PointXYZI::new(3.0, 4.0, k as f32 * 0.2, 0.0));
        }
        for k in 0..600 {
            pts.push(PointXYZI::new(3.0 + k as f32 * 0.1, 4.0, 18.0, 0.0));
        }
        let idx: Vec<u32> = (0..pts.len() as u32).collect();
        let [x, y] = tower_axis(&pts, &idx, &mut AxisScratch::default()).unwrap();
        assert!((x - 3.0).abs() <= 1.0 && (y - 4.0).abs() <= 1.0, "{x} {y}");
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
