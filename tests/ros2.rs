//! The live ROS 2 output: a simulated flight's estimate published by the `ros2`
//! stage (RustDDS, through ros2-client) and received over loopback by an
//! independent DDS implementation, Eclipse Cyclone DDS from Python, which decodes
//! every message with its own nav_msgs/Odometry definition.

mod support;

use std::time::Duration;

use pylonloc_common::eval::tum::{self, Stamped};
use support::{JsonClient, LaunchFile, Pipeline};

#[test]
fn cyclone_dds_receives_the_fused_estimate_of_a_flight_as_nav_msgs_odometry() {
    let Some(python) = support::python_with(&["cyclonedds"]) else {
        return;
    };
    // A DDS domain of this test's own, as the iceoryx2 domain is.
    let dds_domain = 1 + std::process::id() % 200;
    let toml = with_ros2(&format!(
        "topic = \"/uav7/pylonloc/odom\"\nframe_id = \"uav7/pylonloc_origin\"\n\
             child_frame_id = \"uav7/fcu\"\ndomain_id = {dds_domain}"
    ))
    .set(
        "stages.sim.params.set",
        support::array(&["duration_s=5", "lidar.columns=512"]),
    )
    .text();
    let subscriber = JsonClient::spawn(
        &python,
        "dds_odom.py",
        &[&dds_domain.to_string(), "/uav7/pylonloc/odom", "240"],
    );

    let mut p = Pipeline::spawn("ros2", &toml, &[]);
    let status = p.wait_exit(Duration::from_secs(300));
    let out = p.stop_exited();
    assert!(status.success(), "{}", out.stderr);
    let received = subscriber.finish();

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
        support::assert_odometry_is(r, m);
    }
}

#[test]
fn a_bad_ros2_parameter_is_refused_with_its_line_before_anything_starts() {
    for (params, expect) in [
        ("domain_id = 999", "999 must be within 0..=232"),
        ("topic = \"odom\"", "odom is not an absolute topic name"),
    ] {
        let toml = with_ros2(params).text();
        support::assert_launch_refused("ros2-bad", &toml, params, &["stages.ros2.params", expect]);
    }
}

/// The main job's launch file with a `ros2` stage of these parameters (TOML) on the
/// fused estimate.
fn with_ros2(params: &str) -> LaunchFile {
    LaunchFile::main()
        .stage("ros2", "ros2-out", &[("estimate", "estimate")], &[])
        .params("ros2", params)
}
