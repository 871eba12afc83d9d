//! The icp stage: tower candidates (shapes and points, paired by seq) in, tower
//! fixes out: one message per scan, the best valid fix or why there is none. A
//! valid fix is stamped when the sweep passed the tower.

use std::path::PathBuf;
use std::process::ExitCode;

use pylonloc_common::msg::{Candidates, FixStatus, MsgKind, PointXYZI, TowerFix};
use pylonloc_common::perception::tower_localizer::{
    best_fix, LocalizerParams, NoFix, TowerLocalizer,
};
use pylonloc_common::perception::tower_map::TowerMap;
use pylonloc_common::runtime::{
    run_main, Input, Outputs, Payload, PortSpec, SeqJoin, Stage, StageError,
};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default)]
struct Params {
    /// The tower map (a map file or a scenario file), relative to the working folder.
    map: PathBuf,
    #[serde(flatten)]
    localizer: LocalizerParams,
}

/// Scans whose candidates may wait for their clusters: as many as the clusters
/// topic buffers.
const PENDING: usize = 4;

struct Icp {
    localizer: TowerLocalizer,
    /// A scan's candidates, waiting for its clusters (segment sends them first).
    candidates: SeqJoin<Candidates>,
    points: Vec<PointXYZI>,
}

impl Stage for Icp {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[
        PortSpec::new("candidates", MsgKind::Candidates),
        PortSpec::new("clusters", MsgKind::Cloud),
    ];
    const OUTPUTS: &'static [PortSpec] = &[PortSpec::new("fix", MsgKind::TowerFix)];

    fn new(params: Params) -> Result<Self, StageError> {
        params.localizer.validate()?;
        let map = TowerMap::load_param(&params.map)
            .map_err(|reason| StageError::InvalidParam { key: "map", reason })?;
        Ok(Self {
            localizer: TowerLocalizer::new(map, params.localizer),
            candidates: SeqJoin::new(PENDING),
            points: Vec::new(),
        })
    }

    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let seq = input.header.seq;
        let paired = match input.payload {
            Payload::Candidates(c) => self.candidates.first(seq, *c),
            Payload::Cloud(points) => {
                self.points.clear();
                self.points.extend_from_slice(points);
                self.candidates.second(seq)
            }
            _ => return Err(StageError::BadInput("unexpected message kind".into())),
        };
        let Some(candidates) = paired else {
            return Ok(());
        };
        let prior = input.header.pose;
        let outcomes = self
            .localizer
            .update(seq, &prior, candidates.as_slice(), &self.points);
        for o in outcomes.iter().filter(|o| o.rejected.is_some()) {
            tracing::debug!(
                "seq {seq}: tower {:?}: {:?}",
                o.tower_id,
                o.rejected.map(NoFix::as_str)
            );
        }
        // One message per scan (downstream stages de-duplicate by seq): the best
        // fix if any tower gave one, else why there is none.
        let best = best_fix(outcomes).map(|(o, fix, id)| (*o, fix, id));
        let message = match best {
            Some((o, fix, tower_id)) => {
                // The fix is where the sensor was when its sweep passed the tower, not
                // at the scan's stamp (its first column): at 2.5 m/s the difference is
                // up to 0.25 m. The stamp says when, so fusion and evaluation use it.
                let [x, y, _] = candidates.as_slice()[o.index].centroid;
                let seen = input.header.layout.direction_time_ns(x, y);
                out.header_mut().stamp_ns = input.header.stamp_ns.saturating_add(seen);
                TowerFix {
                    status: FixStatus::Valid,
                    tower_id,
                    tower_position: self
                        .localizer
                        .map
                        .towers
                        .iter()
                        .find(|t| t.id == tower_id)
                        .map_or([f64::NAN; 3], |t| t.position),
                    converged: o.converged.unwrap_or(false),
                    iterations: o.iterations.unwrap_or(0),
                    num_inliers: (o.inlier_fraction.unwrap_or(0.0) * o.densified_points as f64)
                        as u32,
                    x: fix.position[0],
                    y: fix.position[1],
                    z: fix.position[2],
                    yaw: fix.heading,
                    covariance: fix.covariance,
                    fitness: o.fitness_m2.unwrap_or(f64::MAX),
                    inlier_fraction: o.inlier_fraction.unwrap_or(0.0),
                    heading_ambiguity: fix.heading_ambiguity,
                }
            }
            // Candidates are largest first: the first a gate rejected says why.
            None => TowerFix {
                status: outcomes
                    .iter()
                    .find_map(|o| o.rejected.and_then(NoFix::gate))
                    .map_or(FixStatus::NoTower, FixStatus::from),
                ..Default::default()
            },
        };
        out.send(0, message)?;
        Ok(())
    }
}

fn main() -> ExitCode {
    run_main::<Icp>("icp")
}
