//! filter -> segment -> icp on one scan, with everything a person debugging a
//! stage wants to see: points kept per step, every candidate and why it was
//! taken or not, and the fix. Behind `pylonloc perceive`.

use super::filter::{filter_scan, FilterParams, FilterReport, FilterScratch};
use super::localize::Fix;
use super::segment::{pack, segment, SegmentParams};
use super::tower_localizer::{best_fix, CandidateOutcome, LocalizerParams, TowerLocalizer};
use crate::invalid::Invalid;
use crate::msg::{Candidates, PointXYZI, Pose};

#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceiveParams {
    pub filter: FilterParams,
    pub segment: SegmentParams,
    pub icp: LocalizerParams,
}

impl PerceiveParams {
    /// The filter's and icp's keys; segment's shape gates come from the map, and
    /// are checked where it is known (`SegmentParams::for_map`).
    pub fn validate(&self) -> Result<(), Invalid> {
        self.filter.validate().map_err(|e| e.under("filter"))?;
        self.icp.validate().map_err(|e| e.under("icp"))
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct CandidateReport {
    pub size: u32,
    pub centroid: [f32; 3],
    pub extent: [f32; 3],
    pub main_axis_tilt_deg: f32,
    pub eigenvalues: [f32; 3],
    pub accepted: bool,
    pub verdict: &'static str,
    /// Association, alignment and gating, for accepted candidates.
    pub icp: Option<CandidateOutcome>,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct PerceiveReport {
    pub filter: FilterReport,
    pub clusters_found: u32,
    pub candidates: Vec<CandidateReport>,
    /// The fix the icp stage would publish ([`best_fix`]).
    pub fix: Option<Fix>,
    pub fix_tower_id: Option<u32>,
}

/// Runs the three steps on one scan (sensor frame) with prior pose `pose`.
pub fn perceive(
    points: &[PointXYZI],
    pose: &Pose,
    localizer: &mut TowerLocalizer,
    params: &PerceiveParams,
) -> PerceiveReport {
    let mut filtered = Vec::new();
    let filter = filter_scan(
        points,
        pose.roll,
        pose.pitch,
        &params.filter,
        &mut FilterScratch::default(),
        &mut filtered,
    );
    let found = segment(
        &filtered,
        &params.segment.clone().for_map(localizer.map.envelope()),
    );
    let (mut candidates, mut clusters) = (Candidates::default(), Vec::new());
    pack(&filtered, &found, &mut candidates, &mut clusters);
    let outcomes = localizer.update(0, pose, candidates.as_slice(), &clusters);
    let reports = candidates
        .as_slice()
        .iter()
        .enumerate()
        .map(|(i, c)| CandidateReport {
            size: c.size,
            centroid: c.centroid,
            extent: [0, 1, 2].map(|a| c.max[a] - c.min[a]),
            main_axis_tilt_deg: c.tilt_rad.to_degrees(),
            eigenvalues: c.eigenvalues,
            accepted: c.verdict == crate::msg::Verdict::Accepted,
            verdict: c.verdict.as_str(),
            icp: outcomes.iter().find(|o| o.index == i).copied(),
        })
        .collect();
    let best = best_fix(outcomes);
    PerceiveReport {
        filter,
        clusters_found: candidates.clusters_found,
        candidates: reports,
        fix: best.map(|(_, fix, _)| fix),
        fix_tower_id: best.map(|(_, _, id)| id),
    }
}
