//! The live ROS 2 output: a simulated flight's estimate published by the `ros2`
//! stage (RustDDS, through ros2-client) and received over loopback by an
//! independent DDS implementation, Eclipse Cyclone DDS from Python, which decodes
//! every message with its own nav_msgs/Odometry definition.

mod support;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use nalgebra::{Quaternion, UnitQuaternion};
use pylonloc_common::eval::tum::{self, Stamped};
use support::{main_launch_file, Pipeline, PYLONLOC};

#[test]
fn cyclone_dds_receives_the_fused_estimate_of_a_flight_as_nav_msgs_odometry() {
    let Some(python) = support::python_with(&["cyclonedds"]) else {
        return;
    };
    // A DDS domain of this test's own, as the iceoryx2 domain is.
    let dds_domain = 1 + std::process::id() % 200;
    let toml = with_ros2(
        &format!(
            "topic = \"/uav7/pylonloc/odom\"\nframe_id = \"uav7/pylonloc_origin\"\n\
             child_frame_id = \"uav7/fcu\"\ndomain_id = {dds_domain}"
        ),
        &[(
            "set = []",
            "set = [\"duration_s=5\", \"lidar.columns=512\"]",
        )],
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/dds_odom.py");
    let mut subscriber = Command::new(python)
        .arg(script)
        .args([&dds_domain.to_string(), "/uav7/pylonloc/odom", "240"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(subscriber.stdout.take().unwrap()).lines();
    let first = lines.next().and_then(Result::ok);
    assert_eq!(
        first.as_deref(),
        Some("ready"),
        "the subscriber did not start"
    );

    let mut p = Pipeline::spawn("ros2", &toml, &[]);
    let status = p.wait_exit(Duration::from_secs(300));
    let out = p.stop_exited();
    assert!(status.success(), "{}", out.stderr);
    let received: Vec<serde_json::Value> = lines
        .map_while(Result::ok)
        .map(|l| serde_json::from_str(&l).unwrap())
        .collect();
    let sub = subscriber.wait_with_output().unwrap();
    assert!(
        sub.status.success(),
        "{}",
        String::from_utf8_lossy(&sub.stderr)
    );

    // The run's own estimates, from the eval stage's TUM file.
    let rows = tum::read(&p.path("out/stamped_traj_estimate.txt")).unwrap();
    assert!(rows.len() > 400, "{} estimates", rows.len());
    // DDS discovery (participants, then endpoints, then the reliable handshake)
    // may take the first moments of the flight: what it costs is lost, as DDS
    // promises for a volatile writer. After the first second of flight every
    // estimate arrives, once, in order.
    let stamp = |m: &serde_json::Value| m["stamp_ns"].as_u64().unwrap() as f64 * 1e-9;
    let first_second = rows.iter().take_while(|r| r.t < rows[0].t + 1.0).count();
    let arrived = |r: &Stamped| received.iter().any(|m| (r.t - stamp(m)).abs() < 1e-6);
    let missing: Vec<usize> = (0..rows.len()).filter(|&i| !arrived(&rows[i])).collect();
    assert!(
        missing.iter().all(|&i| i < first_second),
        "{} of {} estimates received, missing {missing:?}\n{}",
        received.len(),
        rows.len(),
        out.stderr
    );
    assert_eq!(received.len() + missing.len(), rows.len(), "none added");
    let kept: Vec<&Stamped> = (0..rows.len())
        .filter(|i| !missing.contains(i))
        .map(|i| &rows[i])
        .collect();
    for (r, m) in kept.into_iter().zip(&received) {
        assert!((r.t - stamp(m)).abs() < 1e-6, "{r:?} vs {m}");
        assert_eq!(m["frame_id"], "uav7/pylonloc_origin");
        assert_eq!(m["child_frame_id"], "uav7/fcu");
        for i in 0..3 {
            let v = m["position"][i].as_f64().unwrap();
            assert!((r.p[i] - v).abs() < 2e-6, "{r:?} vs {m}");
        }
        let q: Vec<f64> = (0..4)
            .map(|i| m["orientation"][i].as_f64().unwrap())
            .collect();
        let dyaw = yaw(&q) - r.rpy[2];
        assert!(dyaw.sin().abs() < 1e-5 && dyaw.cos() > 0.0, "{r:?} vs {m}");
        let cov = m["pose_covariance"].as_array().unwrap();
        assert_eq!(cov.len(), 36);
        let var = |i: usize| cov[i].as_f64().unwrap();
        assert!(var(0) > 0.0 && var(7) > 0.0 && var(35) > 0.0, "{m}");
    }
}

#[test]
fn a_bad_ros2_parameter_is_refused_with_its_line_before_anything_starts() {
    support::build_stage_binaries();
    let dir = tempfile::tempdir().unwrap();
    for (params, expect) in [
        ("domain_id = 999", "999 is not a DDS domain (0..=232)"),
        ("topic = \"odom\"", "`odom` is not an absolute topic name"),
    ] {
        let toml = with_ros2(params, &[]);
        let line = toml.lines().position(|l| l == params).unwrap() + 1;
        let file = dir.path().join("bad.toml");
        std::fs::write(&file, &toml).unwrap();
        let out = Command::new(PYLONLOC)
            .arg("launch")
            .arg(&file)
            .arg("--out")
            .arg(dir.path().join("out"))
            .env("PYLONLOC_DOMAIN", support::domain("ros2-bad"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{params} accepted: {err}");
        assert!(err.contains(&format!("bad.toml:{line}:")), "{err}");
        assert!(
            err.contains("stages.ros2.params") && err.contains(expect),
            "{err}"
        );
        assert!(!err.contains("started `"), "a stage was started: {err}");
    }
}

/// The main job's launch file with a `ros2` stage of these parameters on the
/// fused estimate, and `replace` applied.
fn with_ros2(params: &str, replace: &[(&str, &str)]) -> String {
    let block = format!(
        "\n[stages.ros2]\nexecutable = \"ros2-out\"\ninputs = {{ estimate = \"estimate\" }}\n\
         [stages.ros2.params]\n{params}\n\n[stages.eval]"
    );
    let mut all = vec![("\n[stages.eval]", block.as_str())];
    all.extend_from_slice(replace);
    main_launch_file(&all)
}

/// Yaw of a quaternion `[x, y, z, w]`.
fn yaw(q: &[f64]) -> f64 {
    let q = UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]));
    q.euler_angles().2
}
