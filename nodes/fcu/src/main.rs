//! The flight controller's MAVLink link over UDP (PX4, ArduPilot, or a MAVLink
//! router) or a serial port: GPS_RAW_INT, ATTITUDE, GLOBAL_POSITION_INT and
//! LOCAL_POSITION_NED / ODOMETRY in, published as `gps` and `fcu` odometry in the
//! local ENU frame; every fused estimate out as the flight controller's
//! external-vision input. Sending never blocks: a full socket or serial buffer drops
//! the estimate (counted).

use std::os::fd::RawFd;
use std::process::ExitCode;

use pylonloc_common::fcu::endpoint::{Endpoint, EndpointParams};
use pylonloc_common::fcu::publisher::{self, TelemetryPublisher};
use pylonloc_common::fcu::{vision_message, FcuParams, VisionMessage};
use pylonloc_common::msg::{FrameId, MsgKind};
use pylonloc_common::runtime::{run_main, Input, Outputs, Payload, PortSpec, Stage, StageError};

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
enum Send {
    #[default]
    Odometry,
    VisionPositionEstimate,
    /// Listen only.
    None,
}

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    #[serde(flatten)]
    endpoint: EndpointParams,
    send: Send,
    frame_id: String,
    #[serde(flatten)]
    link: FcuParams,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            endpoint: EndpointParams::default(),
            send: Send::Odometry,
            frame_id: "uav1/pylonloc_origin".into(),
            link: FcuParams::default(),
        }
    }
}

struct Fcu {
    endpoint: Endpoint,
    send: Option<VisionMessage>,
    publisher: TelemetryPublisher,
}

impl Stage for Fcu {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("estimate", MsgKind::Estimate)];
    const OUTPUTS: &'static [PortSpec] = publisher::OUTPUTS;

    fn new(params: Params) -> Result<Self, StageError> {
        params.link.validate()?;
        let endpoint = Endpoint::open(&params.endpoint)?;
        tracing::info!(
            "fcu: MAVLink on {}, estimates as {:?}",
            endpoint.describe(),
            params.send
        );
        Ok(Self {
            endpoint,
            send: match params.send {
                Send::None => None,
                Send::Odometry => Some(VisionMessage::Odometry),
                Send::VisionPositionEstimate => Some(VisionMessage::VisionPositionEstimate),
            },
            publisher: TelemetryPublisher::new(params.link, FrameId::new(&params.frame_id)),
        })
    }

    fn device(&self) -> Option<RawFd> {
        Some(self.endpoint.fd())
    }

    fn warn_when_silent(&self, _port: usize) -> bool {
        // No estimate before the first GPS fix is normal.
        false
    }

    fn on_readable(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let publisher = &mut self.publisher;
        self.endpoint.receive(|msg| publisher.publish(msg, out))
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let Payload::Estimate(est) = input.payload else {
            return Err(StageError::BadInput("expected an estimate".into()));
        };
        let Some(kind) = self.send else {
            return Ok(());
        };
        let msg = vision_message(est, input.header.stamp_ns / 1000, kind);
        self.endpoint
            .send(&msg)
            .map_err(|e| StageError::BadInput(format!("encoding {kind:?}: {e}")))
    }

    fn stop(&mut self) {
        let telemetry = &self.publisher.telemetry;
        tracing::info!(
            "fcu: {:?}, {:?}, origin {:?}",
            self.endpoint.traffic,
            telemetry.counts,
            telemetry.origin()
        );
    }
}

fn main() -> ExitCode {
    run_main::<Fcu>("fcu")
}
