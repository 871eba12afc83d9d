//! Tower candidates: Euclidean clusters whose principal axis is near vertical and
//! whose extent is a tower's. The method's segmentation step, wired from
//! `cluster`, `axis` and `pca`.
//!
//! What a tower's extent is comes from the map ([`TowerEnvelope`]: the tallest
//! model and how far the models reach at each height), never from one tower's
//! numbers. Each cluster is judged on its core, the points within that reach of
//! the cluster's tower axis (`axis.rs`): conductors that run through a tower,
//! bushes that grow into its base and trees beside it join its cluster but
//! mostly lie outside.

use super::axis::{balanced_centre, tower_axis, AxisScratch};
use super::cluster::{euclidean_clusters_into, ClusterParams, ClusterScratch, Clusters};
use super::pca::pca;
use super::tower_map::TowerEnvelope;
use crate::invalid::{self, Invalid, Rule};
use crate::msg::{Candidate, Candidates, PointXYZI, Verdict, MAX_CANDIDATES};

#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct SegmentParams {
    pub cluster: ClusterParams,
    /// Largest angle of the main axis from vertical, deg.
    pub max_tilt_deg: f32,
    /// Clusters at least this tall pass the tilt test anyway: from above a tower
    /// a close pass sees mostly cross-arms, whose main axis is horizontal, m.
    pub tall_m: f32,
    /// Least vertical extent seen of a tower: the evidence one scan must hold (a
    /// close pass sees only part of a tower), m.
    pub min_height_m: f32,
    /// A core may be this much taller than the map's tallest model (a model
    /// scanned from the air misses the lowest metres; uneven ground), fraction.
    pub height_margin: f32,
    /// Cores reach this share of the map's models' reach at each height beyond
    /// it, fraction, and then `reach_margin_m`, m.
    pub reach_margin: f32,
    pub reach_margin_m: f32,
    /// The map's towers; set from the map ([`SegmentParams::for_map`]).
    #[serde(skip)]
    pub envelope: TowerEnvelope,
}

impl Default for SegmentParams {
    fn default() -> Self {
        Self {
            cluster: ClusterParams::default(),
            max_tilt_deg: 30.0,
            tall_m: 8.0,
            min_height_m: 4.0,
            height_margin: 0.15,
            reach_margin: 0.2,
            reach_margin_m: 0.7,
            envelope: TowerEnvelope::default(),
        }
    }
}

impl SegmentParams {
    /// These parameters with the envelope of the map's towers.
    pub fn for_map(self, envelope: TowerEnvelope) -> Self {
        Self { envelope, ..self }
    }

    /// Tallest core that is a tower, m.
    pub fn max_height_m(&self) -> f32 {
        self.envelope.max_height_m * (1.0 + self.height_margin) + 1.0
    }

    pub fn validate(&self) -> Result<(), Invalid> {
        let c = &self.cluster;
        invalid::positive("cluster.tolerance_m", c.tolerance_m)?;
        if c.min_points > c.max_points {
            return Err(Invalid::new(
                "cluster.min_points",
                c.min_points,
                Rule::AtMost(format!("cluster.max_points ({})", c.max_points)),
            ));
        }
        invalid::non_negative("min_height_m", self.min_height_m)?;
        invalid::non_negative("height_margin", self.height_margin)?;
        invalid::non_negative("reach_margin", self.reach_margin)?;
        invalid::non_negative("reach_margin_m", self.reach_margin_m)?;
        if self.envelope.max_height_m.is_nan() || self.envelope.max_height_m <= 0.0 {
            // Not a key of the file: the map's models set the envelope.
            let why = "has no tower model to take the shape of a tower from";
            return Err(Invalid::other("map", "", why));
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
    axis: AxisScratch,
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
    let max_height = params.max_height_m();
    let profile = params
        .envelope
        .profile
        .widened(params.reach_margin, params.reach_margin_m);
    for idx in scratch.clusters.iter() {
        let Some(axis) = tower_axis(points, idx, &profile, &mut scratch.axis) else {
            continue;
        };
        out.cores.push(
            idx.iter()
                .copied()
                .filter(|&i| axis.holds(&points[i as usize], &profile)),
        );
        let core = out.cores.get(out.cores.len() - 1);
        let (Some(shape), Some(centre)) = (
            pca(points, core),
            balanced_centre(points, core.iter().copied(), &mut scratch.axis),
        ) else {
            out.cores.pop();
            continue;
        };
        let height = shape.max[2] - shape.min[2];
        let verdict = if shape.tilt_rad.to_degrees() > params.max_tilt_deg && height < params.tall_m
        {
            Verdict::Tilted
        } else if !(params.min_height_m..=max_height).contains(&height) {
            Verdict::WrongHeight
        } else {
            Verdict::Accepted
        };
        out.candidates.push(Candidate {
            size: core.len() as u32,
            verdict,
            // Where it stands, not the mean: bushes at a pole's foot outnumber it.
            centroid: [centre[0], centre[1], shape.centroid[2]],
            min: shape.min,
            max: shape.max,
            eigenvalues: shape.eigenvalues,
            main_axis: shape.main_axis,
            tilt_rad: shape.tilt_rad,
            ..Default::default()
        });
    }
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
    use crate::perception::profile::Profile;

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
        }
        .for_map(TowerEnvelope {
            max_height_m: 20.0,
            // Models 10 m across at every height.
            profile: Profile::of(
                &(0..20)
                    .map(|k| PointXYZI::new(10.0, 0.0, k as f32, 0.0))
                    .collect::<Vec<_>>(),
            ),
        });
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
                ..params.clone()
            },
        );
        let beam = lenient
            .candidates
            .iter()
            .find(|c| (c.centroid[0] + 11.0).abs() < 5.0);
        assert_eq!(beam.map(|c| c.verdict), Some(Verdict::Accepted));
    }
}
