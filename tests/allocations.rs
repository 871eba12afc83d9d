//! The perception stages' hot paths allocate nothing once their buffers have grown
//! (the latency issue: no per-scan heap allocation in the steady state). Counted by
//! a counting global allocator over real simulated scans of the main job's flight;
//! nextest runs this in a process of its own, so no other test's allocations count.
//! Skips with a message when the data folder (the CTU tower model) is absent.

use std::path::PathBuf;

use pylonloc_common::alloc_count::{allocations, Counting};
use pylonloc_common::msg::Candidates;
use pylonloc_common::perception::filter::{filter_scan, FilterParams, FilterScratch};
use pylonloc_common::perception::segment::{
    pack, segment_into, SegmentParams, SegmentScratch, Segmented,
};
use pylonloc_common::perception::timing::simulated_scans;
use pylonloc_common::sim::scenario::data_dir;

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations during `f`.
fn counted(f: impl FnOnce()) -> u64 {
    let before = allocations();
    f();
    allocations() - before
}

#[test]
fn filter_and_segment_allocate_nothing_per_scan_once_their_buffers_have_grown() {
    if !data_dir().join("ctu_aerialcore").is_dir() {
        eprintln!("skipped: the emi scenario needs the CTU tower model under PYLONLOC_DATA");
        return;
    }
    let scenario = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/emi.toml");
    let scans = simulated_scans(&scenario, 12, 1).unwrap();
    let (filter, segment) = (FilterParams::default(), SegmentParams::default());
    let mut scratch = FilterScratch::default();
    let mut segment_scratch = SegmentScratch::default();
    let (mut filtered, mut found) = (Vec::new(), Segmented::default());
    let (mut candidates, mut clusters) = (Candidates::default(), Vec::new());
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
            per_scan.push((f, s, found.candidates.len()));
        }
        eprintln!("pass {pass}: (filter, segment allocations, clusters) per scan {per_scan:?}");
    }
    let clusters: usize = per_scan.iter().map(|s| s.2).sum();
    assert!(
        clusters > scans.len(),
        "{clusters} clusters in {} scans",
        scans.len()
    );
    assert!(
        per_scan.iter().all(|&(f, s, _)| f == 0 && s == 0),
        "{per_scan:?}"
    );
}
