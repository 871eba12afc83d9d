//! The metric code against the peers' own numbers (evo's saved results and the
//! current release, rpg_trajectory_evaluation's reference outputs), read in place
//! from the data folder. Skips with a message when it is absent.

mod support;

use nalgebra::Vector3;
use pylonloc_common::eval::align::{position_yaw, residuals, umeyama_se3};
use pylonloc_common::eval::metrics::Stats;
use pylonloc_common::eval::rpe::{
    pairs_by_path, path_length, relative_errors_at, subtrajectory_lengths, translation_errors,
};
use pylonloc_common::eval::tum::{associate, read, read_kitti};
use support::data;

fn ape_se3(est: &str) -> Option<Stats> {
    let gt = read_kitti(&data("evo/test/data/KITTI_00_gt.txt")?).unwrap();
    let es = read_kitti(&data(est)?).unwrap();
    let (p, q): (Vec<Vector3<f64>>, Vec<Vector3<f64>>) = es
        .iter()
        .zip(&gt)
        .map(|(e, g)| (e.translation.vector, g.translation.vector))
        .unzip();
    let t = umeyama_se3(&p, &q);
    let errors = residuals(&t, &p, &q, false);
    Some(Stats::of(&errors))
}

#[test]
fn ape_with_se3_alignment_matches_evo_on_kitti_00() {
    let Some(orb) = ape_se3("evo/test/data/KITTI_00_ORB.txt") else {
        return;
    };
    // evo's saved orb_ape result (unchanged in evo 1.38.1).
    assert!((orb.rmse - 1.3034497145650266).abs() < 1e-6, "{orb:?}");
    assert!((orb.mean - 1.1569971285389768).abs() < 1e-6);
    assert!((orb.median - 1.065624769555848).abs() < 1e-6);
    assert!((orb.max - 3.587949120678954).abs() < 1e-6);
    let sptam = ape_se3("evo/test/data/KITTI_00_SPTAM.txt").unwrap();
    assert!((sptam.rmse - 3.738487907582613).abs() < 1e-6, "{sptam:?}");
}

#[test]
fn rpe_at_10_m_matches_the_current_evo_release() {
    let (Some(gt), Some(orb)) = (
        data("evo/test/data/KITTI_00_gt.txt"),
        data("evo/test/data/KITTI_00_ORB.txt"),
    ) else {
        return;
    };
    let (gt, orb) = (read_kitti(&gt).unwrap(), read_kitti(&orb).unwrap());
    // evo 1.38.1, `evo_rpe kitti KITTI_00_gt.txt KITTI_00_ORB.txt --delta 10
    // --delta_unit m`: pairs by path length along the estimate, the first pose
    // included: 354 pairs, rmse 0.236763. The saved orb_rpe.zip (an older evo) has
    // 353 pairs and rmse 0.2262613433: that evo left the first pose out of the index
    // list, so its pairs start one segment later and there is one fewer.
    let pairs = pairs_by_path(&orb, 10.0);
    let s = Stats::of(&translation_errors(&gt, &orb, &pairs));
    assert_eq!(pairs.len(), 354);
    assert!((s.rmse - 0.236763).abs() < 1e-6, "{s:?}");
    assert!((s.mean - 0.172301).abs() < 1e-6 && (s.median - 0.138488).abs() < 1e-6);
    // evo prints 1.331392; we get 1.3313932 (1.2e-6 apart: evo composes the
    // relative poses from its own SE(3) inverse, in a different order of rounding).
    assert!((s.max - 1.331392).abs() < 5e-6, "{s:?}");
}

fn rpg_posyaw(dataset: &str, est: &str) -> Option<(usize, Stats)> {
    let dir = format!("rpg/results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_{dataset}");
    let gt = read(&data(&format!("{dir}/stamped_groundtruth.txt"))?).unwrap();
    let es = read(&data(&format!("{dir}/{est}"))?).unwrap();
    let matches = associate(&es, &gt, 0.02);
    let (p, q): (Vec<Vector3<f64>>, Vec<Vector3<f64>>) = matches
        .iter()
        .map(|&(i, j)| (Vector3::from(es[i].p), Vector3::from(gt[j].p)))
        .unzip();
    let t = position_yaw(&p, &q);
    let errors = residuals(&t, &p, &q, false);
    Some((matches.len(), Stats::of(&errors)))
}

#[test]
fn posyaw_ate_matches_rpg_on_euroc() {
    let Some((n, v102)) = rpg_posyaw("V1_02", "stamped_traj_estimate0.txt") else {
        return;
    };
    assert_eq!(n, 1355);
    assert!((v102.rmse - 0.06544980098966469).abs() < 1e-6, "{v102:?}");
    assert!((v102.max - 0.17260816995764755).abs() < 1e-6);
    let (n, mh04) = rpg_posyaw("MH_04", "stamped_traj_estimate0.txt").unwrap();
    assert_eq!(n, 1347);
    assert!((mh04.rmse - 0.168780).abs() < 1e-6, "{mh04:?}");
}

#[test]
fn the_eval_command_gives_rpg_s_figure_from_the_files() {
    let dir = "rpg/results/euroc_vislam_mono/laptop/vislam_rp/laptop_vislam_rp_V1_02";
    let (Some(gt), Some(est)) = (
        data(&format!("{dir}/stamped_groundtruth.txt")),
        data(&format!("{dir}/stamped_traj_estimate0.txt")),
    ) else {
        return;
    };
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pylonloc"))
        .arg("eval")
        .args([&gt, &est])
        .args(["--align", "posyaw", "--delta", "7.58,15.17"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["matched"], 1355);
    assert!((v["ate_trans_m"]["rmse"].as_f64().unwrap() - 0.065450).abs() < 1e-6);
    assert_eq!(v["rpe"].as_array().unwrap().len(), 2);
    let rel = v["relative"].as_array().unwrap();
    assert_eq!(rel.len(), 5);
    assert_eq!(rel[0]["length_m"], 7.58);
    assert_eq!(rel[0]["trans_m"]["count"], 1150);
    assert!((rel[0]["trans_m"]["mean"].as_f64().unwrap() - 0.15209177229938428).abs() < 1e-6);
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_pylonloc"))
        .args([
            "eval",
            gt.to_str().unwrap(),
            est.to_str().unwrap(),
            "--align",
            "sim3",
        ])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--align sim3"));
}

/// rpg's relative errors at 10-50 % of the ground truth's length, every trial
/// of rpg_reference_outputs.json: the lengths, the number of pairs and the
/// statistics of translation (m, %), yaw and rotation.
#[test]
fn relative_errors_match_rpg_per_subtrajectory_length() {
    let Some(expected) = data("rpg/expected/rpg_reference_outputs.json") else {
        return;
    };
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(expected).unwrap()).unwrap();
    let mut checked = 0;
    for (key, want) in expected.as_object().unwrap() {
        let (run, est) = key.split_once('/').unwrap();
        let dir = format!("rpg/results/euroc_vislam_mono/laptop/vislam_rp/{run}");
        let gt = read(&data(&format!("{dir}/stamped_groundtruth.txt")).unwrap()).unwrap();
        let file = format!("stamped_traj_estimate{}.txt", est.trim_start_matches("est"));
        let es = read(&data(&format!("{dir}/{file}")).unwrap()).unwrap();
        let matches = associate(&es, &gt, 0.02);
        assert_eq!(matches.len() as u64, want["n_matched"].as_u64().unwrap());
        // rpg's trajectory length is that of the whole ground truth file.
        let gt_positions: Vec<Vector3<f64>> = gt.iter().map(|s| Vector3::from(s.p)).collect();
        let length = path_length(&gt_positions);
        assert!((length - want["traj_length_m"].as_f64().unwrap()).abs() < 1e-9);
        let lengths = subtrajectory_lengths(length);
        let want_lengths: Vec<f64> = want["rel_distances"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(lengths, want_lengths, "{key}");
        let reference: Vec<_> = matches.iter().map(|&(_, j)| gt[j].isometry()).collect();
        let estimate: Vec<_> = matches.iter().map(|&(i, _)| es[i].isometry()).collect();
        for (d, errors) in relative_errors_at(&reference, &estimate, &lengths) {
            let w = &want["RE"][format!("{d}")];
            for (name, values) in [
                ("trans_m", &errors.trans_m),
                ("trans_perc", &errors.trans_perc),
                ("yaw_deg", &errors.yaw_deg),
                ("rot_deg", &errors.rot_deg),
            ] {
                let s = Stats::of(values);
                let w = &w[name];
                assert_eq!(
                    s.count as u64,
                    w["num_samples"].as_u64().unwrap(),
                    "{key} {d} {name}"
                );
                for (field, got) in [
                    ("rmse", s.rmse),
                    ("mean", s.mean),
                    ("median", s.median),
                    ("std", s.std),
                    ("min", s.min),
                    ("max", s.max),
                ] {
                    let exp = w[field].as_f64().unwrap();
                    assert!(
                        (got - exp).abs() <= 1e-6 * exp.abs().max(1.0),
                        "{key} at {d} m, {name} {field}: {got} vs rpg {exp}"
                    );
                }
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 11 * 5 * 4);
}
