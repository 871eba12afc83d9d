//! The icp step of the method, wired from its parts: associate each accepted
//! candidate with a map tower, densify it with the last scans' clusters of that
//! tower, align, gate, and remember the tower for the next scan's start. Used by
//! the icp stage and by `pylonloc perceive`.

use std::collections::HashMap;

use super::densify::Densifier;
use super::explained::Explained;
use super::localize::{localize, Fix, LocalizeParams, LocalizeScratch, Rejection, Track};
use super::tower_map::TowerMap;
use super::voxel::{voxel_downsample_into, VoxelParams, VoxelScratch};
use crate::invalid::{self, Invalid};
use crate::msg::{Candidate, PointXYZI, Pose, TowerFix, Verdict};

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalizerParams {
    /// The alignment and its gates.
    pub fit: LocalizeParams,
    /// A candidate belongs to the nearest map tower within this distance of its
    /// centroid placed in the world by the prior pose, m.
    pub association_gate_m: f64,
    /// Scans whose clusters are merged (1: the current scan only).
    pub densify_scans: u32,
    /// A fix older than this many scans no longer seeds the next alignment.
    pub track_scans: u64,
    /// Voxel leaf the merged scans are thinned to, m.
    pub merge_leaf_m: f32,
    /// Also search (every yaw start) for a tower without a track once a larger
    /// candidate of the scan gave a fix. Such a search costs 10-20 ms for a second
    /// fix of the scan, of which only one is published: on the EMI flight it was the
    /// icp stage's whole latency tail (a far tower searched and rejected scan after
    /// scan) and never gave the published fix.
    pub search_after_fix: bool,
}

impl Default for LocalizerParams {
    fn default() -> Self {
        Self {
            fit: LocalizeParams::default(),
            association_gate_m: 20.0,
            densify_scans: 1,
            track_scans: 10,
            merge_leaf_m: 0.25,
            search_after_fix: false,
        }
    }
}

impl LocalizerParams {
    pub fn validate(&self) -> Result<(), Invalid> {
        self.fit.validate().map_err(|e| e.under("fit"))?;
        invalid::positive("association_gate_m", self.association_gate_m)?;
        invalid::positive("merge_leaf_m", self.merge_leaf_m)?;
        invalid::within("densify_scans", self.densify_scans, 1..=32)
    }
}

/// What became of one candidate.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CandidateOutcome {
    pub index: usize,
    /// The associated map tower; `None` when no tower is within the gate.
    pub tower_id: Option<u32>,
    pub points: usize,
    /// Points after merging the last scans.
    pub densified_points: usize,
    pub fitness_m2: Option<f64>,
    pub inlier_fraction: Option<f64>,
    /// How much of the model the fit explains, when the cluster-side gates
    /// turned it down (`explained.rs`).
    pub explained: Option<Explained>,
    pub iterations: Option<u32>,
    pub converged: Option<bool>,
    pub alignments: u32,
    pub fix: Option<Fix>,
    /// Why it gave no fix.
    pub rejected: Option<NoFix>,
}

/// Why a candidate gave no fix: it was no map tower's to align, or a gate of
/// the alignment (`Rejection`) turned it down. Reports show it as its sentence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoFix {
    NoTowerNear,
    LargerTookTower,
    NotSearched,
    Gate(Rejection),
}

impl NoFix {
    pub fn as_str(self) -> &'static str {
        match self {
            NoFix::NoTowerNear => "no map tower within the association gate",
            NoFix::LargerTookTower => "a larger candidate took this tower",
            NoFix::NotSearched => "not searched: a larger candidate gave the fix",
            NoFix::Gate(why) => why.as_str(),
        }
    }

    /// The gate, when one turned the fit down.
    pub fn gate(self) -> Option<Rejection> {
        match self {
            NoFix::Gate(why) => Some(why),
            _ => None,
        }
    }
}

impl serde::Serialize for NoFix {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// The fix a scan publishes when several candidates gave one: the most certain in
/// position (smallest trace of its x, y covariance), which is what fusion weighs it
/// by. The icp stage and `pylonloc perceive` both take it, so the fix a person
/// debugs is the one the stage sends.
pub fn best_fix(outcomes: &[CandidateOutcome]) -> Option<(&CandidateOutcome, Fix, u32)> {
    let trace = |f: &Fix| f.covariance[0] + f.covariance[4];
    outcomes
        .iter()
        .filter_map(|o| Some((o, o.fix?, o.tower_id?)))
        .min_by(|a, b| trace(&a.1).total_cmp(&trace(&b.1)))
}

pub struct TowerLocalizer {
    pub map: TowerMap,
    params: LocalizerParams,
    densifier: Densifier,
    tracks: HashMap<u32, (u64, Track)>,
    voxel: VoxelParams,
    unmerged: Vec<PointXYZI>,
    merged: Vec<PointXYZI>,
    grid: VoxelScratch,
    scratch: LocalizeScratch,
    outcomes: Vec<CandidateOutcome>,
    taken: Vec<u32>,
}

impl TowerLocalizer {
    /// The message the last [`update`](Self::update) publishes (`scan_fix`).
    pub fn scan_fix(&self) -> (TowerFix, Option<usize>) {
        super::scan_fix::scan_fix(&self.map, &self.outcomes)
    }

    pub fn new(map: TowerMap, params: LocalizerParams) -> Self {
        Self {
            densifier: Densifier::new(params.densify_scans, map.towers.len()),
            params,
            // One track per map tower at most: sized now, so that a tower first
            // seen late in a flight costs no allocation.
            tracks: HashMap::with_capacity(map.towers.len()),
            voxel: VoxelParams {
                leaf_m: params.merge_leaf_m,
                min_points: 1,
            },
            map,
            unmerged: Vec::new(),
            merged: Vec::new(),
            grid: VoxelScratch::default(),
            scratch: LocalizeScratch::default(),
            outcomes: Vec::new(),
            taken: Vec::new(),
        }
    }

    /// Localizes against every accepted candidate of scan `seq`; `clusters` holds
    /// the accepted candidates' points (levelled sensor frame) as `first`/`len` say.
    pub fn update(
        &mut self,
        seq: u64,
        prior: &Pose,
        candidates: &[Candidate],
        clusters: &[PointXYZI],
    ) -> &[CandidateOutcome] {
        // Kept across scans, as the alignment buffers are: no allocation per scan.
        let outcomes = &mut self.outcomes;
        let taken = &mut self.taken;
        outcomes.clear();
        taken.clear();
        for (index, c) in candidates.iter().enumerate() {
            if c.verdict != Verdict::Accepted {
                continue;
            }
            let range = c.first as usize..(c.first as usize + c.len as usize);
            let Some(points) = clusters.get(range) else {
                continue;
            };
            let (s, co) = prior.yaw.sin_cos();
            let (cx, cy) = (c.centroid[0] as f64, c.centroid[1] as f64);
            let world = [prior.x + co * cx - s * cy, prior.y + s * cx + co * cy];
            let mut outcome = CandidateOutcome {
                index,
                tower_id: None,
                points: points.len(),
                densified_points: 0,
                fitness_m2: None,
                inlier_fraction: None,
                explained: None,
                iterations: None,
                converged: None,
                alignments: 0,
                fix: None,
                rejected: None,
            };
            let Some((tower, _)) = self.map.nearest(world, self.params.association_gate_m) else {
                outcome.rejected = Some(NoFix::NoTowerNear);
                outcomes.push(outcome);
                continue;
            };
            let tower = *tower;
            outcome.tower_id = Some(tower.id);
            // Candidates are largest first: a smaller one on the same tower is a fragment.
            if taken.contains(&tower.id) {
                outcome.rejected = Some(NoFix::LargerTookTower);
                outcomes.push(outcome);
                continue;
            }
            taken.push(tower.id);
            if points.len() < self.params.fit.min_points {
                outcome.rejected = Some(NoFix::Gate(Rejection::TooFewPoints));
                outcomes.push(outcome);
                continue;
            }
            let track = self
                .tracks
                .get(&tower.id)
                .filter(|(at, _)| seq.saturating_sub(*at) <= self.params.track_scans)
                .map(|(_, t)| *t);
            let fixed = outcomes.iter().any(|o| o.fix.is_some());
            let may_search = !fixed || self.params.search_after_fix;
            if track.is_none() && !may_search {
                outcome.rejected = Some(NoFix::NotSearched);
                outcomes.push(outcome);
                continue;
            }
            // Past scans are placed by their poses corrected with the latest fix: the
            // raw prior's compass and GPS errors change from scan to scan and would
            // smear the merged tower.
            let placed = track.map_or(*prior, |t| t.corrected(prior));
            self.merged.clear();
            if self.params.densify_scans <= 1 {
                // The current scan alone, already voxelised by the filter: no round
                // trip through the world frame, no second voxel grid.
                self.merged.extend_from_slice(points);
            } else {
                self.densifier.add(seq, tower.id, &placed, points);
                self.densifier
                    .merged_into(tower.id, &placed, &mut self.unmerged);
                voxel_downsample_into(
                    &self.unmerged,
                    &self.voxel,
                    &mut self.grid,
                    &mut self.merged,
                );
            }
            outcome.densified_points = self.merged.len();
            let model = &self.map.models[tower.model];
            let mut r = localize(
                &self.merged,
                prior,
                &tower,
                model,
                track.as_ref(),
                &self.params.fit,
                &mut self.scratch,
            );
            if track.is_some() && r.result.is_err() && may_search {
                // Lost it: search again from the centroid before giving up.
                let again = localize(
                    &self.merged,
                    prior,
                    &tower,
                    model,
                    None,
                    &self.params.fit,
                    &mut self.scratch,
                );
                let alignments = r.alignments + again.alignments;
                r = again;
                r.alignments = alignments;
            }
            if let Some(icp) = &r.icp {
                outcome.fitness_m2 = Some(icp.fitness_m2);
                outcome.inlier_fraction = Some(icp.inlier_fraction);
                outcome.iterations = Some(icp.iterations);
                outcome.converged = Some(icp.converged);
            }
            outcome.explained = r.explained;
            outcome.alignments = r.alignments;
            match r.result {
                Ok(fix) => {
                    let track = Track::from_fix(&fix, prior);
                    self.densifier
                        .replace_last(tower.id, &track.corrected(prior), points);
                    self.tracks.insert(tower.id, (seq, track));
                    outcome.fix = Some(fix);
                }
                Err(why) => {
                    self.densifier.drop_last(tower.id);
                    if why != Rejection::TooFewPoints {
                        self.tracks.remove(&tower.id);
                    }
                    outcome.rejected = Some(NoFix::Gate(why));
                }
            }
            outcomes.push(outcome);
        }
        outcomes
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn outcome(
        index: usize,
        tower_id: Option<u32>,
        fitness: f64,
        var_xy: f64,
    ) -> CandidateOutcome {
        CandidateOutcome {
            index,
            tower_id,
            points: 1000,
            densified_points: 1000,
            fitness_m2: Some(fitness),
            inlier_fraction: Some(0.9),
            explained: None,
            iterations: Some(10),
            converged: Some(true),
            alignments: 1,
            fix: Some(Fix {
                position: [index as f64, 0.0, 0.0],
                heading: 0.0,
                covariance: [var_xy, 0.0, 0.0, 0.0, var_xy, 0.0, 0.0, 0.0, 1e-4],
                heading_ambiguity: std::f64::consts::PI,
            }),
            rejected: None,
        }
    }

    /// The most certain position wins, not the best fitness; a fix with no map
    /// tower behind it is never published.
    #[test]
    fn the_best_fix_is_the_most_certain_position_of_a_map_tower() {
        let tight_fit_loose_position = outcome(0, Some(1), 0.01, 0.5);
        let loose_fit_tight_position = outcome(1, Some(2), 0.05, 0.01);
        let no_tower = outcome(2, None, 0.001, 0.0001);
        let rejected = CandidateOutcome {
            fix: None,
            rejected: Some(NoFix::Gate(Rejection::Fitness)),
            ..outcome(3, Some(3), 0.5, 0.0)
        };
        let all = [
            tight_fit_loose_position,
            loose_fit_tight_position,
            no_tower,
            rejected,
        ];
        let (o, fix, id) = best_fix(&all).unwrap();
        assert_eq!((o.index, id, fix.position[0]), (1, 2, 1.0));
        assert!(best_fix(&[no_tower, rejected]).is_none());
    }
}
