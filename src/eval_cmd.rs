//! `pylonloc eval`: absolute and relative errors of a TUM trajectory against a
//! reference, in evo's and rpg's conventions, as JSON.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pylonloc_common::eval::align::{position_yaw, residuals, umeyama_se3};
use pylonloc_common::eval::metrics::Stats;
use pylonloc_common::eval::rpe::{pairs_by_path, translation_errors};
use pylonloc_common::eval::tum::{associate, read, Stamped};

fn iso(s: &Stamped) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(Vector3::from(s.p)),
        UnitQuaternion::from_euler_angles(s.rpy[0], s.rpy[1], s.rpy[2]),
    )
}

pub fn run(
    reference: &Path,
    estimate: &Path,
    align: &str,
    max_diff: f64,
    deltas: &[f64],
) -> Result<String, String> {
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
    let est_poses: Vec<Isometry3<f64>> = matches.iter().map(|&(i, _)| iso(&es[i])).collect();
    let ref_poses: Vec<Isometry3<f64>> = matches.iter().map(|&(_, j)| iso(&gt[j])).collect();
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
    let json = serde_json::json!({
        "reference": reference.display().to_string(),
        "estimate": estimate.display().to_string(),
        "matched": matches.len(),
        "align": align,
        "ate_trans_m": Stats::of(&residuals(&t, &p, &q, false)),
        "ate_horizontal_m": Stats::of(&residuals(&t, &p, &q, true)),
        "rpe": rpe,
    });
    serde_json::to_string_pretty(&json).map_err(|e| e.to_string())
}
