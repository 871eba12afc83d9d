//! Real pylons, read in place from `$PYLONLOC_DATA`: the fourteen surveyed towers of
//! `real_towers/` with the conductors hanging from them, and the TS40K crops of
//! rural lines with ground, vegetation and wires around each support. The views
//! and the table behind these figures: `eval/real_scene.rs`, `cargo bench --bench
//! real_towers` (docs/real_towers.md).

mod support;

use std::path::Path;
use std::process::Command;

use pylonloc_common::eval::real_scene::{
    clear_views, every_other, load_real_tower, load_ts40k, one_side, real_tower_names, run_view,
    seen_centre, single_tower_map, standard_views, ts40k_files, TS40K_SUPPORT,
};
use pylonloc_common::perception::model::to_points;
use pylonloc_common::perception::perceive::PerceiveParams;
use pylonloc_common::perception::tower_map::TowerModel;
use support::{data, stdout_json, PYLONLOC};

#[test]
fn model_info_reads_the_survey_files_as_they_are() {
    let (Some(towers), Some(ts)) = (data("real_towers"), data("ts40k_samples")) else {
        return;
    };
    // SOURCE.txt: 001 has 28,208 distinct points, extent 16.7 x 12.9 x 45.2 m,
    // in a projected frame where f32 alone would keep only decimetres.
    let info = stdout_json(
        &Command::new(PYLONLOC)
            .args(["model", "info"])
            .arg(towers.join("001Tower.txt"))
            .output()
            .unwrap(),
    );
    assert_eq!(info["points"], 28208, "{info}");
    let extent: Vec<f64> = serde_json::from_value(info["extent"].clone()).unwrap();
    for (got, want) in extent.iter().zip([16.7, 12.9, 45.2]) {
        assert!((got - want).abs() < 0.06, "{extent:?}");
    }
    // The survey's frame is not the tower's: the symmetry is found about the
    // vertical through the base centre (4.6 m off the file's origin), where
    // from-scan puts the model's origin, and the note says what a map must do.
    assert_eq!(info["symmetry"], 2, "{info}");
    assert_eq!(info["symmetry_about_origin"], 1, "{info}");
    assert!(
        info["note"]
            .as_str()
            .is_some_and(|n| n.contains("base_centre")),
        "{info}"
    );
    // TS40K sample 575: 776 support points (class 15), extent 4.3 x 3.8 x 18.9 m.
    let info = stdout_json(
        &Command::new(PYLONLOC)
            .args(["model", "info", "--class", "15"])
            .arg(ts.join("sample_575.npy"))
            .output()
            .unwrap(),
    );
    assert_eq!(info["points"], 776, "{info}");
    let extent: Vec<f64> = serde_json::from_value(info["extent"].clone()).unwrap();
    for (got, want) in extent.iter().zip([4.3, 3.8, 18.9]) {
        assert!((got - want).abs() < 0.06, "{extent:?}");
    }
    // A class a plain text file cannot have is an error naming the file.
    let out = Command::new(PYLONLOC)
        .args(["model", "info", "--class", "15"])
        .arg(towers.join("001Tower.txt"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("001Tower.txt") && err.contains("class"),
        "{err}"
    );
}

/// The model `pylonloc model from-scan` cuts from a tower's survey (tower and
/// conductor files merged, conductors cut by default), loaded as a map does, and
/// where it says the model's origin lies (survey coordinates).
fn from_scan_model(towers: &Path, name: &str, dir: &Path) -> (TowerModel, [f64; 3]) {
    let out = dir.join(format!("{name}.pcd"));
    let run = Command::new(PYLONLOC)
        .args(["model", "from-scan"])
        .arg(towers.join(format!("{name}Tower.txt")))
        .arg(towers.join(format!("{name}Line.txt")))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let said = String::from_utf8_lossy(&run.stdout);
    let origin: Vec<f64> = said
        .lines()
        .find_map(|l| l.strip_prefix("origin "))
        .unwrap_or_else(|| panic!("no origin in {said}"))
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    (
        TowerModel::load(name, &out, None, [0.0; 3], None).unwrap(),
        [origin[0], origin[1], origin[2]],
    )
}

#[test]
fn every_real_tower_among_its_conductors_is_the_one_candidate_and_gives_a_fix_from_every_view() {
    let Some(towers) = data("real_towers") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let params = PerceiveParams::default();
    let names = real_tower_names(&towers);
    assert_eq!(names.len(), 14, "{names:?}");
    let mut worst = (0.0f64, 0.0f64);
    // Views of the one-side model without a fix (5 of 112 in docs/real_towers.md).
    let mut unfixed = 0;
    for name in &names {
        let tower = load_real_tower(&towers, name).unwrap();
        let scene: Vec<[f32; 3]> = tower.tower.iter().chain(&tower.lines).copied().collect();
        let (from_scan, at) = from_scan_model(&towers, name, dir.path());
        // The issue asks 0.15 m of every fix. A model from the tower's own scan
        // holds it (docs/real_towers.md: worst 0.07 m); one of every other survey
        // point, which lacks the conductors that leave the arms, does on 12 of 14
        // towers (worst 0.17 m, towers 010 and 014), so it is held to 0.2 m: what
        // is reached cannot silently get worse. A model of the side facing east
        // only is passed by how much of it the scan explains (the scan's other
        // half has no model points near, so the scan-to-model fitness refuses it)
        // and, refined with one pair per model point, gives fixes up to 0.24 m off
        // (003) and within 0.5 deg; held to 0.3 m. Most views give one, and those
        // that do not are counted.
        let half =
            |points: Vec<[f32; 3]>| TowerModel::new(name, &to_points(&points), None).unwrap();
        let models = [
            ("from-scan", from_scan, tower.in_tower_frame(at), 0.15, true),
            (
                "every other point",
                half(every_other(&tower.tower)),
                [0.0; 3],
                0.2,
                true,
            ),
            (
                "the side facing east",
                half(one_side(&tower.tower, 0.0)),
                [0.0; 3],
                0.3,
                false,
            ),
        ];
        let views = clear_views(&scene, standard_views(tower.height_m() as f64));
        for (label, model, model_at, within_m, always_fixed) in models {
            let mut map = single_tower_map(model);
            for view in &views {
                let o = run_view(&scene, view, &mut map, model_at, &params);
                let what = format!("tower {name}, model {label}, {view:?}");
                assert_eq!(o.accepted, 1, "{what}: {:?}", o.report.candidates);
                let (Some(e), Some(h)) = (o.position_error_m, o.heading_error_deg) else {
                    assert!(!always_fixed, "{what}: no fix: {:?}", o.report.candidates);
                    unfixed += 1;
                    continue;
                };
                worst = (worst.0.max(e), worst.1.max(h));
                assert!(
                    e < within_m && h < 1.0,
                    "{what}: off by {e:.3} m, {h:.2} deg"
                );
            }
        }
    }
    eprintln!(
        "worst fix of {} towers: {:.3} m, {:.2} deg; {unfixed} views of the one-side model unfixed",
        names.len(),
        worst.0,
        worst.1
    );
    assert!(
        unfixed <= 3,
        "{unfixed} of 112 views of the one-side model gave no fix"
    );
}

#[test]
fn no_ts40k_scene_gives_a_fix_away_from_its_support() {
    let Some(ts) = data("ts40k_samples") else {
        return;
    };
    let params = PerceiveParams::default();
    let files = ts40k_files(&ts);
    assert_eq!(files.len(), 8);
    let (mut fixes, mut found) = (0, 0);
    for f in &files {
        let crop = load_ts40k(f).unwrap();
        let support = crop.of_class(TS40K_SUPPORT);
        let model = TowerModel::new("support", &to_points(&support), None).unwrap();
        let mut map = single_tower_map(model);
        for view in &clear_views(&crop.points, standard_views(20.0).into_iter().take(2)) {
            let o = run_view(&crop.points, view, &mut map, [0.0; 3], &params);
            // The support as the sensor sees it, and the one accepted candidate
            // standing there.
            if o.accepted == 1 && o.accepted_near(seen_centre(&support, view), 1.0) {
                found += 1;
            }
            // Ground, vegetation and wires never give a fix: any fix is the support's.
            if let Some(e) = o.position_error_m {
                assert!(e < 1.0, "{}: a fix {e:.2} m from the truth", f.display());
            }
            // These supports are poles with cross-arms and narrow lattices: their
            // few arm points do not fix a heading, so a fix gives a position only.
            if let Some(fix) = &o.report.fix {
                fixes += 1;
                assert!(
                    !fix.heading_known(),
                    "{}: a heading from a pole ({fix:?})",
                    f.display()
                );
            }
        }
    }
    // sample_584's support is found from the first view: the check above ran.
    assert!(fixes >= 1, "no TS40K view gave a fix");
    // Samples 578, 581, 584 and 585 from both views, 575 from the second and
    // 577 from the first: the one accepted candidate stands on the support (the
    // axis its profile fits best, which the trees beside it and the bushes at its
    // foot do not pull off). The first views of 578 and 585 are turned by 30 and
    // 20 deg about the support: where the standard view puts the sensor, it
    // would sit in a tree (a 5.5 m candidate of 578's crown beside the sensor
    // was a second accepted one). In the other views of 575 and 577, and in 588
    // and 591, the ground and bushes join the pole to a stand of trees (TS40K
    // class 12, from 1.5 m off the pole outwards, 10-25 m tall, ten times its
    // points) into one cluster; the trees fill the ring around the pole at most
    // heights, and a column 7-12 m off in the stand, whose near side the sensor
    // sees as a thin shell, fits more heights. ICP's fitness rejects that column
    // (0.2-0.45 m^2) and no fix comes of it.
    assert!(
        found >= 10,
        "the support the one accepted candidate in {found} of 16 views"
    );
}
