//! Timing the perception stages on scans, one thread, as their goals are stated:
//! the same library calls the filter, segment and icp stages make, without IPC.
//! Shared by `pylonloc bench` and `benches/perception.rs`.

use std::path::Path;
use std::time::Instant;

use crate::msg::{Candidates, PointXYZI, Pose};
use crate::perception::filter::{filter_scan, FilterParams, FilterScratch};
use crate::perception::model::transformed;
use crate::perception::segment::{pack, segment_into, SegmentParams, SegmentScratch, Segmented};
use crate::perception::tower_localizer::{LocalizerParams, TowerLocalizer};
use crate::perception::tower_map::TowerMap;

/// One scan with what the filter and icp stages read from its header.
#[derive(Debug, Clone)]
pub struct TimedScan {
    pub points: Vec<PointXYZI>,
    pub seq: u64,
    /// The reported pose of the sensor (attitude for untilting, prior for icp).
    pub prior: Pose,
}

/// Milliseconds per scan of each stage, and what the stages found.
#[derive(Debug, Clone, Default)]
pub struct StageTimes {
    pub filter_ms: Vec<f64>,
    pub segment_ms: Vec<f64>,
    pub icp_ms: Vec<f64>,
    /// Heap allocations per scan of each stage, as the caller's counter saw them.
    pub filter_allocs: Vec<u64>,
    pub segment_allocs: Vec<u64>,
    pub icp_allocs: Vec<u64>,
    /// Points left after ground removal, summed over the scans.
    pub kept: usize,
    pub clusters: usize,
    pub fixes: usize,
    /// Horizontal extent of the largest cluster of each scan (m).
    pub widest_m: Vec<f64>,
}

/// `n` scans spread evenly over the flight of `scenario`, each the union of
/// `sweeps` consecutive scans (0.1 s apart: a denser cloud of the same scene, as a
/// sensor with more columns or a merge of sweeps gives). Later sweeps are moved
/// into the first one's sensor frame by the true poses, as a motion-compensated
/// merge does: unmoved, a UAV that tilts between them leaves two grounds, and
/// ground removal rightly takes neither for the lowest surface.
pub fn simulated_scans(scenario: &Path, n: u64, sweeps: u64) -> Result<Vec<TimedScan>, String> {
    let sim = crate::sim::load_with_overrides(scenario, &[]).map_err(|e| e.to_string())?;
    let sweeps = sweeps.max(1);
    let step = (sim.scans().saturating_sub(sweeps) / n.max(1)).max(1);
    let per_scan = sim.lidar.points_per_scan();
    let pose = |k: u64| sim.sensor_pose(sim.scan_time(k)).cast::<f64>();
    Ok((0..n.max(1))
        .map(|i| {
            let k = i * step;
            let mut points = vec![PointXYZI::default(); per_scan * sweeps as usize];
            for (j, chunk) in points.chunks_mut(per_scan).enumerate() {
                let later = k + j as u64;
                sim.scan_into(later, chunk);
                if later != k {
                    let moved = transformed(chunk, &(pose(k).inverse() * pose(later)));
                    chunk.copy_from_slice(&moved);
                }
            }
            TimedScan {
                points,
                seq: k,
                prior: Pose::from_isometry(&sim.reported_sensor_pose(sim.scan_time(k))),
            }
        })
        .collect())
}

/// The scans thinned to `points` each (every k-th point, as a sensor with fewer
/// columns or beams sees the scene); scans already that small are kept whole.
pub fn thinned(scans: &[TimedScan], points: usize) -> Vec<TimedScan> {
    scans
        .iter()
        .map(|scan| {
            let own = &scan.points;
            let points = points.min(own.len());
            let stride = own.len() as f64 / points.max(1) as f64;
            TimedScan {
                points: (0..points)
                    .map(|k| own[(k as f64 * stride) as usize])
                    .collect(),
                ..scan.clone()
            }
        })
        .collect()
}

/// Runs filter, segment and icp on every scan in turn and times each. `allocations`
/// reads a process-wide allocation counter (a counting global allocator; `|| 0`
/// without one).
pub fn time_stages(
    scans: &[TimedScan],
    map: TowerMap,
    allocations: &dyn Fn() -> u64,
) -> StageTimes {
    let params = FilterParams::default();
    let segment_params = SegmentParams::default().for_map(map.envelope());
    let mut scratch = FilterScratch::default();
    let mut filtered = Vec::new();
    let mut localizer = TowerLocalizer::new(map, LocalizerParams::default());
    let (mut candidates, mut clusters) = (Candidates::default(), Vec::new());
    let (mut segment_scratch, mut found) = (SegmentScratch::default(), Segmented::default());
    let mut times = StageTimes::default();
    for scan in scans {
        let (roll, pitch) = (scan.prior.roll, scan.prior.pitch);
        let a = allocations();
        let t = Instant::now();
        let report = filter_scan(
            &scan.points,
            roll,
            pitch,
            &params,
            &mut scratch,
            &mut filtered,
        );
        times.filter_ms.push(ms(t));
        times.filter_allocs.push(allocations() - a);
        times.kept += report.after_ground;
        let a = allocations();
        let t = Instant::now();
        segment_into(&filtered, &segment_params, &mut segment_scratch, &mut found);
        pack(&filtered, &found, &mut candidates, &mut clusters);
        times.segment_ms.push(ms(t));
        times.segment_allocs.push(allocations() - a);
        times.clusters += found.candidates.len();
        // Conductors can chain towers into one wide cluster.
        if let Some(big) = found.candidates.first() {
            times
                .widest_m
                .push((big.max[0] - big.min[0]).max(big.max[1] - big.min[1]) as f64);
        }
        let a = allocations();
        let t = Instant::now();
        let outcomes = localizer.update(scan.seq, &scan.prior, candidates.as_slice(), &clusters);
        times.icp_ms.push(ms(t));
        times.icp_allocs.push(allocations() - a);
        times.fixes += outcomes.iter().filter(|o| o.fix.is_some()).count();
    }
    times
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scan(n: usize, value: f32) -> TimedScan {
        TimedScan {
            points: vec![PointXYZI::new(value, 0.0, 0.0, 0.0); n],
            seq: 0,
            prior: Pose::default(),
        }
    }

    #[test]
    fn thinning_keeps_evenly_spread_points() {
        let mut whole = scan(8, 0.0);
        for (i, p) in whole.points.iter_mut().enumerate() {
            p.x = i as f32;
        }
        let thin = thinned(&[whole.clone()], 3);
        let xs: Vec<f32> = thin[0].points.iter().map(|p| p.x).collect();
        assert_eq!(xs, [0.0, 2.0, 5.0]);
        assert_eq!(thinned(&[whole], 20)[0].points.len(), 8);
    }
}
