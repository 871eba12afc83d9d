//! The flight controller's telemetry out as the stage publishes it: GPS and
//! flight-controller odometry on their ports, each stream numbered on from where
//! the pipeline clock says it is (a restarted stage continues, one step per
//! message).

use super::{FcuLink, FcuParams, MavMessage, Telemetry};
use crate::clock::realtime_ns;
use crate::msg::{FrameId, Header, MsgKind};
use crate::runtime::{Outputs, PortSpec, StageError};

/// The fcu stage's outputs; `GPS` and `FCU` index them.
pub const OUTPUTS: &[PortSpec] = &[
    PortSpec::new("gps", MsgKind::Odometry),
    PortSpec::new("fcu", MsgKind::Odometry),
];
const GPS: usize = 0;
const FCU: usize = 1;

/// The nominal period of each stream, ns (GPS 10 Hz, flight controller 100 Hz).
const PERIOD_NS: [u64; 2] = [100_000_000, 10_000_000];

#[derive(Debug)]
pub struct TelemetryPublisher {
    pub telemetry: FcuLink,
    frame_id: FrameId,
    seq: [u64; 2],
}

impl TelemetryPublisher {
    pub fn new(params: FcuParams, frame_id: FrameId) -> Self {
        Self {
            telemetry: FcuLink::new(params),
            frame_id,
            seq: [0; 2],
        }
    }

    /// `msg` ingested; the odometry it completes, if any, published.
    pub fn publish(&mut self, msg: &MavMessage, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let (port, odometry) = match self.telemetry.ingest(msg) {
            Some(Telemetry::Gps(o)) => (GPS, o),
            Some(Telemetry::FlightController(o)) => (FCU, o),
            None => return Ok(()),
        };
        let now = realtime_ns();
        let from_clock = now.saturating_sub(out.epoch_ns()) / PERIOD_NS[port];
        self.seq[port] = (self.seq[port] + 1).max(from_clock);
        *out.header_mut() = Header::new(self.seq[port], now, self.frame_id);
        out.send(port, odometry)
    }
}
