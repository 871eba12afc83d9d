//! Processing time of the perception stages per scan, on simulated OS0-128 scans
//! thinned to each point count (or consecutive scans merged, beyond one scan), one
//! thread (the library calls the stage processes
//! make). The fuse stage's cost does not depend on the cloud; it comes from the
//! end-to-end run's own statistics.

use std::collections::BTreeMap;

use pylonloc_common::perception::timing::{simulated_scans, thinned, time_stages};
use pylonloc_common::perception::tower_map::TowerMap;

use super::{Quantiles, Settings};
use crate::alloc_count::allocations;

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
    Ok((stages, native))
}
