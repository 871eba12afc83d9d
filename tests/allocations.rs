//! The perception stages' hot paths allocate nothing once their buffers have grown
//! (the latency issue: no per-scan heap allocation in the steady state). Counted by
//! a counting global allocator over real simulated scans of the main job's flight;
//! nextest runs this in a process of its own, so no other test's allocations count.
//! Skips with a message when the data folder (the CTU tower model) is absent.

use std::path::PathBuf;

use pylonloc_common::alloc_count::{allocations, Counting};
use pylonloc_common::eval::timing::simulated_scans;
use pylonloc_common::msg::Candidates;
use pylonloc_common::perception::filter::{filter_scan, FilterParams, FilterScratch};
use pylonloc_common::perception::segment::{
    pack, segment_into, SegmentParams, SegmentScratch, Segmented,
};
use pylonloc_common::perception::tower_localizer::{LocalizerParams, TowerLocalizer};
use pylonloc_common::perception::tower_map::TowerMap;

#[allow(dead_code)]
#[path = "support/skip.rs"]
mod skip;

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations during `f`.
fn counted(f: impl FnOnce()) -> u64 {
    let before = allocations();
    f();
    allocations() - before
}

#[test]
fn filter_segment_and_icp_allocate_nothing_per_scan_once_their_buffers_have_grown() {
    if !skip::emi_data() {
        return;
    }
    let scenario = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/emi.toml");
    let scans = simulated_scans(&scenario, 12, 1).unwrap();
    let (filter, segment) = (
        FilterParams::default(),
        SegmentParams::default().for_map(TowerMap::load(&scenario).unwrap().envelope()),
    );
    let mut scratch = FilterScratch::default();
    let mut segment_scratch = SegmentScratch::default();
    let (mut filtered, mut found) = (Vec::new(), Segmented::default());
    let (mut candidates, mut clusters) = (Candidates::default(), Vec::new());
    // The default fits the current scan alone; merging the last scans (the
    // original method's) has a path of its own.
    let mut localizer = TowerLocalizer::new(
        TowerMap::load(&scenario).unwrap(),
        LocalizerParams::default(),
    );
    let mut merging = TowerLocalizer::new(
        TowerMap::load(&scenario).unwrap(),
        LocalizerParams {
            densify_scans: 3,
            ..Default::default()
        },
    );
    // The first pass grows every buffer to what the largest of these scans needs
    // (a stage sizes its buffers at start); the second must not allocate at all.
    let mut per_scan = Vec::new();
    for pass in 0..2 {
        per_scan.clear();
        for scan in &scans {
            let (roll, pitch) = (scan.prior.roll, scan.prior.pitch);
            let f = counted(|| {
                filter_scan(
                    &scan.points,
                    roll,
                    pitch,
                    &filter,
                    &mut scratch,
                    &mut filtered,
                );
            });
            let s = counted(|| {
                segment_into(&filtered, &segment, &mut segment_scratch, &mut found);
                pack(&filtered, &found, &mut candidates, &mut clusters);
            });
            let mut fixes = 0;
            let i = counted(|| {
                let outcomes =
                    localizer.update(scan.seq, &scan.prior, candidates.as_slice(), &clusters);
                fixes = outcomes.iter().filter(|o| o.fix.is_some()).count();
            });
            let m = counted(|| {
                let outcomes =
                    merging.update(scan.seq, &scan.prior, candidates.as_slice(), &clusters);
                fixes += outcomes.iter().filter(|o| o.fix.is_some()).count();
            });
            per_scan.push((f, s, i + m, found.candidates.len(), fixes));
        }
        eprintln!(
            "pass {pass}: (filter, segment, icp allocations, clusters, fixes) per scan {per_scan:?}"
        );
    }
    // The scans must exercise the paths: clusters found and towers fixed.
    let clusters: usize = per_scan.iter().map(|s| s.3).sum();
    let fixes: usize = per_scan.iter().map(|s| s.4).sum();
    assert!(
        clusters > scans.len() && fixes >= scans.len(),
        "{clusters} clusters and {fixes} fixes in {} scans",
        scans.len()
    );
    assert!(
        per_scan
            .iter()
            .all(|&(f, s, i, _, _)| f == 0 && s == 0 && i == 0),
        "{per_scan:?}"
    );
}
