//! Relative pose error as evo computes it with `--delta D --delta_unit m`:
//! consecutive pairs whose path length reaches D, error
//! |trans((Q_i^-1 Q_j)^-1 (P_i^-1 P_j))| with Q the reference and P the estimate.

use nalgebra::{Isometry3, Vector3};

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

/// The path length accumulated along `positions`, starting at 0.
pub fn path_lengths(positions: &[Vector3<f64>]) -> Vec<f64> {
    let mut d = Vec::with_capacity(positions.len());
    let mut acc = 0.0;
    for (i, p) in positions.iter().enumerate() {
        if i > 0 {
            acc += (p - positions[i - 1]).norm();
        }
        d.push(acc);
    }
    d
}

/// The length of the path through `positions` (0 for fewer than two).
pub fn path_length(positions: &[Vector3<f64>]) -> f64 {
    positions.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// rpg's default sub-trajectory lengths: 10 to 50 % of `length`, truncated to
/// the centimetre as rpg does.
pub fn subtrajectory_lengths(length: f64) -> Vec<f64> {
    [0.1, 0.2, 0.3, 0.4, 0.5]
        .iter()
        .map(|f| (f * length * 100.0).trunc() / 100.0)
        .collect()
}

/// rpg_trajectory_evaluation's pairs for sub-trajectory length `dist`: for every
/// start pose, the pose whose accumulated `distances` is closest to the start's
/// plus `dist`, within `max_diff` (rpg: 0.2 `dist`), earliest on ties.
///
/// rpg pairs the k-th *found* end with start pose k, not with the start it was
/// found for; the two agree as long as starts without an end only come at the
/// tail (they do for a monotone path with no jump of more than `max_diff`). This
/// keeps rpg's pairing so the numbers match its output exactly.
pub fn pairs_by_subtrajectory(distances: &[f64], dist: f64, max_diff: f64) -> Vec<(usize, usize)> {
    let mut ends = Vec::new();
    for (start, &d) in distances.iter().enumerate() {
        let target = d + dist;
        // `distances` is non-decreasing: the closest value sits at the first index
        // not below the target or just before it (taken at its first occurrence).
        let above = distances.partition_point(|&x| x < target).max(start);
        let mut best: Option<(usize, f64)> = None;
        if above > start {
            let v = distances[above - 1];
            let first = distances.partition_point(|&x| x < v).max(start);
            best = Some((first, (v - target).abs()));
        }
        if let Some(&v) = distances.get(above) {
            let e = (v - target).abs();
            if best.is_none_or(|(_, b)| e < b) {
                best = Some((above, e));
            }
        }
        if let Some((end, e)) = best {
            if e < max_diff {
                ends.push(end);
            }
        }
    }
    ends.into_iter().enumerate().collect()
}

/// Relative errors per pair in rpg's conventions: the error transform
/// (Q_i^-1 Q_j)^-1 (P_i^-1 P_j) expressed in the world frame by the estimate's
/// rotation at j; translation norm (m) and in % of `dist`, yaw (deg, |ZYX yaw|)
/// and rotation angle (deg).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RelativeErrors {
    pub trans_m: Vec<f64>,
    pub trans_perc: Vec<f64>,
    pub yaw_deg: Vec<f64>,
    pub rot_deg: Vec<f64>,
}

pub fn relative_errors(
    reference: &[Isometry3<f64>],
    estimate: &[Isometry3<f64>],
    pairs: &[(usize, usize)],
    dist: f64,
) -> RelativeErrors {
    let mut out = RelativeErrors::default();
    for &(i, j) in pairs {
        let q = reference[i].inverse() * reference[j];
        let p = estimate[i].inverse() * estimate[j];
        let e = q.inverse() * p;
        let r_j = estimate[j].rotation;
        let t = r_j * e.translation.vector;
        let r = (r_j * e.rotation * r_j.inverse()).to_rotation_matrix();
        let m = r.matrix();
        let tn = t.norm();
        out.trans_m.push(tn);
        out.trans_perc.push(tn / dist * 100.0);
        out.yaw_deg
            .push(m[(1, 0)].atan2(m[(0, 0)]).abs().to_degrees());
        let c = ((m.trace() - 1.0) / 2.0).clamp(-1.0, 1.0);
        out.rot_deg.push(c.acos().to_degrees());
    }
    out
}

/// rpg's relative errors of `estimate` against `reference` (matched pose by
/// pose, unaligned: relative motion does not depend on the alignment) for each
/// sub-trajectory length, with rpg's tolerance of 20 % of the length.
pub fn relative_errors_at(
    reference: &[Isometry3<f64>],
    estimate: &[Isometry3<f64>],
    lengths: &[f64],
) -> Vec<(f64, RelativeErrors)> {
    let positions: Vec<Vector3<f64>> = reference.iter().map(|p| p.translation.vector).collect();
    let distances = path_lengths(&positions);
    lengths
        .iter()
        .map(|&d| {
            let pairs = pairs_by_subtrajectory(&distances, d, 0.2 * d);
            (d, relative_errors(reference, estimate, &pairs, d))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subtrajectory_pairs_pick_the_closest_end_and_stop_at_the_tail() {
        let d = [0.0, 1.0, 2.0, 2.0, 3.0, 4.5, 6.0];
        // From 0 the target 2.0 first occurs at index 2; from 3.0 the target 5.0 is
        // 0.5 from 4.5 and 1.0 from 6.0; from 6.0 nothing lies within 0.6 of 8.0.
        let p = pairs_by_subtrajectory(&d, 2.0, 0.6);
        assert_eq!(p, vec![(0, 2), (1, 4), (2, 5), (3, 5), (4, 5), (5, 6)]);
        assert!(pairs_by_subtrajectory(&d, 10.0, 2.0).is_empty());
    }

    /// rpg's own quadratic search, written as it is, against the binary search.
    #[test]
    fn subtrajectory_pairs_equal_rpg_s_linear_search() {
        let mut d = vec![0.0];
        for k in 1..400u32 {
            // steps of 0 to 0.3 m, some repeated (hovering)
            let step = f64::from((k * 7919) % 13) * 0.025;
            d.push(d[k as usize - 1] + step);
        }
        for dist in [1.0, 3.7, 12.0] {
            let mut ends = Vec::new();
            for (start, &s) in d.iter().enumerate() {
                let (mut best, mut err) = (None, 0.2 * dist);
                for (i, &x) in d.iter().enumerate().skip(start) {
                    if (x - (s + dist)).abs() < err {
                        best = Some(i);
                        err = (x - (s + dist)).abs();
                    }
                }
                ends.extend(best);
            }
            let expected: Vec<_> = ends.into_iter().enumerate().collect();
            assert_eq!(pairs_by_subtrajectory(&d, dist, 0.2 * dist), expected);
        }
    }

    #[test]
    fn subtrajectory_lengths_truncate_to_the_centimetre() {
        assert_eq!(
            subtrajectory_lengths(75.89131656927523),
            vec![7.58, 15.17, 22.76, 30.35, 37.94]
        );
    }
}
