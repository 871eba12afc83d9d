//! The simulated sensor against truth: geometry, beam table, determinism, scenario
//! errors, the committed tower model, and `pylonloc scan` output files.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};
use pylonloc_common::msg::PointXYZI;
use pylonloc_common::sim::beams::BeamTable;
use pylonloc_common::sim::geometry::{Material, Primitive, Shape, V3};
use pylonloc_common::sim::lidar::{Lidar, LidarConfig};
use pylonloc_common::sim::scenario::{data_dir, Scenario};
use pylonloc_common::sim::scene::{Ground, SceneBuilder};

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// The real OS0-128 table when the data folder is there; says which one it uses.
fn beams() -> BeamTable {
    let table = BeamTable::os0_128(&data_dir()).unwrap();
    eprintln!("beam table: {}", table.source);
    table
}

fn quiet_lidar(noise: f32) -> Lidar {
    let config = LidarConfig {
        dropout: 0.0,
        self_hits: false,
        noise_near_m: noise,
        noise_far_m: noise,
        ..Default::default()
    };
    Lidar::new(config, beams())
}

fn scan_static(
    lidar: &Lidar,
    scene: &pylonloc_common::sim::scene::Scene,
    pose: Isometry3<f32>,
    seed: u64,
) -> Vec<PointXYZI> {
    let poses = vec![pose; lidar.width()];
    let mut out = vec![PointXYZI::default(); lidar.points_per_scan()];
    lidar.scan_into(scene, &poses, seed, 0, &mut out);
    out
}

#[test]
fn a_scan_of_a_plane_and_a_box_lies_on_their_surfaces_within_the_noise() {
    let sigma = 0.02;
    let (center, half, yaw) = (V3::new(8.0, 3.0, 1.5), V3::new(2.0, 1.0, 1.5), 0.4f32);
    let scene = SceneBuilder::default()
        .ground(Ground {
            z_m: 0.0,
            slope: [0.0, 0.0],
            roughness_m: 0.0,
        })
        .primitive(Primitive {
            shape: Shape::Box { center, half, yaw },
            material: Material::Vehicle,
        })
        .build();
    let lidar = quiet_lidar(sigma);
    let pose = Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 5.0),
        UnitQuaternion::from_euler_angles(0.05, -0.03, 0.3),
    );
    let points = scan_static(&lidar, &scene, pose, 1);
    let (mut on_ground, mut on_box) = (0, 0);
    let tolerance = 5.0 * sigma;
    for p in points.iter().filter(|p| p.is_finite()) {
        let w = (pose * Point3::new(p.x, p.y, p.z)).coords;
        // Distance to the box surface, in the box frame.
        let (s, c) = yaw.sin_cos();
        let d = w - center;
        let local = V3::new(c * d.x + s * d.y, -s * d.x + c * d.y, d.z);
        let outside = (local.abs() - half).map(|v| v.max(0.0)).norm();
        let inside = (local.abs() - half).max().min(0.0);
        let box_distance = outside + inside.abs();
        if w.z.abs() < tolerance {
            on_ground += 1;
        } else if box_distance < tolerance {
            on_box += 1;
        } else {
            panic!(
                "point {w:?} is on neither surface (z {}, box {box_distance})",
                w.z
            );
        }
        assert!((w - pose.translation.vector).norm() <= 50.0 + tolerance);
    }
    assert!(on_ground > 50_000, "{on_ground}");
    assert!(on_box > 1_000, "{on_box}");
}

#[test]
fn beam_elevations_match_the_table() {
    let lidar = quiet_lidar(0.0);
    let scene = SceneBuilder::default()
        .primitive(Primitive {
            shape: Shape::Sphere {
                center: V3::zeros(),
                radius: 15.0,
            },
            material: Material::Concrete,
        })
        .build();
    let points = scan_static(&lidar, &scene, Isometry3::identity(), 2);
    let w = lidar.width();
    let sensor_to_lidar = lidar.beams.lidar_to_sensor.inverse();
    let mut checked = 0;
    for ring in 0..lidar.beams.beams() {
        let expected = lidar.beams.altitudes_deg[ring].to_radians();
        for col in (0..w).step_by(97) {
            let p = points[ring * w + col];
            // Far returns drop out now and then, even without base dropout.
            if !p.is_finite() {
                continue;
            }
            checked += 1;
            let l = (sensor_to_lidar * Point3::new(p.x, p.y, p.z)).coords;
            let encoder = core::f32::consts::TAU * (1.0 - col as f32 / w as f32);
            let d = l - V3::new(encoder.cos(), encoder.sin(), 0.0) * lidar.beams.beam_origin_m;
            let elevation = (d.z / d.norm()).asin();
            assert!(
                (elevation - expected).abs() < 1e-4,
                "ring {ring}: {} vs {}",
                elevation.to_degrees(),
                expected.to_degrees()
            );
        }
    }
    assert!(checked > 128 * 20, "{checked} beams checked");
    let first = lidar.beams.altitudes_deg[0];
    let last = *lidar.beams.altitudes_deg.last().unwrap();
    if support::data("ouster/os0_128_beam_intrinsics.json").is_some() {
        // The real table is non-uniform; the spans match the datasheet.
        assert!(first > 44.0 && last < -45.0, "{first} {last}");
    } else {
        // The nominal table spans the datasheet's 90 deg exactly.
        assert_eq!((first, last), (45.0, -45.0));
    }
}

#[test]
fn the_same_seed_gives_the_same_scan_and_another_seed_another() {
    let scene = SceneBuilder::default().ground(Ground::default()).build();
    let lidar = Lidar::new(LidarConfig::default(), beams());
    let pose = Isometry3::translation(0.0, 0.0, 10.0);
    let a = scan_static(&lidar, &scene, pose, 5);
    let b = scan_static(&lidar, &scene, pose, 5);
    let c = scan_static(&lidar, &scene, pose, 6);
    let bits = |v: &[PointXYZI]| {
        v.iter()
            .map(|p| (p.x.to_bits(), p.y.to_bits(), p.z.to_bits()))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(bits(&a), bits(&c));
    // The UAV sees its own arms below it, just beyond the minimum range.
    let with_self = Lidar::new(
        LidarConfig {
            self_hits: true,
            ..Default::default()
        },
        beams(),
    );
    let own = scan_static(&with_self, &scene, pose, 5);
    let close = own
        .iter()
        .filter(|p| p.is_finite() && (p.x * p.x + p.y * p.y + p.z * p.z).sqrt() < 0.6)
        .count();
    assert!(close > 100, "{close} self hits");
}

#[test]
fn a_full_scenario_sees_the_real_tower_model_when_the_data_is_there() {
    let path = data_dir()
        .join("ctu_aerialcore/models/three_power_towers/pcd/three_power_towers_wo_sidewires.pcd");
    if !path.is_file() {
        support::skip(format_args!(
            "{} not found (set PYLONLOC_DATA)",
            path.display()
        ));
        return;
    }
    let sim = pylonloc_common::sim::load_with_overrides(&repo("scenarios/emi.toml"), &[]).unwrap();
    let danube = &sim.models.iter().find(|(n, _)| n == "danube").unwrap().1;
    // The cropped middle tower of CTU's model: 22.8 m tall, cross-arms to +-7 m.
    assert!(
        (danube.height_m() - 22.83).abs() < 0.05,
        "{}",
        danube.height_m()
    );
    let k = 100;
    let mut points = vec![PointXYZI::default(); sim.lidar.points_per_scan()];
    sim.scan_into(k, &mut points);
    let pose = sim.sensor_pose(sim.scan_time(k));
    let on_tower = points
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| (pose * Point3::new(p.x, p.y, p.z)).coords)
        .filter(|w| w.x.abs() < 2.5 && w.y.abs() < 7.5 && w.z > 1.0)
        .count();
    assert!(
        on_tower > 2_000,
        "{on_tower} returns from the middle tower at 8 m"
    );
}

#[test]
fn a_bad_scenario_names_file_line_and_field() {
    let text = std::fs::read_to_string(repo("scenarios/corridor.toml")).unwrap();
    let cases = [
        (
            text.replace("offset_m = 10.0", "ofset_m = 10.0"),
            "ofset_m",
            "ofset_m",
        ),
        (
            text.replace(
                "model = \"lattice\"\nyaw_deg = 85.0",
                "model = \"latice\"\nyaw_deg = 85.0",
            ),
            "latice",
            "unknown model `latice`",
        ),
        (
            text.replace("from = 3", "from = 9"),
            "from = 9",
            "no tower with id 9",
        ),
        (
            text.replace("roughness_m = 0.08", "roughness_m = \"rough\""),
            "roughness_m",
            "invalid type",
        ),
        // Parsed, then refused by the sensor's own rule: at the value's line too.
        (
            text.replace("emi_range_m = 12.0", "emi_range_m = -12.0"),
            "emi_range_m",
            "gps.emi_range_m = -12 must be above 0",
        ),
    ];
    for (bad, needle, expect) in cases {
        assert_ne!(bad, text, "{needle}: replacement did not apply");
        let line = bad.lines().position(|l| l.contains(needle)).unwrap() + 1;
        let err = Scenario::parse(&bad, "corridor.toml")
            .unwrap_err()
            .to_string();
        assert!(err.starts_with(&format!("corridor.toml:{line}:")), "{err}");
        assert!(err.contains(expect), "{err}");
    }
}

#[test]
fn the_committed_lattice_model_is_what_the_generator_writes() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lattice_tower.pcd");
    let status = Command::new(support::PYLONLOC)
        .args(["gen-tower", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    assert_eq!(
        std::fs::read(&out).unwrap(),
        std::fs::read(repo("models/lattice_tower.pcd")).unwrap(),
        "run `pylonloc gen-tower`"
    );
}

/// `pylonloc scan` on the corridor scenario at t = 5 s.
fn run_scan(extra: &[&str], out: &Path) {
    let result = Command::new(support::PYLONLOC)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["scan", "--scenario", "scenarios/corridor.toml", "--at", "5"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        result.status.success(),
        "{}",
        String::from_utf8_lossy(&result.stderr)
    );
}

#[test]
fn pylonloc_scan_writes_a_pcd_that_reads_back_and_a_png() {
    let dir = tempfile::tempdir().unwrap();
    let pcd = dir.path().join("scan.pcd");
    run_scan(&["--set", "lidar.columns=1024"], &pcd);
    let points = pylonloc_common::io::cloud::pcd::read_xyz(&pcd).unwrap();
    assert_eq!(points.len(), 1024 * 128);
    assert!(points.iter().filter(|p| p[0].is_finite()).count() > 20_000);
    let header = String::from_utf8_lossy(&std::fs::read(&pcd).unwrap()[..300]).to_string();
    assert!(
        header.contains("WIDTH 1024") && header.contains("HEIGHT 128"),
        "{header}"
    );
    let viewpoint = header
        .lines()
        .find(|l| l.starts_with("VIEWPOINT"))
        .unwrap()
        .to_owned();
    assert_ne!(
        viewpoint, "VIEWPOINT 0 0 0 1 0 0 0",
        "the sensor pose is missing"
    );

    let png = dir.path().join("scan.png");
    run_scan(&[], &png);
    assert_eq!(&std::fs::read(&png).unwrap()[..8], b"\x89PNG\r\n\x1a\n");
}

/// The sim stage flying `scenario` for `duration_s` at 1024 columns into a sink
/// that logs every scan's seq.
fn sim_pipeline(scenario: &str, duration_s: u32) -> support::LaunchFile {
    let sim_params = format!(
        "scenario = \"{}\"\nset = [\"duration_s={duration_s}\", \"lidar.columns=1024\"]",
        repo(scenario).display()
    );
    let outputs = [
        ("scan", "scan"),
        ("gps", "gps"),
        ("fcu", "fcu"),
        ("truth", "truth"),
    ];
    support::LaunchFile::new()
        .topic("scan", "cloud")
        .topic("gps", "odometry")
        .topic("fcu", "odometry")
        .topic("truth", "ground_truth")
        .stage("sim", "sim", &[], &outputs)
        .set("stages.sim.ends_run", true)
        .params("sim", &sim_params)
        .stage("sink", "sink", &[("in", "scan")], &[])
        .params("sink", "seq_log = \"{dir}/seq.log\"")
}

#[test]
fn the_sim_stage_publishes_every_scan_of_a_flight_and_ends_the_run() {
    let toml = sim_pipeline("scenarios/corridor.toml", 5).text();
    let mut p = support::Pipeline::start("sim-flight", &toml, &[]);
    // GPS fixes come at 10 Hz.
    let out = p.cli(&["echo", "gps", "-n", "3", "--timeout", "3"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let echo = String::from_utf8_lossy(&out.stdout).to_string();
    assert_eq!(echo.lines().count(), 3, "{echo}");
    assert!(
        echo.lines()
            .all(|l| l.starts_with("uav1/gps seq=") && l.contains("frame=uav1/gps")),
        "{echo}"
    );

    // The flight lasts 5 s: the launcher stops by itself, successfully.
    let status = p.wait_exit(std::time::Duration::from_secs(120));
    assert!(status.success());
    let seqs = p.seq_log();
    assert_eq!(seqs.first(), Some(&0));
    support::assert_contiguous(&seqs);
    assert_eq!(seqs.len(), 50, "every scan of a 5 s flight");
    assert!(
        p.sink_clouds().iter().all(|&(_, n)| n == 131_072),
        "organised 1024x128 clouds"
    );
}

#[test]
fn in_lockstep_the_flight_runs_on_without_a_wall_clock_and_loses_no_scan() {
    // Nobody answers on `done` here, so every scan is released by the timeout.
    let toml = sim_pipeline("scenarios/corridor.toml", 4)
        .topic("estimate", "estimate")
        .set(
            "stages.sim.inputs",
            support::inline(&[("done", "estimate")]),
        )
        .params("sim", "pacing = \"lockstep\"\nlockstep_timeout_ms = 20")
        .text();
    let mut p = support::Pipeline::spawn("sim-lockstep", &toml, &[]);
    let status = p.wait_exit(std::time::Duration::from_secs(120));
    assert!(status.success());
    let seqs = p.seq_log();
    assert_eq!(seqs.first(), Some(&0));
    support::assert_contiguous(&seqs);
    assert_eq!(seqs.len(), 40, "every scan of a 4 s flight");
}

#[test]
fn the_filter_stage_turns_simulated_scans_into_levelled_groundless_clouds() {
    let toml = sim_pipeline("scenarios/emi.toml", 3)
        .topic("filtered", "cloud")
        .stage(
            "filter",
            "filter",
            &[("scan", "scan")],
            &[("filtered", "filtered")],
        )
        .set("stages.sink.inputs", support::inline(&[("in", "filtered")]))
        .text();
    if !support::emi_data() {
        return;
    }
    let mut p = support::Pipeline::spawn("filter-stage", &toml, &[]);
    assert!(p.wait_exit(std::time::Duration::from_secs(120)).success());
    let rows = p.sink_clouds();
    let seqs: Vec<u64> = rows.iter().map(|r| r.0).collect();
    support::assert_contiguous(&seqs);
    assert_eq!(seqs.len(), 30, "every scan of a 3 s flight");
    // 131,072 beams in, a few thousand voxels of tower, wires and trees out.
    for (seq, points) in rows {
        assert!(
            (500..30_000).contains(&points),
            "scan {seq}: {points} points after filtering"
        );
    }
}

#[test]
fn a_recorded_drone_flight_is_replayed_beside_the_tower_at_its_real_speeds() {
    let track =
        data_dir().join("ctu_slam_trajectories/bull_rock_cave/0_front/trajectory_groundtruth.txt");
    if !track.is_file() {
        support::skip(format_args!(
            "{} not found (set PYLONLOC_DATA)",
            track.display()
        ));
        return;
    }
    let sim =
        pylonloc_common::sim::load_with_overrides(&repo("scenarios/recorded.toml"), &[]).unwrap();
    assert!(
        (sim.duration_s() - 120.0).abs() < 0.1,
        "{}",
        sim.duration_s()
    );
    let start = sim.truth(0.0).position;
    assert!(
        (start.x + 12.0).abs() < 1e-6
            && (start.y + 8.0).abs() < 1e-6
            && (start.z - 6.0).abs() < 1e-6
    );
    // The recorded mission averaged 0.65 m/s; a UAV of that kind stays under 5 m/s.
    let speeds: Vec<f64> = (0..1200)
        .map(|i| sim.truth(i as f64 * 0.1).velocity.norm())
        .collect();
    let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
    assert!(mean > 0.1 && mean < 2.0, "mean speed {mean}");
    assert!(speeds.iter().all(|&v| v < 5.0));
}
