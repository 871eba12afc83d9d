//! Tower candidates: Euclidean clusters whose principal axis is near vertical and
//! whose extent is a tower's. The method's segmentation step, wired from
//! `cluster` and `pca`.

use super::cluster::{euclidean_clusters, ClusterParams};
use super::pca::pca;
use crate::msg::{Candidate, Candidates, PointXYZI, Verdict, MAX_CANDIDATES};

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentParams {
    pub cluster: ClusterParams,
    /// Largest angle of the main axis from vertical, deg.
    pub max_tilt_deg: f32,
    /// Clusters at least this tall pass the tilt test anyway: from above a tower
    /// a close pass sees mostly cross-arms, whose main axis is horizontal, m.
    pub tall_m: f32,
    /// Vertical extent of a tower as seen (a close pass sees only part of it), m.
    pub min_height_m: f32,
    pub max_height_m: f32,
    /// Largest horizontal extent of the core, m.
    pub max_width_m: f32,
    /// Only points within this horizontal distance of the cluster's median column
    /// are judged and shipped: conductors hang from a tower into the same cluster
    /// and would otherwise turn its main axis horizontal, m.
    pub core_radius_m: f32,
}

impl Default for SegmentParams {
    fn default() -> Self {
        Self {
            cluster: ClusterParams::default(),
            max_tilt_deg: 30.0,
            tall_m: 8.0,
            min_height_m: 4.0,
            max_height_m: 40.0,
            max_width_m: 25.0,
            core_radius_m: 10.0,
        }
    }
}

impl SegmentParams {
    pub fn validate(&self) -> Result<(), String> {
        let c = &self.cluster;
        if c.tolerance_m.is_nan() || c.tolerance_m <= 0.0 {
            return Err(format!(
                "cluster.tolerance_m = {} must be > 0",
                c.tolerance_m
            ));
        }
        if c.min_points > c.max_points {
            return Err("cluster.min_points must be <= cluster.max_points".into());
        }
        if self.min_height_m.is_nan()
            || self.max_height_m.is_nan()
            || self.min_height_m > self.max_height_m
        {
            return Err("min_height_m must be <= max_height_m".into());
        }
        Ok(())
    }
}

/// Every cluster with its shape and verdict, largest first, with its point indices.
pub fn segment(points: &[PointXYZI], params: &SegmentParams) -> Vec<(Candidate, Vec<u32>)> {
    euclidean_clusters(points, &params.cluster)
        .into_iter()
        .filter_map(|idx| {
            let idx = core(points, idx, params.core_radius_m);
            let shape = pca(points, &idx)?;
            let height = shape.max[2] - shape.min[2];
            let width = (shape.max[0] - shape.min[0]).hypot(shape.max[1] - shape.min[1]);
            let verdict =
                if shape.tilt_rad.to_degrees() > params.max_tilt_deg && height < params.tall_m {
                    Verdict::Tilted
                } else if !(params.min_height_m..=params.max_height_m).contains(&height) {
                    Verdict::WrongHeight
                } else if width > params.max_width_m {
                    Verdict::TooWide
                } else {
                    Verdict::Accepted
                };
            let candidate = Candidate {
                size: idx.len() as u32,
                verdict,
                centroid: shape.centroid,
                min: shape.min,
                max: shape.max,
                eigenvalues: shape.eigenvalues,
                main_axis: shape.main_axis,
                tilt_rad: shape.tilt_rad,
                ..Default::default()
            };
            Some((candidate, idx))
        })
        .collect()
}

/// The points of `idx` within `radius` (horizontally) of their median x, y.
fn core(points: &[PointXYZI], mut idx: Vec<u32>, radius: f32) -> Vec<u32> {
    let median = |mut v: Vec<f32>| {
        let mid = v.len() / 2;
        *v.select_nth_unstable_by(mid, f32::total_cmp).1
    };
    if idx.is_empty() || radius.is_nan() || radius <= 0.0 {
        return idx;
    }
    let mx = median(idx.iter().map(|&i| points[i as usize].x).collect());
    let my = median(idx.iter().map(|&i| points[i as usize].y).collect());
    let r2 = radius * radius;
    idx.retain(|&i| {
        let p = &points[i as usize];
        (p.x - mx).powi(2) + (p.y - my).powi(2) <= r2
    });
    idx
}

/// The message form: every candidate described (up to `MAX_CANDIDATES`), the
/// accepted ones' points concatenated into `cloud` as their `first`/`len` say.
pub fn pack(
    points: &[PointXYZI],
    segmented: &[(Candidate, Vec<u32>)],
    candidates: &mut Candidates,
    cloud: &mut Vec<PointXYZI>,
) {
    *candidates = Candidates::default();
    cloud.clear();
    for (c, idx) in segmented {
        let mut c = *c;
        if c.verdict == Verdict::Accepted && candidates.count < MAX_CANDIDATES as u32 {
            c.first = cloud.len() as u32;
            c.len = idx.len() as u32;
            cloud.extend(idx.iter().map(|&i| points[i as usize]));
        }
        candidates.push(c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pole_is_accepted_a_wall_is_not_and_a_leaning_beam_is_tilted() {
        let mut pts = Vec::new();
        for k in 0..100 {
            let z = k as f32 * 0.1;
            pts.push(PointXYZI::new(0.0, 0.0, z, 0.0));
            pts.push(PointXYZI::new(0.3, 0.0, z, 0.0));
            // A low wall: 20 m wide, 1 m tall.
            for j in 0..10 {
                pts.push(PointXYZI::new(20.0 + z * 2.0, 0.0, j as f32 * 0.1, 0.0));
            }
            // A beam at 60 deg from vertical.
            pts.push(PointXYZI::new(-20.0 + z * 0.866 * 2.0, 0.0, z, 0.0));
        }
        let params = SegmentParams {
            cluster: ClusterParams {
                tolerance_m: 0.5,
                min_points: 10,
                max_points: 10_000,
                ..Default::default()
            },
            // The beam is 10 m tall: judge it by its axis alone.
            tall_m: 100.0,
            ..Default::default()
        };
        let found = segment(&pts, &params);
        let verdict_at = |x: f32| {
            found
                .iter()
                .find(|(c, _)| (c.centroid[0] - x).abs() < 10.0)
                .map(|(c, _)| c.verdict)
        };
        assert_eq!(found.len(), 3);
        assert_eq!(verdict_at(0.0), Some(Verdict::Accepted));
        assert_eq!(verdict_at(30.0), Some(Verdict::Tilted));
        assert_eq!(verdict_at(-11.0), Some(Verdict::Tilted));
        // Tall enough, any axis passes (a tower seen from above is mostly arms).
        let lenient = segment(
            &pts,
            &SegmentParams {
                tall_m: 8.0,
                ..params
            },
        );
        let beam = lenient
            .iter()
            .find(|(c, _)| (c.centroid[0] + 11.0).abs() < 5.0);
        assert_eq!(beam.map(|(c, _)| c.verdict), Some(Verdict::Accepted));
    }
}
