//! Tower candidates: Euclidean clusters whose principal axis is near vertical and
//! whose extent is a tower's. The method's segmentation step, wired from
//! `cluster` and `pca`.

use super::cluster::{euclidean_clusters_into, ClusterParams, ClusterScratch, Clusters};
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

/// One scan's segmentation: every cluster's shape and verdict, largest first, and
/// the indices of the core points it was judged on (`cores.get(k)` for
/// `candidates[k]`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Segmented {
    pub candidates: Vec<Candidate>,
    pub cores: Clusters,
}

/// Buffers kept between scans, so that segmenting one costs no allocation once
/// they have grown.
#[derive(Debug, Default)]
pub struct SegmentScratch {
    cluster: ClusterScratch,
    clusters: Clusters,
    coordinate: Vec<f32>,
}

/// As `segment_into`, with fresh buffers.
pub fn segment(points: &[PointXYZI], params: &SegmentParams) -> Segmented {
    let mut out = Segmented::default();
    segment_into(points, params, &mut SegmentScratch::default(), &mut out);
    out
}

/// Clusters `points`, and judges each cluster's core by its shape, into `out`.
pub fn segment_into(
    points: &[PointXYZI],
    params: &SegmentParams,
    scratch: &mut SegmentScratch,
    out: &mut Segmented,
) {
    out.candidates.clear();
    out.cores.clear();
    euclidean_clusters_into(
        points,
        &params.cluster,
        &mut scratch.cluster,
        &mut scratch.clusters,
    );
    for idx in scratch.clusters.iter() {
        push_core(
            points,
            idx,
            params.core_radius_m,
            &mut scratch.coordinate,
            &mut out.cores,
        );
        let Some(shape) = pca(points, out.cores.get(out.cores.len() - 1)) else {
            out.cores.pop();
            continue;
        };
        let height = shape.max[2] - shape.min[2];
        let width = (shape.max[0] - shape.min[0]).hypot(shape.max[1] - shape.min[1]);
        let verdict = if shape.tilt_rad.to_degrees() > params.max_tilt_deg && height < params.tall_m
        {
            Verdict::Tilted
        } else if !(params.min_height_m..=params.max_height_m).contains(&height) {
            Verdict::WrongHeight
        } else if width > params.max_width_m {
            Verdict::TooWide
        } else {
            Verdict::Accepted
        };
        out.candidates.push(Candidate {
            size: out.cores.get(out.cores.len() - 1).len() as u32,
            verdict,
            centroid: shape.centroid,
            min: shape.min,
            max: shape.max,
            eigenvalues: shape.eigenvalues,
            main_axis: shape.main_axis,
            tilt_rad: shape.tilt_rad,
            ..Default::default()
        });
    }
}

/// Appends to `cores` the points of `idx` within `radius` (horizontally) of their
/// median x, y; all of them for a radius that is not > 0.
fn push_core(
    points: &[PointXYZI],
    idx: &[u32],
    radius: f32,
    coordinate: &mut Vec<f32>,
    cores: &mut Clusters,
) {
    if idx.is_empty() || radius.is_nan() || radius <= 0.0 {
        cores.push(idx.iter().copied());
        return;
    }
    let mut median = |axis: fn(&PointXYZI) -> f32| {
        coordinate.clear();
        coordinate.extend(idx.iter().map(|&i| axis(&points[i as usize])));
        let mid = coordinate.len() / 2;
        *coordinate.select_nth_unstable_by(mid, f32::total_cmp).1
    };
    let (mx, my) = (median(|p| p.x), median(|p| p.y));
    let r2 = radius * radius;
    cores.push(idx.iter().copied().filter(|&i| {
        let p = &points[i as usize];
        (p.x - mx).powi(2) + (p.y - my).powi(2) <= r2
    }));
}

/// The message form: every candidate described (up to `MAX_CANDIDATES`), the
/// accepted ones' points concatenated into `cloud` as their `first`/`len` say.
pub fn pack(
    points: &[PointXYZI],
    segmented: &Segmented,
    candidates: &mut Candidates,
    cloud: &mut Vec<PointXYZI>,
) {
    *candidates = Candidates::default();
    cloud.clear();
    for (c, idx) in segmented.candidates.iter().zip(segmented.cores.iter()) {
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
                .candidates
                .iter()
                .find(|c| (c.centroid[0] - x).abs() < 10.0)
                .map(|c| c.verdict)
        };
        assert_eq!(found.candidates.len(), 3);
        assert_eq!(found.cores.len(), 3);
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
            .candidates
            .iter()
            .find(|c| (c.centroid[0] + 11.0).abs() < 5.0);
        assert_eq!(beam.map(|c| c.verdict), Some(Verdict::Accepted));
    }
}
