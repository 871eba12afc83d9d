//! The fcu stage against an independent MAVLink implementation: pymavlink plays
//! the flight controller over UDP loopback, and over a serial line (a
//! pseudo-terminal, which the stage opens as it opens a TELEM port); its telemetry
//! goes through the fcu and fuse stages and comes back as ODOMETRY. Skips with a
//! message when no Python with pymavlink is found (`PYLONLOC_PYTHON`, default
//! `python3`; `.ci/run` makes one).

mod support;

use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Command, Stdio};
use std::time::Duration;

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fake_fcu.py");
const ORIGIN: [f64; 3] = [50.08, 14.42, 300.0];

/// fcu (with `link`, its transport parameters as TOML) and fuse.
fn launch(link: &str) -> String {
    let [lat, lon, alt] = ORIGIN;
    let mut file = support::LaunchFile::new();
    for (topic, kind) in [
        ("gps", "odometry"),
        ("fcu", "odometry"),
        ("fix", "tower_fix"),
        ("estimate", "estimate"),
        ("gps_only", "estimate"),
        ("scan_done", "estimate"),
    ] {
        file = file.topic(topic, kind);
    }
    file.stage(
        "fcu",
        "fcu",
        &[("estimate", "estimate")],
        &[("gps", "gps"), ("fcu", "fcu")],
    )
    .params(
        "fcu",
        &format!("{link}\norigin = [{lat:?}, {lon:?}, {alt:?}]"),
    )
    .stage(
        "fuse",
        "fuse",
        &[("gps", "gps"), ("fcu", "fcu"), ("fix", "fix")],
        &[
            ("estimate", "estimate"),
            ("gps_only", "gps_only"),
            ("scan_done", "scan_done"),
        ],
    )
    .text()
}

fn wait_for_fcu(p: &mut support::Pipeline) {
    p.wait_for("the fcu stage listening", Duration::from_secs(30), |s| {
        support::Pipeline::stage(s, "fcu")["state"] == "running"
    });
}

/// What the flight controller received, and that the launcher logged `damage`
/// (the garbage and the broken CRC were counted, not fatal).
fn check(summary: &serde_json::Value, stderr: &str, damage: &str) {
    eprintln!("flight controller saw: {summary}");
    let n = summary["odometry"].as_u64().unwrap();
    assert!(
        n >= 50,
        "only {n} ODOMETRY messages came back: {summary}\n{stderr}"
    );
    let last = &summary["last"];
    let (x, y) = (last["x"].as_f64().unwrap(), last["y"].as_f64().unwrap());
    // GPS about 20 m north, 10 m east of the origin, off by its error: the estimate
    // (no tower fixes here) follows what the receiver said, in NED.
    let [n, e] = [0, 1].map(|i| summary["gps_mean_ned"][i].as_f64().unwrap());
    assert!(
        (n - 20.0).abs() > 0.3 || (e - 10.0).abs() > 0.3,
        "the GPS error is too small to tell: {summary}"
    );
    assert!(
        (x - n).abs() < 0.5 && (y - e).abs() < 0.5,
        "NED position {x}, {y}; the GPS said {n}, {e} on average"
    );
    let yaw = last["yaw_deg"].as_f64().unwrap();
    assert!(
        (yaw - 30.0).abs() < 1.0,
        "yaw {yaw} deg, the compass says 30"
    );
    assert_eq!(last["frame_id"].as_u64(), Some(1), "MAV_FRAME_LOCAL_NED");
    assert!(last["cov_x"].as_f64().unwrap() > 0.0 && last["cov_y"].as_f64().unwrap() > 0.0);
    assert!(stderr.contains(damage), "no `{damage}` in:\n{stderr}");
}

fn fc_args(first: &str) -> Vec<String> {
    let mut args = vec![SCRIPT.to_string(), first.to_string(), "4".to_string()];
    args.extend(ORIGIN.map(|v| v.to_string()));
    args
}

#[test]
fn telemetry_from_a_pymavlink_flight_controller_comes_back_as_odometry() {
    let Some(python) = support::pymavlink_python() else {
        return;
    };
    support::build_stage_binaries();
    let port = support::free_udp_port();
    let mut p = support::Pipeline::spawn(
        "fcu_mavlink",
        &launch(&format!("listen = \"127.0.0.1:{port}\"")),
        &[],
    );
    wait_for_fcu(&mut p);
    let fc = Command::new(&python)
        .args(fc_args(&port.to_string()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The flight controller's odometry, as the other stages read it, while it flies.
    std::thread::sleep(Duration::from_secs(2));
    let echoed = p.cli(&["echo", "fcu", "-n", "1", "--json"]);
    let fc = fc.wait_with_output().unwrap();
    assert!(
        fc.status.success(),
        "{}",
        String::from_utf8_lossy(&fc.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&fc.stdout).unwrap();
    let stopped = p.stop();
    check(&summary, &stopped.stderr, "holds no valid MAVLink message");

    // 20 m north, 10 m east, 5 m up in the map's frame (ENU), from GLOBAL_POSITION_INT,
    // although the estimator's LOCAL_POSITION_NED says (50, 50): its own origin.
    let line = String::from_utf8_lossy(&echoed.stdout);
    let fcu: serde_json::Value = serde_json::from_str(line.trim()).unwrap_or_else(|e| {
        panic!(
            "echo fcu: {e}: {line} {}",
            String::from_utf8_lossy(&echoed.stderr)
        )
    });
    let o = &fcu["payload"];
    let at = |k: &str| o[k].as_f64().unwrap_or_else(|| panic!("no {k} in {fcu}"));
    assert!(
        (at("x") - 10.0).abs() < 0.5 && (at("y") - 20.0).abs() < 0.5 && (at("z") - 5.0).abs() < 0.1,
        "flight-controller odometry not in the map's frame: {fcu}"
    );
    assert!(
        stopped.stderr.contains("global_position: ")
            && !stopped.stderr.contains("global_position: 0,"),
        "GLOBAL_POSITION_INT not counted:\n{}",
        stopped.stderr
    );
}

/// A byte stream, not datagrams: frames arrive split and joined, the broken one
/// shows as a gap in the sender's sequence numbers, and the line going away (the
/// flight controller gone) is survived.
#[test]
fn telemetry_over_a_serial_line_comes_back_as_odometry() {
    let Some(python) = support::pymavlink_python() else {
        return;
    };
    support::build_stage_binaries();
    let mut fc = Command::new(&python)
        .args(fc_args("pty"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(fc.stdout.take().unwrap());
    let mut device = String::new();
    lines.read_line(&mut device).unwrap();
    let device = device.trim();
    assert!(
        device.starts_with("/dev/"),
        "no pseudo-terminal: `{device}`"
    );
    let mut p = support::Pipeline::spawn(
        "fcu_serial",
        &launch(&format!("serial = \"{device}\"\nbaud = 57600")),
        &[],
    );
    wait_for_fcu(&mut p);
    fc.stdin.take().unwrap().write_all(b"go\n").unwrap();
    let mut out = String::new();
    lines.read_to_string(&mut out).unwrap();
    let status = fc.wait().unwrap();
    let mut err = String::new();
    fc.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert!(status.success(), "{err}");
    let summary: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    // The flight controller is gone (the pseudo-terminal hung up): the stage
    // notices, keeps trying to reopen, and the pipeline still stops cleanly.
    std::thread::sleep(Duration::from_millis(1500));
    let stopped = p.stop();
    assert!(
        stopped.status.success(),
        "the pipeline did not stop cleanly after the line went away:\n{}",
        stopped.stderr
    );
    check(
        &summary,
        &stopped.stderr,
        &format!("MAVLink frames lost on serial {device}"),
    );
    assert!(
        stopped.stderr.contains(&format!("serial {device} lost")),
        "{}",
        stopped.stderr
    );
}
