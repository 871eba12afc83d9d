//! `launch.uav.toml`, the on-board pipeline, with real packets and a real MAVLink
//! peer on loopback: ouster-sdk's OS-1-128 recording sent over UDP as the sensor
//! sends it, pymavlink as the flight controller. Skips with a message without the
//! data folder or a Python with pymavlink (`PYLONLOC_PYTHON`).

mod support;

use std::process::Command;
use std::time::Duration;

#[test]
fn the_uav_launch_file_runs_on_real_packets_and_answers_the_flight_controller() {
    let (Some(pcap), Some(meta)) = (
        support::data("ouster/OS-1-128_v2.3.0_1024x10_lb_n3.pcap"),
        support::data("ouster/OS-1-128_v2.3.0_1024x10.json"),
    ) else {
        return;
    };
    let Some(python) = support::pymavlink_python() else {
        return;
    };
    support::build_stage_binaries();
    let (lidar_port, mavlink_port) = (support::free_udp_port(), support::free_udp_port());
    let root = env!("CARGO_MANIFEST_DIR");
    let toml = std::fs::read_to_string(format!("{root}/launch.uav.toml"))
        .unwrap()
        .replace("scenarios/emi.toml", &format!("{root}/scenarios/emi.toml"))
        .replace(
            "tcp/0.0.0.0:7447",
            &format!("tcp/127.0.0.1:{}", support::free_tcp_port()),
        );
    let sets = [
        format!("ouster.metadata={}", meta.canonicalize().unwrap().display()),
        format!("ouster.bind=127.0.0.1:{lidar_port}"),
        format!("fcu.listen=127.0.0.1:{mavlink_port}"),
        // The viz stage on loopback, on a port of this test's own.
        "viz.bind=127.0.0.1".to_owned(),
        format!("viz.port={}", support::free_tcp_port()),
    ];
    let mut args = Vec::new();
    for s in &sets {
        args.extend(["--set", s.as_str()]);
    }
    let mut p = support::Pipeline::spawn("uav", &toml, &args);
    p.wait_for(
        "the device stages listening",
        Duration::from_secs(60),
        |s| {
            ["ouster", "fcu"]
                .iter()
                .all(|n| support::Pipeline::stage(s, n)["state"] == "running")
        },
    );

    // The flight controller streams for 5 s; the lidar recording (3 frames) is sent
    // once meanwhile (a second pass would repeat its frame ids, which the driver
    // rightly drops as late packets).
    let script = format!("{root}/tests/fake_fcu.py");
    let fc = Command::new(&python)
        .args([script.as_str(), &mavlink_port.to_string(), "5"])
        .args(["50.380358077", "13.338793883", "341.271"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(1));
    let to = format!("127.0.0.1:{lidar_port}");
    let replay = Command::new(support::PYLONLOC)
        .args(["pcap-replay", pcap.to_str().unwrap(), "--to", &to])
        .output()
        .unwrap();
    assert!(
        replay.status.success(),
        "{}",
        String::from_utf8_lossy(&replay.stderr)
    );
    let published = |status: &serde_json::Value, stage: &str| {
        support::Pipeline::stage(status, stage)["stats"]["published"]
            .as_u64()
            .unwrap_or(0)
    };
    // Every scan goes through the perception stages (no tower in this recording:
    // the icp stage says so once per scan). Stages report once a second, each on
    // its own beat: wait until every one has.
    let stages = ["ouster", "filter", "segment", "icp"];
    let status = p.wait_for(
        "three scans through every stage",
        Duration::from_secs(20),
        |s| stages.iter().all(|stage| published(s, stage) >= 3),
    );
    let fc = fc.wait_with_output().unwrap();
    assert!(fc.status.success());
    let summary: serde_json::Value = serde_json::from_slice(&fc.stdout).unwrap();
    // launch.uav.toml puts the chain on core 1 at nice -5 (a machine without
    // core 1 or the right to lower nice runs it without, with a warning).
    let cpu1 = std::thread::available_parallelism().is_ok_and(|n| n.get() > 1);
    let root = unsafe { libc::geteuid() } == 0;
    for stage in stages {
        let placement = support::Pipeline::stage(&status, stage)["placement"]
            .as_str()
            .unwrap_or_default()
            .to_owned();
        assert_eq!(
            placement.starts_with("cpus 1 "),
            cpu1,
            "{stage}: {placement}"
        );
        assert_eq!(
            placement.ends_with(" nice -5"),
            root,
            "{stage}: {placement}"
        );
    }
    let stopped = p.stop();
    assert!(stopped.status.success(), "{}", stopped.stderr);
    // Every scan the driver published went through filter and segment: none lost
    // between them, whatever the beat of their reports.
    let report = p.final_report();
    let totals = |stage: &str| &support::Pipeline::stage(&report["status"], stage)["totals"];
    let scans = totals("ouster")["published"].as_u64().unwrap();
    assert!(
        scans >= 3,
        "the driver published {scans} scans\n{}",
        stopped.stderr
    );
    for stage in ["filter", "segment"] {
        let t = totals(stage);
        assert_eq!(t["received"].as_u64(), Some(scans), "{stage}: {t}");
        assert_eq!(t["gaps"].as_u64(), Some(0), "{stage}: {t}");
    }
    // The viz stage watched it all (scans, clusters, fixes, estimates) on its
    // own port, without a viewer: nothing held the chain for it.
    let viz = totals("viz");
    assert!(viz["received"].as_u64().unwrap_or(0) >= scans, "viz: {viz}");
    assert_eq!(viz["errors"].as_u64(), Some(0), "viz: {viz}");
    // And the fused estimate reached the flight controller.
    let n = summary["odometry"].as_u64().unwrap();
    assert!(
        n >= 50,
        "{n} ODOMETRY messages reached the flight controller: {summary}"
    );
    // North as the GPS said it, error included (no tower in this recording).
    let x = summary["last"]["x"].as_f64().unwrap();
    let north = summary["gps_mean_ned"][0].as_f64().unwrap();
    assert!((x - north).abs() < 0.5, "{summary}");
}
