//! The icp stage: tower candidates (shapes and points, paired by seq) in, tower
//! fixes out: one message per scan, the best valid fix or why there is none. A
//! valid fix is stamped when the sweep passed the tower.

use std::path::PathBuf;
use std::process::ExitCode;

use pylonloc_common::msg::{Candidates, MsgKind, PointXYZI};
use pylonloc_common::perception::tower_localizer::{LocalizerParams, NoFix, TowerLocalizer};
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
        let map =
            TowerMap::load_param(&params.map).map_err(|e| StageError::invalid_param("map", e))?;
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
        let (message, from) = self.localizer.scan_fix();
        if let Some(index) = from {
            // The fix is where the sensor was when its sweep passed the tower, not at
            // the scan's stamp (its first column): at 2.5 m/s the difference is up to
            // 0.25 m. The stamp says when, so fusion and evaluation use it.
            let [x, y, _] = candidates.as_slice()[index].centroid;
            let seen = input.header.layout.direction_time_ns(x, y);
            out.header_mut().stamp_ns = input.header.stamp_ns.saturating_add(seen);
        }
        out.send(0, message)?;
        Ok(())
    }
}

fn main() -> ExitCode {
    run_main::<Icp>("icp")
}
