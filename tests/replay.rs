//! Recorded logs in: ROS 1 bags (uncompressed, bz2, lz4) and ROS 2 MCAP bags written
//! by the Python `rosbags` package, an implementation independent of pylonloc, read
//! by pylonloc's readers and replayed through the `replay` stage.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use pylonloc_common::geo::LocalFrame;
use pylonloc_common::io::log::{self, LogMessage};
use pylonloc_common::msg::{OdometrySource, PointXYZI};
use pylonloc_common::ros::convert;
use pylonloc_common::ros::msgs::{NavSatFix, Odometry, PointCloud2};
use pylonloc_common::ros::pointcloud2::decode_points;
use support::{LaunchFile, Pipeline};

const KINDS: [&str; 4] = ["ros1", "ros1-bz2", "ros1-lz4", "mcap"];
const CLOUD: &str = "/uav1/os_cloud_nodelet/points";
const ODOM: &str = "/uav1/hw_api/odometry";
const FIX: &str = "/uav1/hw_api/gnss";
const T0_NS: u64 = 1_700_000_000_000_000_000;

/// Writes a log of `scans` scans with tests/fixtures/write_log.py; None (skipped,
/// reason printed) without a Python that has rosbags.
fn write_log(dir: &Path, kind: &str, scans: usize) -> Option<PathBuf> {
    let python = support::python_with(&["rosbags", "numpy"])?;
    let out = dir.join(match kind {
        "mcap" => "flight".to_string(),
        k => format!("{k}.bag"),
    });
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/write_log.py");
    let run = Command::new(python)
        .arg(script)
        .arg(&out)
        .arg(kind)
        .arg(scans.to_string())
        .output()
        .expect("run python");
    assert!(
        run.status.success(),
        "write_log.py {kind}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    Some(out)
}

fn messages(path: &Path) -> Vec<LogMessage> {
    log::open(path)
        .unwrap()
        .collect::<Result<Vec<_>, _>>()
        .unwrap()
}

#[test]
fn logs_written_by_rosbags_read_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    for kind in KINDS {
        let Some(path) = write_log(dir.path(), kind, 5) else {
            return;
        };
        let all = messages(&path);
        let on = |topic: &'static str| all.iter().filter(move |m| &*m.topic == topic);
        assert_eq!(on(CLOUD).count(), 5, "{kind}");
        assert_eq!(on(ODOM).count(), 10, "{kind}");
        assert_eq!(on(FIX).count(), 3, "{kind}");
        assert!(
            all.windows(2).all(|w| w[0].log_time_ns <= w[1].log_time_ns),
            "{kind}: not in time order"
        );

        for (k, m) in on(CLOUD).enumerate() {
            assert_eq!(&*m.datatype, "sensor_msgs/msg/PointCloud2", "{kind}");
            let cloud = PointCloud2::decode(&m.data, m.encoding.unwrap()).unwrap();
            assert_eq!(cloud.header.stamp_ns, T0_NS + k as u64 * 100_000_000 + 1);
            assert_eq!(cloud.header.frame_id, "uav1/os_sensor");
            let mut points = Vec::new();
            let shape = decode_points(&cloud, 1 << 20, &mut points).unwrap();
            assert_eq!((shape.width, shape.height, shape.non_finite), (16, 4, 1));
            assert!(points[3].x.is_nan(), "{kind}: the NaN point moved");
            // row 2, column 5
            assert_eq!(
                points[2 * 16 + 5],
                PointXYZI::new(2.5 + k as f32, 2.0, 2.0, 105.0),
                "{kind} scan {k}"
            );
        }

        for (i, m) in on(ODOM).enumerate() {
            let ros = Odometry::decode(&m.data, m.encoding.unwrap()).unwrap();
            let o = convert::odometry(&ros, OdometrySource::FlightController).unwrap();
            let t = i as f64 * 0.05;
            assert!((o.x - (10.0 + t)).abs() < 1e-9, "{kind}: x {}", o.x);
            assert_eq!((o.y, o.z), (-5.0, 30.0));
            assert!(
                (o.heading - 0.1).abs() < 1e-12,
                "{kind}: heading {}",
                o.heading
            );
            assert!((o.horizontal_sigma - 0.5).abs() < 1e-12);
            // The body-frame twist (1 m/s forward) turned by the heading.
            assert!((o.vx - 0.1f64.cos()).abs() < 1e-12 && (o.vy - 0.1f64.sin()).abs() < 1e-12);
        }

        let frame = LocalFrame::new(50.0, 14.0, 300.0);
        for (j, m) in on(FIX).enumerate() {
            let fix = NavSatFix::decode(&m.data, m.encoding.unwrap()).unwrap();
            let g = convert::gps_fix(&fix, &frame).unwrap();
            // 1e-5 deg of latitude at 50 deg N is 1.11234 m (WGS84 meridian radius).
            assert!(
                (g.y - 1.11234 * j as f64).abs() < 1e-3,
                "{kind}: north {}",
                g.y
            );
            assert!(g.x.abs() < 1e-6 && (g.z - 1.0).abs() < 1e-3, "{kind}");
            assert!((g.horizontal_sigma - 2.0).abs() < 1e-12);
            assert!((g.vertical_sigma - 4.0).abs() < 1e-12);
        }
    }
}

#[test]
fn a_cut_off_log_gives_every_message_before_the_cut_and_names_where() {
    let dir = tempfile::tempdir().unwrap();
    for kind in ["ros1", "ros1-lz4", "mcap"] {
        let Some(path) = write_log(dir.path(), kind, 20) else {
            return;
        };
        let file = if path.is_dir() {
            std::fs::read_dir(&path)
                .unwrap()
                .flatten()
                .map(|e| e.path())
                .find(|p| p.extension().is_some_and(|e| e == "mcap"))
                .unwrap()
        } else {
            path
        };
        let full = messages(&file).len();
        let bytes = std::fs::read(&file).unwrap();
        let cut = dir.path().join(format!("cut-{kind}"));
        std::fs::write(&cut, &bytes[..bytes.len() * 6 / 10]).unwrap();

        let mut good = 0;
        let mut error = None;
        for m in log::open(&cut).unwrap() {
            match m {
                Ok(_) => good += 1,
                Err(e) => error = Some(e),
            }
        }
        let e = error.unwrap_or_else(|| panic!("{kind}: a cut-off file read without error"));
        assert!(
            good > 0 && good < full,
            "{kind}: {good} of {full} before the cut"
        );
        let text = e.to_string();
        assert!(text.contains(&cut.display().to_string()), "{text}");
        assert!(text.contains("at byte"), "{text}");
    }
}

#[test]
fn garbage_and_unsupported_files_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(&str, &[u8], &str); 3] = [
        ("a.bag", b"#ROSBAG V1.2\nold", "V1.2"),
        ("b.db3", b"SQLite format 3\0...", "ros2 bag convert"),
        ("c.mcap", b"hello", "neither a ROS 1 bag"),
    ];
    for (name, bytes, says) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let e = log::open(&path).err().unwrap().to_string();
        assert!(e.starts_with(&path.display().to_string()), "{e}");
        assert!(e.contains(says), "{e}");
    }
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let e = log::open(&empty).err().unwrap().to_string();
    assert!(e.contains("without an .mcap file"), "{e}");
}

/// A replay of `file` at `pacing` into a sink; `extra` is TOML added to the
/// replay's parameters.
fn replay_launch(file: &Path, pacing: &str, extra: &str) -> LaunchFile {
    LaunchFile::new()
        .topic("scan", "cloud")
        .topic("gps", "odometry")
        .topic("fcu", "odometry")
        .topic("scan_done", "estimate")
        .stage(
            "replay",
            "replay",
            &[("done", "scan_done")],
            &[("scan", "scan"), ("gps", "gps"), ("fcu", "fcu")],
        )
        .set("stages.replay.ends_run", true)
        .params(
            "replay",
            &format!(
                "file = {file:?}\norigin = [50.0, 14.0, 300.0]\npacing = \"{pacing}\"\n\
                 lockstep_timeout_ms = 100\n{extra}"
            ),
        )
        .stage("sink", "sink", &[("in", "scan")], &[])
        .params("sink", "seq_log = \"{dir}/seq.log\"")
}

#[test]
fn the_replay_stage_publishes_every_scan_with_the_flight_controller_pose() {
    let dir = tempfile::tempdir().unwrap();
    // A ROS cloud does not say how long its sweep took: only `sweep_s` does.
    for (kind, pacing, sweep, sweep_ns) in [
        ("ros1-bz2", "lockstep", "sweep_s = 0.1", 100_000_000.0),
        ("mcap", "realtime", "", 0.0),
    ] {
        let Some(path) = write_log(dir.path(), kind, 8) else {
            return;
        };
        let mut p = Pipeline::spawn(
            &format!("replay-{kind}"),
            &replay_launch(&path, pacing, sweep).text(),
            &[],
        );
        let status = p.wait_exit(Duration::from_secs(60));
        let out = p.stop_exited();
        assert!(status.success(), "{kind}: {}", out.stderr);
        assert_eq!(
            p.sink_clouds(),
            (0..8).map(|k| (k, 64)).collect::<Vec<_>>(),
            "{kind}: {}",
            out.stderr
        );
        // Scan k is captured at k * 0.1 s + 1 ns of the log; the flight controller
        // was at x = 10 + t, heading 0.1 rad (its samples are 50 ms apart).
        let lines = p.sink_lines();
        let t0 = lines[0][3];
        for (k, l) in lines.iter().enumerate() {
            let t = (l[3] - t0) / 1e9;
            assert!(
                (t - k as f64 * 0.1).abs() < 1e-6,
                "{kind}: scan {k} at {t} s"
            );
            assert!(
                (l[4] - (10.0 + t)).abs() < 0.051,
                "{kind}: scan {k} at x {}",
                l[4]
            );
            assert_eq!((l[5], l[6]), (-5.0, 30.0), "{kind}");
            assert!((l[7] - 0.1).abs() < 1e-9, "{kind}: yaw {}", l[7]);
            assert_eq!(l[8], sweep_ns, "{kind}: sweep time of scan {k}");
        }
        assert!(
            out.stderr
                .contains("replay: 8 scans, 4 GPS, 16 FCU messages published; 0 messages skipped"),
            "{kind}: {}",
            out.stderr
        );
    }
}

#[test]
fn a_topic_of_the_wrong_type_is_skipped_with_its_name_and_a_bad_sweep_or_missing_file_stops_the_start(
) {
    let dir = tempfile::tempdir().unwrap();
    let Some(path) = write_log(dir.path(), "ros1", 3) else {
        return;
    };
    // The odometry topic named as the cloud topic: every one is skipped, by name.
    let launch = replay_launch(&path, "lockstep", "")
        .set("stages.replay.params.cloud_topic", ODOM)
        .set("stages.replay.params.odometry_topic", "")
        .text();
    let mut p = Pipeline::spawn("replay-wrong-type", &launch, &[]);
    let status = p.wait_exit(Duration::from_secs(60));
    let out = p.stop_exited();
    assert!(status.success(), "{}", out.stderr);
    assert!(
        out.stderr
            .contains(&format!("skipped `{ODOM}` (nav_msgs/msg/Odometry) at byte"))
            && out
                .stderr
                .contains("is nav_msgs/msg/Odometry, not sensor_msgs/msg/PointCloud2"),
        "{}",
        out.stderr
    );
    assert!(out.stderr.contains("6 messages skipped"), "{}", out.stderr);

    // A sweep time that is no lidar's rotation stops the start, by name.
    let e = failed_start(
        "replay-bad-sweep",
        &replay_launch(&path, "lockstep", "sweep_s = 1.5").text(),
    );
    assert!(
        e.contains("sweep_s") && e.contains("1.5 is not a lidar's rotation"),
        "{e}"
    );

    let missing = dir.path().join("nowhere.bag");
    let e = failed_start(
        "replay-missing",
        &replay_launch(&missing, "lockstep", "").text(),
    );
    assert!(e.contains(&missing.display().to_string()), "{e}");
}

/// The stderr of a pipeline that must not start.
fn failed_start(name: &str, launch: &str) -> String {
    let mut p = Pipeline::spawn(name, launch, &[]);
    let status = p.wait_exit(Duration::from_secs(60));
    let out = p.stop_exited();
    assert!(!status.success(), "{name} started: {}", out.stderr);
    out.stderr
}
