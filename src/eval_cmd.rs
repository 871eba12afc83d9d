//! `pylonloc eval`: absolute and relative errors of a TUM trajectory against a
//! reference, in evo's and rpg's conventions, as JSON: `rpe` is evo's
//! (`--delta`), `relative` rpg's per sub-trajectory length.

use std::path::Path;

use nalgebra::{Isometry3, Vector3};
use pylonloc_common::eval::align::{position_yaw, residuals, umeyama_se3};
use pylonloc_common::eval::metrics::Stats;
use pylonloc_common::eval::rpe::{
    pairs_by_path, path_length, relative_errors_at, subtrajectory_lengths, translation_errors,
};
use pylonloc_common::eval::tum::{associate, read};

pub fn run(
    reference: &Path,
    estimate: &Path,
    align: &str,
    max_diff: f64,
    deltas: &[f64],
) -> Result<String, String> {
    let read = |path| read(path).map_err(|e| e.to_string());
    let (gt, es) = (read(reference)?, read(estimate)?);
    let matches = associate(&es, &gt, max_diff);
    if matches.len() < 3 {
        return Err(format!(
            "only {} poses of {} match {} within {max_diff} s",
            matches.len(),
            estimate.display(),
            reference.display()
        ));
    }
    let (p, q): (Vec<Vector3<f64>>, Vec<Vector3<f64>>) = matches
        .iter()
        .map(|&(i, j)| (Vector3::from(es[i].p), Vector3::from(gt[j].p)))
        .unzip();
    let t = match align {
        "se3" => umeyama_se3(&p, &q),
        "posyaw" => position_yaw(&p, &q),
        "none" => Isometry3::identity(),
        other => return Err(format!("--align {other}: expected se3, posyaw or none")),
    };
    let est_poses: Vec<Isometry3<f64>> = matches.iter().map(|&(i, _)| es[i].isometry()).collect();
    let ref_poses: Vec<Isometry3<f64>> = matches.iter().map(|&(_, j)| gt[j].isometry()).collect();
    let rpe: Vec<serde_json::Value> = deltas
        .iter()
        .map(|&d| {
            let pairs = pairs_by_path(&est_poses, d);
            serde_json::json!({
                "delta_m": d,
                "pairs": pairs.len(),
                "trans_m": Stats::of(&translation_errors(&ref_poses, &est_poses, &pairs)),
            })
        })
        .collect();
    let gt_positions: Vec<Vector3<f64>> = gt.iter().map(|s| Vector3::from(s.p)).collect();
    let length = path_length(&gt_positions);
    let relative: Vec<serde_json::Value> =
        relative_errors_at(&ref_poses, &est_poses, &subtrajectory_lengths(length))
            .into_iter()
            .map(|(d, e)| {
                serde_json::json!({
                    "length_m": d,
                    "trans_m": Stats::of(&e.trans_m),
                    "trans_perc": Stats::of(&e.trans_perc),
                    "yaw_deg": Stats::of(&e.yaw_deg),
                    "rot_deg": Stats::of(&e.rot_deg),
                })
            })
            .collect();
    let json = serde_json::json!({
        "reference": reference.display().to_string(),
        "estimate": estimate.display().to_string(),
        "matched": matches.len(),
        "align": align,
        "ate_trans_m": Stats::of(&residuals(&t, &p, &q, false)),
        "ate_horizontal_m": Stats::of(&residuals(&t, &p, &q, true)),
        "reference_length_m": length,
        "rpe": rpe,
        "relative": relative,
    });
    serde_json::to_string_pretty(&json).map_err(|e| e.to_string())
}
