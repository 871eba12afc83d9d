//! Processing time of the ouster driver per frame and of the perception stages per scan, on simulated OS0-128 scans
//! thinned to each point count (or consecutive scans merged, beyond one scan), one
//! thread (the library calls the stage processes
//! make). The fuse stage's cost does not depend on the cloud; it comes from the
//! end-to-end run's own statistics.

use std::collections::BTreeMap;

use pylonloc_common::eval::timing::{simulated_scans, thinned, time_stages, TimedScan};
use pylonloc_common::ouster::encode::{frame_packets, plain_sensor};
use pylonloc_common::ouster::timing::time_frames;
use pylonloc_common::ouster::LidarProfile;
use pylonloc_common::perception::tower_map::TowerMap;

use super::{Quantiles, Settings};
use pylonloc_common::alloc_count::allocations;

/// Per stage (`filter`, `segment`, `icp`, `fuse`), one row per cloud size.
pub type Stages = BTreeMap<String, Vec<StageRow>>;

#[derive(Debug, Clone, serde::Serialize)]
pub struct StageRow {
    pub points: usize,
    pub scans: usize,
    pub p50_ms: f64,
    pub p99_ms: f64,
    /// Median heap allocations per scan (none for fuse: not counted in its process).
    pub allocs_per_scan: Option<u64>,
}

/// The stages' rows and the number of points of a full simulated scan.
pub fn run(settings: &Settings) -> Result<(Stages, usize), String> {
    super::progress(&format!(
        "stages: {} scans of {} at {:?} points",
        settings.stage_scans,
        settings.scenario.display(),
        settings.stage_points
    ));
    let base = simulated_scans(&settings.scenario, settings.stage_scans, 1)?;
    let native = base.first().map_or(1, |s| s.points.len()).max(1);
    let map = || TowerMap::load(&settings.scenario).map_err(|e| e.to_string());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .map_err(|e| e.to_string())?;
    let mut stages = Stages::new();
    for &points in &settings.stage_points {
        let scans = if points <= native {
            thinned(&base, points)
        } else {
            let sweeps = points.div_ceil(native) as u64;
            thinned(
                &simulated_scans(&settings.scenario, settings.stage_scans, sweeps)?,
                points,
            )
        };
        // Once untimed, so the first timed scan does not pay for growing buffers.
        let warm = map()?;
        pool.install(|| time_stages(&scans[..1], warm, &allocations));
        let map = map()?;
        let times = pool.install(|| time_stages(&scans, map, &allocations));
        for (stage, ms, allocs) in [
            ("filter", times.filter_ms, times.filter_allocs),
            ("segment", times.segment_ms, times.segment_allocs),
            ("icp", times.icp_ms, times.icp_allocs),
        ] {
            let q = Quantiles::of(ms);
            let allocs = Quantiles::of(allocs.into_iter().map(|a| a as f64));
            stages.entry(stage.to_owned()).or_default().push(StageRow {
                points,
                scans: q.n,
                p50_ms: q.p50,
                p99_ms: q.p99,
                allocs_per_scan: Some(allocs.p50.round() as u64),
            });
        }
    }
    stages.insert("ouster".into(), ouster(&base)?);
    Ok((stages, native))
}

/// The ouster stage's work per frame: each packet copied into a receive buffer and
/// assembled (single return, the firmware's default profile, 16 columns per packet),
/// then the frame projected into an organised cloud, at 512, 1024 and 2048 columns
/// of 128 beams. The ranges are a simulated scan's, so returns and gaps fall where a
/// sensor's would.
fn ouster(scans: &[TimedScan]) -> Result<Vec<StageRow>, String> {
    let beams = 128;
    let scan = scans.first().ok_or("no simulated scan")?;
    let native = scan.points.len() / beams;
    let mut rows = Vec::new();
    for columns in [512, 1024, 2048] {
        let info = plain_sensor(LidarProfile::Rng19Rfl8Sig16Nir16, columns, beams);
        let step = (native / columns).max(1);
        let ranges: Vec<u32> = (0..beams * columns)
            .map(|i| {
                let p = scan.points[(i / columns) * native + (i % columns) * step];
                let r = (p.x * p.x + p.y * p.y + p.z * p.z).sqrt();
                if r.is_finite() {
                    (r * 1000.0) as u32
                } else {
                    0
                }
            })
            .collect();
        let packets = frame_packets(&info, 0, 0, &ranges);
        let t = time_frames(&info, &packets, scans.len().max(2) * 5, false, &allocations)?;
        let q = Quantiles::of(t.total_ms());
        rows.push(StageRow {
            points: columns * beams,
            scans: q.n,
            p50_ms: q.p50,
            p99_ms: q.p99,
            allocs_per_scan: Some(
                Quantiles::of(t.allocations.iter().map(|a| *a as f64))
                    .p50
                    .round() as u64,
            ),
        });
    }
    Ok(rows)
}
