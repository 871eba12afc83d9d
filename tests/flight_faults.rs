//! Stages killed and hung during a simulated inspection flight (the main job's
//! launch file): the launcher restarts them, the rest keeps running, the estimate
//! keeps coming, and downstream loses exactly the scans of the downtime. Skips
//! with a message when the data folder (the CTU tower model) is absent.

mod support;

use std::time::{Duration, Instant};

use support::{signal, Echo, LaunchFile, Pipeline};

fn have_data() -> bool {
    support::emi_data()
}

fn pid(status: &serde_json::Value, stage: &str) -> Option<u64> {
    Pipeline::stage(status, stage)["pid"].as_u64()
}

/// A stage's outage as the test saw it: from the kill until its new process was
/// running again (it has handled a message).
struct Outage {
    stage: &'static str,
    from: Instant,
    to: Instant,
}

/// The launcher's restart back-off (launch.toml: `backoff_ms = 100`, doubling with
/// every failure in a row; a process that ran 10 s resets the row).
struct Backoff {
    /// Per stage: failures in a row, and when its current process was started.
    row: std::collections::HashMap<&'static str, (u32, Instant)>,
}

impl Backoff {
    fn new() -> Self {
        Self {
            row: Default::default(),
        }
    }

    /// The back-off of the restart after killing `stage` now, and counts the kill.
    fn kill(&mut self, stage: &'static str) -> Duration {
        let now = Instant::now();
        let (row, started) = self.row.entry(stage).or_insert((0, now));
        if now.duration_since(*started) >= Duration::from_secs(10) {
            *row = 0;
        }
        let backoff = Duration::from_millis((100u64 << *row).min(5000));
        *row += 1;
        *started = now + backoff;
        backoff
    }
}

/// Kills `stage` with SIGKILL and waits until a new process of it runs: at once, by
/// its exit (not by the silence that `liveness_ms` notices, 3 s), after the back-off.
fn kill_and_wait(p: &Pipeline, stage: &'static str, backoff: &mut Backoff) -> Outage {
    let old = pid(&p.status().unwrap(), stage).unwrap();
    let wait = backoff.kill(stage);
    signal(old as u32, libc::SIGKILL);
    let from = Instant::now();
    p.wait_for(
        &format!("{stage} restarted"),
        Duration::from_secs(10),
        |s| pid(s, stage).is_some_and(|p| p != old),
    );
    let restarted = from.elapsed();
    assert!(
        restarted < wait + Duration::from_secs(1),
        "{stage}: restarted after {restarted:?}, its back-off {wait:?}"
    );
    p.wait_for(&format!("{stage} running"), Duration::from_secs(20), |s| {
        Pipeline::stage(s, stage)["state"] == "running"
    });
    Outage {
        stage,
        from,
        to: Instant::now(),
    }
}

/// Waits until `echo` has `more` messages beyond what it had.
fn wait_more(echo: &Echo, more: usize, what: &str) {
    let want = echo.len() + more;
    let start = Instant::now();
    while echo.len() < want {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{what}: {} of {want} messages",
            echo.len()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Scans the simulator published that never came out of the icp stage, each with
/// the moment it was published; and no fix twice or out of order.
fn lost_scans(scans: &Echo, fixes: &Echo) -> Vec<(Instant, u64)> {
    let fix_seqs: Vec<u64> = fixes.seqs().iter().map(|(_, s)| *s).collect();
    assert!(
        fix_seqs.windows(2).all(|w| w[1] > w[0]),
        "a fix came twice or out of order: {fix_seqs:?}"
    );
    let (first, last) = (fix_seqs[0], *fix_seqs.last().unwrap());
    scans
        .seqs()
        .into_iter()
        .filter(|(_, s)| (first..=last).contains(s) && fix_seqs.binary_search(s).is_err())
        .collect()
}

#[test]
fn each_stage_killed_in_turn_during_a_lockstep_flight_loses_only_its_downtime() {
    if !have_data() {
        return;
    }
    let toml = LaunchFile::main()
        .set("stages.sim.params.set", support::array(&["duration_s=120"]))
        .set("stages.sim.params.lockstep_timeout_ms", 100)
        .text();
    let mut p = Pipeline::start("flight-kills", &toml, &[]);
    let scans = Echo::start(&p, "scan");
    let fixes = Echo::start(&p, "fix");
    let estimates = Echo::start(&p, "estimate");
    wait_more(&fixes, 20, "fixes before the first kill");

    let mut outages = Vec::new();
    let mut backoff = Backoff::new();
    for stage in ["filter", "segment", "icp", "fuse", "sim"] {
        outages.push(kill_and_wait(&p, stage, &mut backoff));
        wait_more(&fixes, 20, &format!("fixes after {stage} came back"));
    }
    let status = p.status().unwrap();
    let out = p.stop();
    assert!(out.status.success(), "{}", out.stderr);
    for stage in ["filter", "segment", "icp", "fuse", "sim"] {
        assert_eq!(
            Pipeline::stage(&status, stage)["restarts"].as_u64(),
            Some(1),
            "{stage}"
        );
    }
    assert_eq!(
        Pipeline::stage(&status, "eval")["restarts"].as_u64(),
        Some(0)
    );
    // The restarted simulator went on with the flight instead of starting it again.
    assert!(
        out.stderr.contains("resuming the flight at scan"),
        "{}",
        out.stderr
    );
    let scan_seqs: Vec<u64> = scans.seqs().iter().map(|(_, s)| *s).collect();
    assert!(
        scan_seqs.windows(2).all(|w| w[1] > w[0]),
        "the simulator repeated scans: {scan_seqs:?}"
    );

    // Every scan lost on the way to a fix was published while a stage was down.
    let lost = lost_scans(&scans, &fixes);
    let slack = Duration::from_millis(300);
    for (at, seq) in &lost {
        let during = outages
            .iter()
            .find(|o| *at + slack >= o.from && *at <= o.to + slack);
        assert!(
            during.is_some(),
            "scan {seq} was lost while every stage was up"
        );
    }
    let per_stage: Vec<String> = outages
        .iter()
        .map(|o| {
            let n = lost
                .iter()
                .filter(|(at, _)| *at + slack >= o.from && *at <= o.to + slack)
                .count();
            format!("{}: {n} lost in {:?}", o.stage, o.to - o.from)
        })
        .collect();
    eprintln!("{}", per_stage.join(", "));

    // The estimate kept coming through every perception outage. Fuse's own stops
    // it, and so does the simulator's: it is every sensor at once, and only what was
    // already in flight when it died can come through, so there it must resume.
    let estimate_times: Vec<Instant> = estimates.seqs().iter().map(|(t, _)| *t).collect();
    for o in &outages {
        let during = estimate_times
            .iter()
            .filter(|t| **t >= o.from && **t <= o.to)
            .count();
        let after = estimate_times.iter().filter(|t| **t > o.to).count();
        match o.stage {
            "fuse" | "sim" => assert!(after > 0, "no estimate after {} came back", o.stage),
            _ => assert!(during > 0, "no estimate while {} was down", o.stage),
        }
    }
}

#[test]
fn a_hung_icp_stage_leaves_the_estimate_on_gps_with_a_growing_covariance() {
    if !have_data() {
        return;
    }
    let toml = LaunchFile::main()
        .set("stages.sim.params.set", support::array(&["duration_s=120"]))
        .set("stages.sim.params.lockstep_timeout_ms", 100)
        .set("stages.icp.liveness_ms", 5000)
        .text();
    let mut p = Pipeline::start("flight-hang", &toml, &[]);
    let fixes = Echo::start(&p, "fix");
    let estimates = Echo::start(&p, "estimate");
    let baseline = Echo::start(&p, "gps_only");
    // Long enough for the filter to settle on the fixes.
    wait_more(&fixes, 150, "fixes before the hang");

    let icp = pid(&p.status().unwrap(), "icp").unwrap();
    let before = estimates.len();
    signal(icp as u32, libc::SIGSTOP);
    let stopped = Instant::now();
    let after = p.wait_for("icp replaced", Duration::from_secs(15), |s| {
        pid(s, "icp").is_some_and(|p| p != icp)
    });
    let replaced = Instant::now();
    assert_eq!(Pipeline::stage(&after, "icp")["hangs"].as_u64(), Some(1));
    let during_end = estimates.len();
    wait_more(&fixes, 30, "fixes after the restart");
    let out = p.stop();
    assert!(out.status.success(), "{}", out.stderr);
    assert!(out.stderr.contains("`icp`"), "{}", out.stderr);
    assert!(
        out.stderr.contains(&format!("(pid {icp}) is hung")),
        "{}",
        out.stderr
    );
    eprintln!("icp replaced {:?} after SIGSTOP", replaced - stopped);

    let lines = estimates.lines.lock().unwrap();
    let var_x = |v: &serde_json::Value| v["payload"]["pose_covariance"][0].as_f64().unwrap();
    let with_fixes: Vec<f64> = lines[..before]
        .iter()
        .rev()
        .take(50)
        .map(|(_, v)| var_x(v))
        .collect();
    let outage: Vec<&serde_json::Value> = lines[before..during_end]
        .iter()
        .filter(|(t, _)| *t > stopped + Duration::from_millis(500))
        .map(|(_, v)| v)
        .collect();
    let recovered: Vec<f64> = lines
        .iter()
        .rev()
        .take(100)
        .map(|(_, v)| var_x(v))
        .collect();
    assert!(
        outage.len() > 50,
        "{} estimates during the hang",
        outage.len()
    );
    // No fix went in while icp was stopped: the count of used fixes stands still.
    let used = |v: &serde_json::Value| v["payload"]["fixes_used"].as_u64().unwrap();
    assert_eq!(used(outage[0]), used(outage.last().unwrap()));
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let fixed = median(with_fixes);
    let worst = outage.iter().map(|v| var_x(v)).fold(0.0, f64::max);
    let recovered = median(recovered);
    // The GPS-only filter at the end of the hang: what the estimate falls back to.
    let gps_only = baseline
        .lines
        .lock()
        .unwrap()
        .iter()
        .rfind(|(t, _)| *t <= replaced)
        .map(|(_, v)| var_x(v))
        .unwrap();
    // Lockstep slows the flight while icp is stopped, and more so on a loaded
    // machine: the hang is 5 s of wall time but anywhere from 2 to 5 s of flight.
    let stamp = |v: &serde_json::Value| v["stamp_ns"].as_u64().unwrap() as f64 * 1e-9;
    let span = stamp(outage.last().unwrap()) - stamp(outage[0]);
    eprintln!(
        "var(x): {fixed:.4} m² with fixes, up to {worst:.4} m² over {span:.2} s of flight during the hang, {recovered:.4} m² after; GPS-only {gps_only:.4} m²"
    );
    assert!(span >= 1.0, "the hang lasted only {span:.2} s of flight");
    // Honest but not alarmed: the flight controller's velocity carries the position
    // between fixes and GPS holds it with the bias the fixes taught it, so without
    // fixes it grows by about 7 % per second of flight (a third over a 5 s hang,
    // with the calibrated fix covariance), and falls once fixes come back.
    assert!(
        worst > fixed * (1.0 + 0.05 * span),
        "the covariance did not say the fixes were gone: {worst:.5} m² after {span:.2} s without, {fixed:.5} m² with"
    );
    assert!(worst <= gps_only, "more uncertain than GPS alone");
    assert!(recovered < 0.8 * worst, "fixes back, covariance still high");
}

#[test]
fn random_stages_killed_repeatedly_during_a_real_time_flight() {
    if !have_data() {
        return;
    }
    // A quarter of the full scan, so that the 10 Hz of real time holds while other
    // tests share the machine; the faults are the same.
    let toml = LaunchFile::main()
        .set(
            "stages.sim.params.set",
            support::array(&["duration_s=120", "lidar.columns=512"]),
        )
        .set("stages.sim.params.pacing", "realtime")
        .text();
    let mut p = Pipeline::start("flight-random-kills", &toml, &[]);
    let scans = Echo::start(&p, "scan");
    let fixes = Echo::start(&p, "fix");
    let estimates = Echo::start(&p, "estimate");
    wait_more(&fixes, 20, "fixes before the first kill");

    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as u64;
    eprintln!("kill order seed {seed}");
    let stages = ["sim", "filter", "segment", "icp", "fuse"];
    let mut state = seed | 1;
    let mut outages = Vec::new();
    let mut backoff = Backoff::new();
    for _ in 0..6 {
        // xorshift: a different order every run, reproducible from the seed.
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let stage = stages[(state % stages.len() as u64) as usize];
        outages.push(kill_and_wait(&p, stage, &mut backoff));
        wait_more(&fixes, 10, &format!("fixes after {stage} came back"));
    }
    let out = p.stop();
    assert!(out.status.success(), "{}", out.stderr);
    let order: Vec<&str> = outages.iter().map(|o| o.stage).collect();
    eprintln!("killed {order:?}");

    // From the first kill on: what the start-up costs is not this test's business.
    let lost: Vec<(Instant, u64)> = lost_scans(&scans, &fixes)
        .into_iter()
        .filter(|(t, _)| *t + Duration::from_secs(1) >= outages[0].from)
        .collect();
    let slack = Duration::from_millis(300);
    let t0 = scans.seqs()[0].0;
    eprintln!(
        "lost {:?}; outages {:?}",
        lost.iter()
            .map(|(t, s)| (*s, (*t - t0).as_secs_f64()))
            .collect::<Vec<_>>(),
        outages
            .iter()
            .map(|o| (
                o.stage,
                (o.from - t0).as_secs_f64(),
                (o.to - t0).as_secs_f64()
            ))
            .collect::<Vec<_>>()
    );
    // In real time a stage that falls behind (other tests share the two cores)
    // loses the oldest scan by design (safe overflow): a few such losses outside
    // the outages are load, not faults; the lockstep test above allows none.
    let outside: Vec<u64> = lost
        .iter()
        .filter(|(at, _)| {
            !outages
                .iter()
                .any(|o| *at + slack >= o.from && *at <= o.to + slack)
        })
        .map(|(_, seq)| *seq)
        .collect();
    eprintln!("lost while every stage was up (load): {outside:?}");
    assert!(
        outside.len() * 20 <= scans.len(),
        "{} of {} scans lost while every stage was up: {outside:?}",
        outside.len(),
        scans.len()
    );
    // Real time: the estimate comes at 100 Hz, whatever is down but fuse and the
    // simulator (it is the flight controller too, whose samples drive the estimate).
    let times: Vec<Instant> = estimates.seqs().iter().map(|(t, _)| *t).collect();
    let fuse_down: Vec<&Outage> = outages
        .iter()
        .filter(|o| o.stage == "fuse" || o.stage == "sim")
        .collect();
    for w in times.windows(2) {
        let gap = w[1] - w[0];
        if gap > Duration::from_millis(200) {
            assert!(
                fuse_down
                    .iter()
                    .any(|o| w[0] + slack >= o.from && w[1] <= o.to + slack),
                "no estimate for {gap:?} while fuse and the flight controller were up"
            );
        }
    }
    eprintln!(
        "{} scans, {} fixes, {} lost on the way, {} estimates",
        scans.len(),
        fixes.len(),
        lost.len(),
        times.len()
    );
}

/// TUM rows `t x y z qx qy qz qw` as (t, x, y, yaw).
fn tum_xy_yaw(path: &std::path::Path) -> Vec<(f64, f64, f64, f64)> {
    pylonloc_common::eval::tum::read(path)
        .unwrap()
        .iter()
        .map(|p| (p.t, p.p[0], p.p[1], p.rpy[2]))
        .collect()
}

#[test]
fn sensor_faults_in_flight_are_gated_counted_and_leave_the_estimate_continuous() {
    if !have_data() {
        return;
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("faults.toml");
    let faults = r#"
[[faults]]
kind = "lidar_outage"
from_s = 6.0
duration_s = 5.0

[[faults]]
kind = "gps_outage"
from_s = 13.0
duration_s = 4.0

[[faults]]
kind = "gps_jump"
from_s = 19.0
duration_s = 3.0
offset_m = [20.0, 0.0]

[[faults]]
kind = "compass_jump"
from_s = 24.0
duration_s = 3.0
offset_deg = 90.0
"#;
    let emi = std::fs::read_to_string(root.join("scenarios/emi.toml")).unwrap();
    std::fs::write(&scenario, format!("{emi}\n{faults}")).unwrap();
    let toml = LaunchFile::main()
        .scenario(&scenario)
        .set("stages.sim.params.set", support::array(&["duration_s=30"]))
        .set("stages.sim.params.lockstep_timeout_ms", 100)
        .text();
    let mut p = Pipeline::spawn("flight-sensor-faults", &toml, &[]);
    assert!(p.wait_exit(Duration::from_secs(300)).success());
    let out = p.path("out");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let n = |k: &str| summary[k].as_u64().unwrap();
    eprintln!(
        "GPS rejected {}, compass rejected {}, reacquired GPS {} compass {}, fixes used {}",
        n("gps_rejected"),
        n("compass_rejected"),
        n("gps_reacquired"),
        n("compass_reacquired"),
        n("fixes_used")
    );
    // 3 s of jumped GPS at 10 Hz and of a flipped compass at 100 Hz: all rejected,
    // and none taken as the new truth (shorter than the 5 s re-acquisition).
    assert!(n("gps_rejected") >= 28, "{summary:#}");
    assert!(n("compass_rejected") >= 290, "{summary:#}");
    assert_eq!(n("gps_reacquired"), 0);
    assert_eq!(n("compass_reacquired"), 0);

    let truth = tum_xy_yaw(&out.join("stamped_groundtruth.txt"));
    let fused = tum_xy_yaw(&out.join("stamped_traj_estimate.txt"));
    let t0 = truth[0].0;
    // Continuous: 100 Hz throughout, no step larger than the flight's own motion.
    // From the first fix's pull on (the start, GPS-only, is not a fault).
    let (mut worst_step, mut worst_turn) = ((0.0f64, 0.0), (0.0f64, 0.0));
    for w in fused.windows(2) {
        let t = w[0].0 - t0;
        assert!(w[1].0 - w[0].0 < 0.05, "a hole at {t:.2} s");
        if t < 4.0 {
            continue;
        }
        let step = (w[1].1 - w[0].1).hypot(w[1].2 - w[0].2);
        let turn = pylonloc_common::angle::wrap(w[1].3 - w[0].3).abs();
        if step >= worst_step.0 {
            worst_step = (step, t);
        }
        if turn >= worst_turn.0 {
            worst_turn = (turn, t);
        }
    }
    eprintln!(
        "largest step between estimates {:.3} m at {:.2} s, turn {:.2} deg at {:.2} s",
        worst_step.0,
        worst_step.1,
        worst_turn.0.to_degrees(),
        worst_turn.1
    );
    let truth_at = |t: f64| {
        let i = truth.partition_point(|s| s.0 < t).min(truth.len() - 1);
        truth[i]
    };
    assert!(worst_step.0 < 0.5, "a jump of {} m", worst_step.0);
    // The largest turn is the first fix after the LiDAR outage taking out the
    // compass drift of those 5 s: a correction towards the truth, not a glitch.
    assert!(
        worst_turn.0.to_degrees() < 15.0,
        "a turn of {} deg",
        worst_turn.0.to_degrees()
    );
    let i = fused.partition_point(|s| s.0 - t0 < worst_turn.1);
    let heading_error =
        |s: &(f64, f64, f64, f64)| pylonloc_common::angle::wrap(s.3 - truth_at(s.0).3).abs();
    assert!(
        heading_error(&fused[i + 1]) < heading_error(&fused[i]),
        "the turn at {:.2} s took the heading away from the truth",
        worst_turn.1
    );

    // Accurate through every fault: against ground truth at the same stamps.
    let baseline = tum_xy_yaw(&out.join("stamped_gps_only.txt"));
    let worst_in = |track: &[(f64, f64, f64, f64)], from: f64, to: f64| {
        let window: Vec<_> = track
            .iter()
            .filter(|s| (from..to).contains(&(s.0 - t0)))
            .collect();
        let (mut pos, mut hdg): (f64, f64) = (0.0, 0.0);
        for s in &window {
            let g = truth_at(s.0);
            pos = pos.max((s.1 - g.1).hypot(s.2 - g.2));
            hdg = hdg.max(pylonloc_common::angle::wrap(s.3 - g.3).abs().to_degrees());
        }
        (window.len(), pos, hdg)
    };
    for (name, from, to) in [
        ("lidar outage", 6.0, 11.0),
        ("gps outage", 13.0, 17.0),
        ("gps jump", 19.0, 22.0),
        ("compass jump", 24.0, 27.0),
    ] {
        let (count, pos, hdg) = worst_in(&fused, from, to);
        let (_, gps_pos, compass_hdg) = worst_in(&baseline, from, to);
        eprintln!(
            "{name}: worst error {pos:.2} m, {hdg:.1} deg (GPS and compass alone: {gps_pos:.2} m, {compass_hdg:.1} deg)"
        );
        assert!(
            count > 90 * (to - from) as usize,
            "{name}: {count} estimates"
        );
        assert!(pos < 2.0, "{name}: {pos} m off");
        if name == "lidar outage" {
            // No fixes: the heading is the compass's, EMI and all, never worse.
            assert!(
                hdg <= compass_hdg + 1.0,
                "{name}: {hdg} deg vs the compass's {compass_hdg}"
            );
        } else {
            assert!(hdg < 10.0, "{name}: {hdg} deg off");
        }
    }
}
