//! Relative pose error as evo computes it with `--delta D --delta_unit m`:
//! consecutive pairs whose path length reaches D, error
//! |trans((Q_i^-1 Q_j)^-1 (P_i^-1 P_j))| with Q the reference and P the estimate.

use nalgebra::Isometry3;

/// Indices where the path accumulated along `poses` reaches `delta` (m), the
/// first pose included, paired consecutively.
pub fn pairs_by_path(poses: &[Isometry3<f64>], delta: f64) -> Vec<(usize, usize)> {
    let mut ids = vec![0];
    let mut path = 0.0;
    for i in 1..poses.len() {
        path += (poses[i].translation.vector - poses[i - 1].translation.vector).norm();
        if path >= delta {
            ids.push(i);
            path = 0.0;
        }
    }
    ids.windows(2).map(|w| (w[0], w[1])).collect()
}

/// Translation errors of the relative motions over `pairs`.
pub fn translation_errors(
    reference: &[Isometry3<f64>],
    estimate: &[Isometry3<f64>],
    pairs: &[(usize, usize)],
) -> Vec<f64> {
    pairs
        .iter()
        .map(|&(i, j)| {
            let q = reference[i].inverse() * reference[j];
            let p = estimate[i].inverse() * estimate[j];
            (q.inverse() * p).translation.vector.norm()
        })
        .collect()
}
