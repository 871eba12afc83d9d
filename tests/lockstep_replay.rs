//! A simulated flight recorded to MCAP by the `record` stage and replayed from that
//! file in lockstep by the `replay` stage gives the live run's estimates, GPS-only
//! baseline and tower fixes bit for bit (every field, every f64 bit, NaN included),
//! stamps moved from one pipeline epoch to the other.

mod support;

use std::path::Path;
use std::time::Duration;

use pylonloc_common::io::log;
use pylonloc_common::io::log::native::{self, NativeRecord};
use pylonloc_common::msg::Trace;
use support::{paced_by_recorder, with_recorder, LaunchFile, Pipeline};

/// The native records of `topic` in an MCAP file, in file order.
fn native_records(path: &Path, topic: &str) -> Vec<NativeRecord> {
    let native_topic = format!("{topic}{}", native::TOPIC_SUFFIX);
    log::open(path)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| *m.topic == *native_topic)
        .map(|m| NativeRecord::from_cdr(&m.data, m.encoding.unwrap()).unwrap())
        .collect()
}

/// A record's bytes as they must repeat: stamp relative to its run's epoch, and no
/// trace (CLOCK_MONOTONIC times of this machine).
fn comparable(r: &NativeRecord) -> Vec<u8> {
    let mut r = r.clone();
    r.header.stamp_ns = r.stamp_on(0);
    r.epoch_ns = 0;
    r.header.trace = Trace::default();
    r.encode().unwrap()
}

#[test]
fn a_recorded_flight_replayed_in_lockstep_repeats_the_live_estimates_bit_for_bit() {
    // A generous lockstep timeout: a scan released before the pipeline answered the
    // last one would change the order fuse sees, on a loaded machine. Paced by the
    // recorder's `recorded`, so that a recorder starved of CPU (the suite's load)
    // slows the flight instead of losing estimates.
    let live = paced_by_recorder(with_recorder(LaunchFile::main()))
        .set(
            "stages.sim.params.set",
            support::array(&["duration_s=6", "lidar.columns=512"]),
        )
        .set("stages.sim.params.lockstep_timeout_ms", 3000);
    let mut p = Pipeline::spawn("lockstep-live", &live.text(), &[]);
    let status = p.wait_exit(Duration::from_secs(300));
    let out = p.stop_exited();
    assert!(status.success(), "{}", out.stderr);
    let recording = p.path("flight.mcap");

    // The same pipeline with the replay in the simulator's place; no ground truth,
    // so no eval.
    let replayed = live
        .remove("stages.sim")
        .remove("stages.eval")
        .remove("stages.viz")
        .stage(
            "replay",
            "replay",
            &[("done", "recorded")],
            &[("scan", "scan"), ("gps", "gps"), ("fcu", "fcu")],
        )
        .set("stages.replay.ends_run", true)
        .params(
            "replay",
            &format!(
                r#"file = {recording:?}
cloud_topic = "/uav1/pylonloc/scan"
odometry_topic = "/uav1/pylonloc/fcu"
gps_odometry_topic = "/uav1/pylonloc/gps"
navsat_topic = ""
pacing = "lockstep"
lockstep_timeout_ms = 3000"#
            ),
        );
    let mut r = Pipeline::spawn("lockstep-replay", &replayed.text(), &[]);
    let status = r.wait_exit(Duration::from_secs(300));
    let out = r.stop_exited();
    assert!(status.success(), "{}", out.stderr);
    assert!(out.stderr.contains("0 messages skipped"), "{}", out.stderr);

    let again = r.path("flight.mcap");
    for (topic, at_least) in [("estimate", 500), ("gps_only", 500), ("fix", 50)] {
        let topic = format!("/uav1/pylonloc/{topic}");
        let a = native_records(&recording, &topic);
        let b = native_records(&again, &topic);
        assert!(a.len() >= at_least, "{topic}: {} live", a.len());
        let seqs = |r: &[NativeRecord]| r.iter().map(|r| r.header.seq).collect::<Vec<_>>();
        let (sa, sb) = (seqs(&a), seqs(&b));
        let only = |x: &[u64], y: &[u64]| -> Vec<u64> {
            x.iter().filter(|s| !y.contains(s)).copied().collect()
        };
        assert_eq!(
            a.len(),
            b.len(),
            "{topic}: live vs replayed count; seqs only live {:?}, only replayed {:?}",
            only(&sa, &sb),
            only(&sb, &sa)
        );
        for (i, (a, b)) in a.iter().zip(&b).enumerate() {
            assert!(
                comparable(a) == comparable(b),
                "{topic}: message {i} differs:\nlive     {a:?}\nreplayed {b:?}"
            );
        }
    }
    // The comparison is not trivially true: the flight had valid fixes, and they
    // moved the estimate away from the GPS-only one.
    let fixes = native_records(&recording, "/uav1/pylonloc/fix");
    assert!(
        fixes.iter().any(|f| matches!(
            f.payload,
            native::NativePayload::TowerFix(t) if t.status == pylonloc_common::msg::FixStatus::Valid
        )),
        "no valid fix in the flight"
    );
    let estimates = native_records(&recording, "/uav1/pylonloc/estimate");
    let gps_only = native_records(&recording, "/uav1/pylonloc/gps_only");
    assert_ne!(
        comparable(estimates.last().unwrap()),
        comparable(gps_only.last().unwrap())
    );
}
