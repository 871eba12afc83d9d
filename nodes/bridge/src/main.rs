//! The bridge stage: chosen topics off the UAV over zenoh, for the ground station
//! and the other UAVs of a team, and their topics in. What leaves is what the
//! launch file connects: the estimate, the GPS-only baseline, valid tower fixes and
//! the scan (voxel-downsampled and rate-limited), each under
//! `<prefix>/<uav>/<port>` in the wire format of `remote::wire` (ROS 2 CDR with a
//! versioned attachment, docs/wire.md), and the launcher's status report under
//! `<prefix>/<uav>/status`, put at `status_hz` and answered to queries
//! (`pylonloc status --remote`). What comes in (`receive`) is published on the
//! stage's outputs like any other topic.
//!
//! A slow or lost link never holds the pipeline: every put is best-effort with
//! zenoh's drop congestion control (a full transmission queue drops the message,
//! counted), nothing is queued in the bridge, and zenoh reconnects by itself.
//! Received samples reach the stage loop through a socket pair whose full buffer
//! drops them too.

use std::process::ExitCode;

use pylonloc_common::msg::MsgKind;
use pylonloc_common::remote::bridge::{BridgeLink, BridgeParams};
use pylonloc_common::runtime::{run_main, Input, Outputs, PortSpec, Stage, StageError, ENV_CHECK};

struct Bridge(BridgeLink);

impl Stage for Bridge {
    type Params = BridgeParams;
    const INPUTS: &'static [PortSpec] = &[
        PortSpec::new("estimate", MsgKind::Estimate),
        PortSpec::new("gps_only", MsgKind::Estimate),
        PortSpec::new("fix", MsgKind::TowerFix),
        PortSpec::new("scan", MsgKind::Cloud),
    ];
    const OUTPUTS: &'static [PortSpec] = &[
        PortSpec::new("remote_estimate", MsgKind::Estimate),
        PortSpec::new("remote_gps_only", MsgKind::Estimate),
    ];

    fn new(p: BridgeParams) -> Result<Self, StageError> {
        if std::env::var_os(ENV_CHECK).is_some() {
            return Ok(Self(p.unconnected()?));
        }
        Ok(Self(p.open(Self::INPUTS)?))
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        self.0
            .uplink
            .send(input.port, input.header, input.payload)
            .map_err(StageError::BadInput)
    }

    fn device(&self) -> Option<std::os::fd::RawFd> {
        self.0.fd()
    }

    fn on_readable(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        self.0.deliver(out)
    }

    fn stop(&mut self) {
        self.0.log_counts();
    }
}

fn main() -> ExitCode {
    run_main::<Bridge>("bridge")
}
