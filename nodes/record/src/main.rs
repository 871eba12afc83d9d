//! Records pipeline topics to an MCAP file in the ROS 2 profile: clouds (scans,
//! clusters) as sensor_msgs/PointCloud2 (x, y, z, intensity), odometry and estimates
//! as nav_msgs/Odometry, valid tower fixes as geometry_msgs/PoseWithCovarianceStamped.
//! Foxglove opens the file, `ros2 bag play` plays it, and the `replay` stage reads it
//! back. Topic names in the file are `<prefix>/<port>`; beside each, unless `native =
//! false`, `<prefix>/<port>/native` has every message in pylonloc's exact form
//! (`io::log::native`), from which a replay publishes what the live run published, bit
//! for bit.

use std::process::ExitCode;

use pylonloc_common::io::log::record_params::RecordParams;
use pylonloc_common::io::log::recording::Recording;
use pylonloc_common::msg::MsgKind;
use pylonloc_common::runtime::{run_main, Input, Outputs, Payload, PortSpec, Stage, StageError};

struct Record {
    recording: Option<Recording>,
}

/// The last input, after the recorded ones (see `INPUTS`), and the output that
/// passes it on.
const SCAN_DONE: usize = <Record as Stage>::INPUTS.len() - 1;
const RECORDED: usize = 0;

impl Stage for Record {
    type Params = RecordParams;
    const INPUTS: &'static [PortSpec] = &[
        PortSpec::new("scan", MsgKind::Cloud),
        PortSpec::new("gps", MsgKind::Odometry),
        PortSpec::new("fcu", MsgKind::Odometry),
        PortSpec::new("estimate", MsgKind::Estimate),
        PortSpec::new("gps_only", MsgKind::Estimate),
        PortSpec::new("clusters", MsgKind::Cloud),
        PortSpec::new("fix", MsgKind::TowerFix),
        // A lidar's per-pixel fields beside `scan` (the ouster stage's `returns`).
        PortSpec::new("returns", MsgKind::Returns),
        // Not recorded: fuse's answer to a scan, passed on to `recorded` once written.
        // Last, so it is taken only when every input above is drained.
        PortSpec::new("scan_done", MsgKind::Estimate),
    ];
    /// A lockstep source paced by `recorded` instead of `scan_done` never runs ahead of
    /// the recorder: a recorder starved of CPU then slows the flight instead of
    /// losing the estimates of a scan period from its full input buffers.
    const OUTPUTS: &'static [PortSpec] = &[PortSpec::optional("recorded", MsgKind::Estimate)];

    fn new(p: RecordParams) -> Result<Self, StageError> {
        let ports: Vec<&str> = Self::INPUTS[..SCAN_DONE].iter().map(|s| s.name).collect();
        Ok(Self {
            recording: Some(p.start(&ports)?),
        })
    }

    fn warn_when_silent(&self, _port: usize) -> bool {
        false
    }

    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        if input.port == SCAN_DONE {
            return match input.payload {
                Payload::Estimate(e) if out.is_open(RECORDED) => out.send(RECORDED, *e),
                _ => Ok(()),
            };
        }
        let recording = self.recording.as_mut().expect("until stop");
        recording
            .record(input.port, input.payload, input.header, out.epoch_ns())
            .map_err(|e| StageError::BadInput(e.to_string()))
    }

    fn stop(&mut self) {
        match self.recording.take().map(Recording::finish) {
            Some(Ok(s)) => tracing::info!(
                "record: {} messages written, {} dropped",
                s.written,
                s.dropped
            ),
            Some(Err(e)) => tracing::error!("record: {e}"),
            None => {}
        }
    }
}

fn main() -> ExitCode {
    run_main::<Record>("record")
}
