//! The tower fix end to end: the real CTU Danube tower model found in simulated
//! scans from every side and range, `pylonloc perceive` and `pylonloc model` on
//! real files, bad model files, and the filter -> segment -> icp stages as
//! processes. Skips with a message when the data folder is absent.

mod support;

use std::path::{Path, PathBuf};
use std::process::Command;

use pylonloc_common::angle::wrap;
use pylonloc_common::msg::{PointXYZI, Pose};
use pylonloc_common::perception::perceive::{perceive, PerceiveParams};
use pylonloc_common::perception::tower_localizer::NoFix;
use pylonloc_common::perception::tower_localizer::TowerLocalizer;
use pylonloc_common::perception::tower_map::TowerMap;
use pylonloc_common::sim::simulation::Simulation;
use support::{stdout_json, PYLONLOC};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
}

fn have_data() -> bool {
    support::emi_data()
}

fn pylonloc(args: &[&str]) -> std::process::Output {
    Command::new(PYLONLOC)
        .args(args)
        .current_dir(repo(""))
        .output()
        .expect("run pylonloc")
}

#[test]
fn the_real_tower_model_is_found_from_every_side_and_range_despite_a_bad_prior() {
    if !have_data() {
        return;
    }
    let scenario = repo("scenarios/emi.toml");
    let sim = Simulation::load(&scenario).unwrap();
    let map = TowerMap::load(&scenario).unwrap();
    assert_eq!(
        map.models[0].symmetry, 2,
        "the Danube tower is 2-fold symmetric"
    );
    let params = PerceiveParams::default();
    let mut points = vec![PointXYZI::default(); sim.lidar.points_per_scan()];
    let (mut scans, mut fixes, mut good) = (0, 0, 0);
    let mut worst: f64 = 0.0;
    // Every 2.5 s: all five orbit legs (8 to 35 m, and 5 m over the top), all sides.
    for k in (0..sim.scans()).step_by(25) {
        sim.scan_into(k, &mut points);
        let truth = Pose::from_isometry(&sim.sensor_pose(sim.scan_time(k)));
        // A prior as EMI leaves it: metres off, the compass tens of degrees off.
        let prior = Pose {
            x: truth.x + 2.5,
            y: truth.y - 1.5,
            yaw: truth.yaw + 25f64.to_radians(),
            ..truth
        };
        let mut localizer = TowerLocalizer::new(TowerMap::load(&scenario).unwrap(), params.icp);
        let report = perceive(&points, &prior, &mut localizer, &params);
        scans += 1;
        if let Some(fix) = report.fix {
            fixes += 1;
            let e = (fix.position[0] - truth.x).hypot(fix.position[1] - truth.y);
            let he = wrap(fix.heading - truth.yaw).to_degrees().abs();
            worst = worst.max(e);
            if e < 0.6 && he < 5.0 {
                good += 1;
            }
            assert!(
                e < 1.5 && he < 15.0,
                "scan {k}: fix {e:.2} m, {he:.1} deg off"
            );
        }
    }
    eprintln!("{fixes} fixes in {scans} scans, {good} within 0.6 m and 5 deg, worst {worst:.2} m");
    assert!(fixes * 10 >= scans * 7, "{fixes} fixes in {scans} scans");
    assert!(
        good * 10 >= fixes * 8,
        "{good} of {fixes} fixes within 0.6 m and 5 deg"
    );
}

#[test]
fn once_a_scan_has_a_fix_another_tower_is_searched_only_when_asked() {
    if !have_data() {
        return;
    }
    let scenario = repo("scenarios/emi.toml");
    let sim = Simulation::load(&scenario).unwrap();
    let mut points = vec![PointXYZI::default(); sim.lidar.points_per_scan()];
    let not_searched = "not searched: a larger candidate gave the fix";
    let run = |points: &[PointXYZI], prior: &Pose, search_after_fix: bool| {
        let mut params = PerceiveParams::default();
        params.icp.search_after_fix = search_after_fix;
        let mut localizer = TowerLocalizer::new(TowerMap::load(&scenario).unwrap(), params.icp);
        perceive(points, prior, &mut localizer, &params)
    };
    let mut checked = 0;
    // The EMI flight sees two towers at once on parts of its orbits.
    for k in (0..sim.scans()).step_by(20) {
        sim.scan_into(k, &mut points);
        let prior = Pose::from_isometry(&sim.sensor_pose(sim.scan_time(k)));
        let quick = run(&points, &prior, false);
        let outcomes = |r: &pylonloc_common::perception::perceive::PerceiveReport| {
            r.candidates
                .iter()
                .filter_map(|c| c.icp)
                .collect::<Vec<_>>()
        };
        let skipped: Vec<_> = outcomes(&quick)
            .into_iter()
            .filter(|o| o.rejected.map(NoFix::as_str) == Some(not_searched))
            .collect();
        if skipped.is_empty() {
            continue;
        }
        assert!(quick.fix.is_some(), "scan {k}: skipped without a fix");
        for o in &skipped {
            assert_eq!(o.alignments, 0, "scan {k}: {o:?}");
        }
        let full = run(&points, &prior, true);
        for o in &skipped {
            let searched = outcomes(&full)
                .into_iter()
                .find(|f| f.index == o.index)
                .unwrap();
            assert!(searched.alignments >= 5, "scan {k}: {searched:?}");
            assert_ne!(searched.rejected.map(NoFix::as_str), Some(not_searched));
        }
        // The first tower's fix is the same either way.
        let first = |r: &pylonloc_common::perception::perceive::PerceiveReport| {
            outcomes(r).into_iter().find_map(|o| o.fix)
        };
        assert_eq!(first(&quick), first(&full), "scan {k}");
        checked += 1;
    }
    assert!(checked >= 3, "only {checked} scans with a second tower");
}

#[test]
fn perceive_on_a_scan_file_reports_every_step_and_the_fix() {
    if !have_data() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let scan = dir.path().join("scan.pcd");
    let s = scan.to_str().unwrap();
    assert!(pylonloc(&["scan", "--at", "30", "--out", s])
        .status
        .success());
    let json = stdout_json(&pylonloc(&["perceive", s, "--map", "scenarios/emi.toml"]));
    let r = &json["report"];
    let f = &r["filter"];
    assert_eq!(f["input"], 262_144);
    let kept = |k: &str| f[k].as_u64().unwrap();
    assert!(kept("after_ground") < kept("after_voxel") && kept("after_voxel") < kept("after_body"));
    let candidates = r["candidates"].as_array().unwrap();
    assert!(candidates.iter().any(|c| c["accepted"] == true));
    assert!(candidates
        .iter()
        .any(|c| c["accepted"] == false && c["verdict"] != "accepted"));
    // The VIEWPOINT is the true pose: the fix lands on it.
    let (px, py) = (
        json["prior"]["x"].as_f64().unwrap(),
        json["prior"]["y"].as_f64().unwrap(),
    );
    let pos = r["fix"]["position"].as_array().unwrap();
    let e = (pos[0].as_f64().unwrap() - px).hypot(pos[1].as_f64().unwrap() - py);
    assert!(e < 0.5, "fix {e:.2} m from the true pose");
    assert_eq!(r["fix_tower_id"], 2);

    // Parameters are typed and checked.
    let bad = pylonloc(&[
        "perceive",
        s,
        "--map",
        "scenarios/emi.toml",
        "--set",
        "segment.max_tilt_deg=steep",
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("segment.max_tilt_deg"));
    // ... and a value of the right type that breaks a rule is refused by its key.
    let zero_leaf = pylonloc(&[
        "perceive",
        s,
        "--map",
        "scenarios/emi.toml",
        "--set",
        "filter.voxel.leaf_m=0",
    ]);
    assert!(!zero_leaf.status.success());
    let err = String::from_utf8_lossy(&zero_leaf.stderr);
    assert!(
        err.contains("filter.voxel.leaf_m = 0 must be above 0"),
        "{err}"
    );

    // The scan says which flight it came from: no --map needed, the same fix.
    let found = stdout_json(&pylonloc(&["perceive", s]));
    assert!(
        found["map"]
            .as_str()
            .is_some_and(|m| m.ends_with("scenarios/emi.toml")),
        "{}",
        found["map"]
    );
    assert_eq!(found["report"]["fix"], r["fix"]);
    // Without that note, perceive says what it needs and where it looked.
    std::fs::remove_file(dir.path().join("scan.pcd.json")).unwrap();
    let lost = pylonloc(&["perceive", s]);
    assert!(!lost.status.success());
    assert!(
        String::from_utf8_lossy(&lost.stderr).contains("scan.pcd.json is not there"),
        "{}",
        String::from_utf8_lossy(&lost.stderr)
    );
}

#[test]
fn a_model_cut_from_scans_localizes_another_scan() {
    if !have_data() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    // One lap of the 8 m orbit: the tower seen from four sides.
    let mut args = vec!["model".to_string(), "from-scan".to_string()];
    for at in ["3", "8", "13", "18"] {
        let f = p(&format!("s{at}.pcd"));
        assert!(pylonloc(&["scan", "--at", at, "--out", &f])
            .status
            .success());
        args.push(f);
    }
    args.extend([
        "--crop=-3,-8,-1,3,8,30".into(),
        "--out".into(),
        p("model.pcd"),
    ]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = pylonloc(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let info = stdout_json(&pylonloc(&["model", "info", &p("model.pcd")]));
    let height = info["extent"][2].as_f64().unwrap();
    assert!((15.0..24.0).contains(&height), "tower height {height}");
    assert!(
        info["points"].as_u64().unwrap()
            <= pylonloc_common::perception::model::FROM_SCAN_POINTS as u64
    );
    assert!(
        info["min"][2].as_f64().unwrap().abs() < 1e-3,
        "origin at the base"
    );
    assert_eq!(
        info["symmetry"], 2,
        "seen from all sides: the cross-arms' symmetry"
    );

    // The scans never saw the lowest metres, so the cut model's base is not the
    // ground: let ICP find z too.
    assert!(pylonloc(&["scan", "--at", "40", "--out", &p("s40.pcd")])
        .status
        .success());
    let json = stdout_json(&pylonloc(&[
        "perceive",
        &p("s40.pcd"),
        "--model",
        &p("model.pcd"),
        "--tower",
        "0,0,0",
        "--set",
        "icp.fit.icp.dof=xyz_yaw",
    ]));
    let pos = json["report"]["fix"]["position"].as_array().expect("a fix");
    let e = (pos[0].as_f64().unwrap() - json["prior"]["x"].as_f64().unwrap())
        .hypot(pos[1].as_f64().unwrap() - json["prior"]["y"].as_f64().unwrap());
    assert!(e < 0.5, "fix {e:.2} m off with the cut model");
}

#[test]
fn models_from_meshes_and_their_symmetry() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    // Four legs of a square tower as quads (OBJ) and the same as a PLY mesh.
    let mut obj = String::new();
    let mut ply_v = Vec::new();
    let mut faces = Vec::new();
    for (i, (x, y)) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
        .iter()
        .enumerate()
    {
        for (dx, z) in [(0.0, 0.0), (0.2, 0.0), (0.2, 20.0), (0.0, 20.0)] {
            obj += &format!("v {} {} {}\n", x + dx, y, z);
            ply_v.push(format!("{} {} {}", x + dx, y, z));
        }
        let b = i * 4;
        obj += &format!("f {} {} {} {}\n", b + 1, b + 2, b + 3, b + 4);
        faces.push(format!("4 {} {} {} {}", b, b + 1, b + 2, b + 3));
    }
    std::fs::write(p("legs.obj"), obj).unwrap();
    let ply = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n{}\n{}\n",
        ply_v.len(), faces.len(), ply_v.join("\n"), faces.join("\n")
    );
    std::fs::write(p("legs.ply"), ply).unwrap();
    for mesh in ["legs.obj", "legs.ply"] {
        let out = pylonloc(&[
            "model",
            "from-mesh",
            &p(mesh),
            "--points",
            "800",
            "--out",
            &p("m.pcd"),
        ]);
        assert!(
            out.status.success(),
            "{mesh}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let info = stdout_json(&pylonloc(&["model", "info", &p("m.pcd")]));
        assert_eq!(info["points"], 800, "{mesh}");
        let max = info["max"].as_array().unwrap();
        assert!(max[2].as_f64().unwrap() <= 20.0 && max[0].as_f64().unwrap() <= 1.2 + 1e-5);
        assert_eq!(info["symmetry"], 4, "{mesh}: four legs in a square");
    }
    let info = stdout_json(&pylonloc(&["model", "info", "models/lattice_tower.pcd"]));
    assert_eq!(info["symmetry"], 2, "cross-arms along one axis");
}

#[test]
fn broken_model_and_scan_files_give_errors_that_name_them() {
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    let good = std::fs::read(repo("models/lattice_tower.pcd")).unwrap();
    std::fs::write(p("truncated.pcd"), &good[..good.len() / 2]).unwrap();
    std::fs::write(p("notes.pcd"), "hello, this is not a point cloud\n").unwrap();
    std::fs::write(p("mesh.stl"), "solid nothing\nendsolid\n").unwrap();
    // A scan of nothing but NaN: no fix, no crash.
    let nan = "# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\nnan nan nan\nnan nan nan\nnan nan nan\n";
    std::fs::write(p("nan.pcd"), nan).unwrap();
    for (args, file) in [
        (
            vec![
                "perceive",
                &p("nan.pcd") as &str,
                "--model",
                &p("truncated.pcd"),
            ],
            "truncated.pcd",
        ),
        (
            vec!["perceive", &p("nan.pcd"), "--model", &p("notes.pcd")],
            "notes.pcd",
        ),
        (vec!["model", "info", &p("truncated.pcd")], "truncated.pcd"),
        (
            vec!["model", "from-mesh", &p("mesh.stl"), "--out", &p("x.pcd")],
            "mesh.stl",
        ),
    ] {
        let out = pylonloc(&args);
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(!out.status.success(), "{args:?}");
        assert!(
            err.contains(file) && !err.contains("panicked"),
            "{args:?}: {err}"
        );
    }
    let json = stdout_json(&pylonloc(&[
        "perceive",
        &p("nan.pcd"),
        "--model",
        "models/lattice_tower.pcd",
    ]));
    assert_eq!(json["report"]["filter"]["non_finite"], 3);
    assert!(json["report"]["fix"].is_null());
}

/// The simulator flying `scenario` in lockstep through filter, segment and icp,
/// whose map is the scenario's.
fn perception_pipeline(scenario: &Path) -> support::LaunchFile {
    let scenario = scenario.display();
    let file = [
        ("scan", "cloud"),
        ("gps", "odometry"),
        ("fcu", "odometry"),
        ("truth", "ground_truth"),
        ("estimate", "estimate"),
        ("filtered", "cloud"),
        ("candidates", "candidates"),
        ("clusters", "cloud"),
        ("fix", "tower_fix"),
    ]
    .into_iter()
    .fold(support::LaunchFile::new(), |file, (topic, kind)| {
        file.topic(topic, kind)
    });
    let sim_outputs = [
        ("scan", "scan"),
        ("gps", "gps"),
        ("fcu", "fcu"),
        ("truth", "truth"),
    ];
    file.stage("sim", "sim", &[("done", "estimate")], &sim_outputs)
        .set("stages.sim.ends_run", true)
        .params(
            "sim",
            &format!("scenario = \"{scenario}\"\npacing = \"lockstep\"\nlockstep_timeout_ms = 150\nset = [\"duration_s=6\"]"),
        )
        .stage("filter", "filter", &[("scan", "scan")], &[("filtered", "filtered")])
        .stage(
            "segment",
            "segment",
            &[("filtered", "filtered")],
            &[("candidates", "candidates"), ("clusters", "clusters")],
        )
        .params("segment", &format!("map = \"{scenario}\""))
        .stage(
            "icp",
            "icp",
            &[("candidates", "candidates"), ("clusters", "clusters")],
            &[("fix", "fix")],
        )
        .params("icp", &format!("map = \"{scenario}\""))
}

#[test]
fn the_perception_stages_as_processes_publish_tower_fixes_on_the_truth() {
    if !have_data() {
        return;
    }
    let scenario = repo("scenarios/emi.toml");
    let toml = perception_pipeline(&scenario).text();
    let mut p = support::Pipeline::start("tower-fix-stages", &toml, &[]);
    let out = p.cli(&["echo", "fix", "--json", "-n", "40", "--timeout", "20"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let sim = Simulation::load(&scenario).unwrap();
    let mut errors: Vec<f64> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v["payload"]["status"] == "valid")
        .map(|v| {
            let seq = v["seq"].as_u64().unwrap();
            let truth = Pose::from_isometry(&sim.sensor_pose(sim.scan_time(seq)));
            let fix = &v["payload"];
            assert!(fix["fitness"].as_f64().unwrap() <= 0.08);
            assert!(fix["covariance"][0].as_f64().unwrap() > 0.0);
            (fix["x"].as_f64().unwrap() - truth.x).hypot(fix["y"].as_f64().unwrap() - truth.y)
        })
        .collect();
    // One message per scan at least; most scans of the 8 m orbit give a fix.
    assert!(
        errors.len() >= 20,
        "{} valid fixes in 40 messages",
        errors.len()
    );
    errors.sort_by(f64::total_cmp);
    let median = errors[errors.len() / 2];
    assert!(median < 0.5, "median fix error {median:.2} m: {errors:?}");
    assert!(p.wait_exit(std::time::Duration::from_secs(120)).success());
}

/// CloudCompare also exports LAS: a model written by laspy (an independent
/// implementation) in LAS 1.2 and 1.4 reads as the very points laspy reads back, and
/// `pylonloc model info` measures it; a cut-off file is named, not a panic.
#[test]
fn a_las_model_written_by_laspy_reads_as_its_points_and_a_cut_one_is_named() {
    let Some(python) = support::python_with(&["laspy", "numpy"]) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let p = |n: &str| dir.path().join(n).display().to_string();
    let script = repo("tests/fixtures/write_las.py");
    for (version, format) in [("1.2", "3"), ("1.4", "6")] {
        let (las, xyz) = (p(&format!("m{format}.las")), p(&format!("m{format}.xyz")));
        let out = Command::new(&python)
            .arg(&script)
            .args([&las, &xyz, version, format])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let read = |f: &str| {
            pylonloc_common::io::cloud::read(Path::new(f))
                .unwrap()
                .points
        };
        let (from_las, from_text) = (read(&las), read(&xyz));
        assert_eq!(from_las.len(), 4 * 120 + 5 * 50, "LAS {version}");
        assert_eq!(from_las.len(), from_text.len());
        for (a, b) in from_las.iter().zip(&from_text) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-5, "LAS {version}: {a:?} vs {b:?}");
            }
        }
        let info = stdout_json(&pylonloc(&["model", "info", &las]));
        let extent: Vec<f64> = (0..3)
            .map(|k| info["extent"][k].as_f64().unwrap())
            .collect();
        assert!(
            (extent[0] - 6.0).abs() < 0.01
                && (extent[1] - 6.0).abs() < 0.01
                && (extent[2] - 20.0).abs() < 0.01,
            "LAS {version}: {info}"
        );
    }
    let whole = std::fs::read(p("m3.las")).unwrap();
    std::fs::write(p("cut.las"), &whole[..whole.len() / 2]).unwrap();
    let out = pylonloc(&["model", "info", &p("cut.las")]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("cut.las"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}
