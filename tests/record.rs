//! Recording: a simulated flight's topics written to MCAP by the `record` stage and
//! read back by Foxglove's own Python libraries (`mcap`, `mcap-ros2-support`), which
//! decode every message from the schemas in the file, and by `rosbags`, which
//! decodes them with its own ROS 2 type definitions.

mod support;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use support::{paced_by_recorder, with_recorder, LaunchFile, Pipeline};

#[test]
fn a_recorded_flight_reads_back_in_mcap_and_rosbags_with_the_estimates_of_the_run() {
    let Some(python) = support::python_with(&["mcap", "mcap_ros2", "rosbags"]) else {
        return;
    };
    let toml = paced_by_recorder(with_recorder(LaunchFile::main()))
        .set(
            "stages.sim.params.set",
            support::array(&["duration_s=5", "lidar.columns=512"]),
        )
        // The sim waits for the last answer, so every estimate is out before the
        // run ends, on a loaded machine too.
        .set("stages.sim.params.lockstep_timeout_ms", 3000)
        .text();
    let mut p = Pipeline::spawn("record", &toml, &[]);
    let status = p.wait_exit(Duration::from_secs(300));
    let out = p.stop_exited();
    assert!(status.success(), "{}", out.stderr);
    assert!(out.stderr.contains("record: "), "{}", out.stderr);

    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/read_mcap.py");
    let read = Command::new(python)
        .arg(script)
        .arg(p.path("flight.mcap"))
        .output()
        .unwrap();
    assert!(
        read.status.success(),
        "{}",
        String::from_utf8_lossy(&read.stderr)
    );
    let file: serde_json::Value = serde_json::from_slice(&read.stdout).unwrap();
    assert_eq!(file["profile"], "ros2");
    let topic = |name: &str| &file["topics"][format!("/uav1/pylonloc/{name}")];
    let scan = topic("scan");
    assert_eq!(scan["type"], "sensor_msgs/msg/PointCloud2", "{file:#}");
    assert_eq!(scan["encoding"], "cdr");
    // Paced by the recorder, so none of the 5 s at 10 Hz is lost from its 2-deep
    // cloud buffer however starved it is; it counts no gap either.
    let report = p.final_report();
    let gaps = &Pipeline::stage(&report["status"], "record")["totals"]["gaps"];
    assert_eq!(scan["count"], 50, "scans recorded, counted lost {gaps}");
    assert_eq!(gaps, 0);
    assert_eq!(scan["points"], 512 * 128);
    assert_eq!(
        scan["fields"],
        serde_json::json!([["x", 0, 7], ["y", 4, 7], ["z", 8, 7], ["intensity", 12, 7]])
    );
    for name in ["gps", "fcu", "estimate", "gps_only"] {
        assert_eq!(topic(name)["type"], "nav_msgs/msg/Odometry", "{name}");
    }
    assert_eq!(topic("clusters")["type"], "sensor_msgs/msg/PointCloud2");
    assert_eq!(
        topic("fix")["type"],
        "geometry_msgs/msg/PoseWithCovarianceStamped"
    );
    // Beside every topic its native form (what a bit-for-bit replay reads), which
    // ROS tools read as plain labelled bytes: one per message, a fix's even when it
    // is no fix.
    for name in [
        "scan", "gps", "fcu", "estimate", "gps_only", "clusters", "fix",
    ] {
        let native = topic(&format!("{name}/native"));
        assert_eq!(native["type"], "std_msgs/msg/UInt8MultiArray", "{name}");
        assert_eq!(native["label"], "pylonloc-native-2", "{name}");
        assert!(native["bytes"].as_u64().unwrap() > 50, "{name}: {native}");
    }
    assert_eq!(topic("scan/native")["count"], topic("scan")["count"]);
    assert_eq!(
        topic("estimate/native")["count"],
        topic("estimate")["count"]
    );
    assert_eq!(topic("fix/native")["count"], 50, "one fix message per scan");
    let fixes = file["fixes"].as_array().unwrap();
    assert!(
        fixes.len() >= 10 && fixes.len() as u64 == topic("fix")["count"].as_u64().unwrap(),
        "{} fixes",
        fixes.len()
    );
    assert_eq!(topic("gps")["count"], 50, "GPS at 10 Hz");

    // The estimates in the file are the run's: the eval stage's TUM trajectory of
    // the same run, row by row.
    let rows = pylonloc_common::eval::tum::read(&p.path("out/stamped_traj_estimate.txt")).unwrap();
    let recorded = file["estimate"].as_array().unwrap();
    assert!(rows.len() > 400, "{} estimates", rows.len());
    assert_eq!(recorded.len(), rows.len(), "{}", out.stderr);
    for (r, e) in rows.iter().zip(recorded) {
        let e: Vec<f64> = e
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for (i, axis) in ["x", "y", "z"].iter().enumerate() {
            assert!((r.p[i] - e[1 + i]).abs() < 2e-6, "{axis}: {r:?} vs {e:?}");
        }
        assert!(e[5] > 0.0, "a covariance");
    }

    // Valid fixes are poses within metres of the fused estimate at their capture,
    // with the fit's covariance.
    for f in fixes {
        let t = f[0].as_f64().unwrap() / 1e9;
        let near = rows
            .iter()
            .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
            .unwrap();
        let d = (f[1].as_f64().unwrap() - near.p[0]).hypot(f[2].as_f64().unwrap() - near.p[1]);
        assert!(d < 3.0, "fix {f} is {d} m from the estimate {near:?}");
        assert!(f[4].as_f64().unwrap() > 0.0, "variance of x: {f}");
    }

    // rosbags, with its own message definitions, reads the same file the same way.
    let rb = &file["rosbags"];
    for (name, t) in file["topics"].as_object().unwrap() {
        assert_eq!(rb["topics"][name]["type"], t["type"], "{name}");
        assert_eq!(rb["topics"][name]["count"], t["count"], "{name}");
    }
    assert_eq!(rb["topics"]["/uav1/pylonloc/scan"]["points"], 512 * 128);
    assert_eq!(
        rb["topics"]["/uav1/pylonloc/scan"]["data_bytes"],
        512 * 128 * 16
    );
    assert_eq!(rb["estimate"], file["estimate"]);
}
