//! The filter stage: a raw scan in, the levelled, downsampled cloud without the
//! UAV's body and the ground out.

use std::process::ExitCode;

use pylonloc_common::msg::{CloudLayout, FrameId, MsgKind, PointXYZI};
use pylonloc_common::perception::filter::{filter_scan, FilterParams, FilterScratch};
use pylonloc_common::perception::preallocated;
use pylonloc_common::runtime::{run_main, Input, Outputs, PortSpec, Stage, StageError};

struct Filter {
    params: FilterParams,
    scratch: FilterScratch,
    out: Vec<PointXYZI>,
}

impl Stage for Filter {
    type Params = FilterParams;
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("scan", MsgKind::Cloud)];
    const OUTPUTS: &'static [PortSpec] = &[PortSpec::new("filtered", MsgKind::Cloud)];

    fn new(params: FilterParams) -> Result<Self, StageError> {
        params.validate()?;
        // A scan's full size, allocated now: the heap stays flat over a flight.
        let capacity = pylonloc_common::msg::CLOUD_CAPACITY;
        Ok(Self {
            scratch: FilterScratch::with_capacity(capacity, &params),
            out: preallocated(capacity, PointXYZI::default()),
            params,
        })
    }

    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let points = input
            .payload
            .as_cloud()
            .ok_or_else(|| StageError::BadInput("expected a cloud".into()))?;
        let pose = input.header.pose;
        let report = filter_scan(
            points,
            pose.roll,
            pose.pitch,
            &self.params,
            &mut self.scratch,
            &mut self.out,
        );
        if report.after_ground == 0 {
            tracing::warn!(
                "seq {}: nothing left after filtering ({report:?})",
                input.header.seq
            );
        }
        let header = out.header_mut();
        // No longer organised, but icp still needs the sweep time to tell when the
        // tower was seen (`CloudLayout::direction_time_ns`).
        header.layout = CloudLayout {
            sweep_ns: header.layout.sweep_ns,
            ..CloudLayout::default()
        };
        let frame = format!("{}_untilted", header.frame_id.as_str());
        header.frame_id = FrameId::new(&frame);
        out.send_cloud(0, &self.out)
    }
}

fn main() -> ExitCode {
    run_main::<Filter>("filter")
}
