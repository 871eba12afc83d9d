//! The fcu stage against an independent MAVLink implementation: pymavlink plays
//! the flight controller over UDP loopback; its telemetry goes through the fcu and
//! fuse stages and comes back as ODOMETRY. Skips with a message when no Python with
//! pymavlink is found (`PYLONLOC_PYTHON`, default `python3`; `.ci/run` makes one).

mod support;

use std::process::Command;
use std::time::Duration;

#[test]
fn telemetry_from_a_pymavlink_flight_controller_comes_back_as_odometry() {
    let Some(python) = support::pymavlink_python() else {
        return;
    };
    support::build_stage_binaries();
    let port = support::free_udp_port();
    let (lat, lon, alt) = (50.08, 14.42, 300.0);
    let toml = format!(
        r#"
[pipeline]
namespace = "uav1"
stop_timeout_ms = 3000

[topics]
gps = "odometry"
fcu = "odometry"
fix = "tower_fix"
estimate = "estimate"
gps_only = "estimate"
scan_done = "estimate"

[stages.fcu]
executable = "fcu"
inputs = {{ estimate = "estimate" }}
outputs = {{ gps = "gps", fcu = "fcu" }}
[stages.fcu.params]
listen = "127.0.0.1:{port}"
origin = [{lat}, {lon}, {alt}]

[stages.fuse]
executable = "fuse"
inputs = {{ gps = "gps", fcu = "fcu", fix = "fix" }}
outputs = {{ estimate = "estimate", gps_only = "gps_only", scan_done = "scan_done" }}
"#
    );
    let mut p = support::Pipeline::spawn("fcu_mavlink", &toml, &[]);
    p.wait_for("the fcu stage listening", Duration::from_secs(30), |s| {
        support::Pipeline::stage(s, "fcu")["state"] == "running"
    });
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fake_fcu.py");
    let fc = Command::new(&python)
        .args([script, &port.to_string(), "4"])
        .args([lat, lon, alt].map(|v| v.to_string()))
        .output()
        .unwrap();
    assert!(
        fc.status.success(),
        "{}",
        String::from_utf8_lossy(&fc.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&fc.stdout).unwrap();
    eprintln!("flight controller saw: {summary}");
    let stopped = p.stop();

    let n = summary["odometry"].as_u64().unwrap();
    assert!(
        n >= 50,
        "only {n} ODOMETRY messages came back: {summary}\n{}",
        stopped.stderr
    );
    let last = &summary["last"];
    let (x, y) = (last["x"].as_f64().unwrap(), last["y"].as_f64().unwrap());
    // GPS 20 m north, 10 m east of the origin: NED (20, 10).
    assert!(
        (x - 20.0).abs() < 0.5 && (y - 10.0).abs() < 0.5,
        "NED position {x}, {y}"
    );
    let yaw = last["yaw_deg"].as_f64().unwrap();
    assert!(
        (yaw - 30.0).abs() < 1.0,
        "yaw {yaw} deg, the compass says 30"
    );
    assert_eq!(last["frame_id"].as_u64(), Some(1), "MAV_FRAME_LOCAL_NED");
    assert!(last["cov_x"].as_f64().unwrap() > 0.0 && last["cov_y"].as_f64().unwrap() > 0.0);
    // The garbage and the broken CRC were counted, not fatal.
    assert!(
        stopped.stderr.contains("holds no valid MAVLink message"),
        "{}",
        stopped.stderr
    );
}
