//! The segment stage: the filtered cloud in, tower candidates out — their shapes
//! on `candidates`, the accepted ones' points on `clusters` (same seq). What a
//! tower looks like comes from the map's models.

use std::path::PathBuf;
use std::process::ExitCode;

use pylonloc_common::msg::{Candidates, MsgKind, PointXYZI};
use pylonloc_common::perception::segment::{
    pack, segment_into, SegmentParams, SegmentScratch, Segmented,
};
use pylonloc_common::perception::tower_map::TowerMap;
use pylonloc_common::runtime::{run_main, Input, Outputs, PortSpec, Stage, StageError};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default)]
struct Params {
    /// The tower map (a map file or a scenario file), relative to the working folder.
    map: PathBuf,
    #[serde(flatten)]
    segment: SegmentParams,
}

struct Segment {
    params: SegmentParams,
    scratch: SegmentScratch,
    found: Segmented,
    candidates: Candidates,
    clusters: Vec<PointXYZI>,
}

impl Stage for Segment {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("filtered", MsgKind::Cloud)];
    const OUTPUTS: &'static [PortSpec] = &[
        PortSpec::new("candidates", MsgKind::Candidates),
        PortSpec::new("clusters", MsgKind::Cloud),
    ];

    fn new(params: Params) -> Result<Self, StageError> {
        // The shape of a tower comes from the map's models.
        let map =
            TowerMap::load_param(&params.map).map_err(|e| StageError::invalid_param("map", e))?;
        let params = params.segment.for_map(map.envelope());
        params.validate()?;
        Ok(Self {
            params,
            scratch: SegmentScratch::default(),
            found: Segmented::default(),
            candidates: Candidates::default(),
            clusters: Vec::new(),
        })
    }

    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let points = input
            .payload
            .as_cloud()
            .ok_or_else(|| StageError::BadInput("expected a cloud".into()))?;
        segment_into(points, &self.params, &mut self.scratch, &mut self.found);
        pack(
            points,
            &self.found,
            &mut self.candidates,
            &mut self.clusters,
        );
        // The shapes first: the icp stage pairs the two by seq either way.
        out.send(0, self.candidates)?;
        out.send_cloud(1, &self.clusters)
    }
}

fn main() -> ExitCode {
    run_main::<Segment>("segment")
}
