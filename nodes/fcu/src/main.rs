//! The flight controller's MAVLink link over UDP (PX4, ArduPilot, or a MAVLink
//! router) or a serial port: GPS_RAW_INT, ATTITUDE, GLOBAL_POSITION_INT and
//! LOCAL_POSITION_NED / ODOMETRY in, published as `gps` and `fcu` odometry in the
//! local ENU frame; every fused estimate out as the flight controller's
//! external-vision input. Sending never blocks: a full socket or serial buffer drops
//! the estimate (counted).

use std::net::SocketAddr;
use std::os::fd::RawFd;
use std::process::ExitCode;

use pylonloc_common::clock::realtime_ns;
use pylonloc_common::fcu::frames::{Framer, SequenceGaps};
use pylonloc_common::fcu::link::Link;
use pylonloc_common::fcu::{
    vision_message, FcuLink, FcuParams, MavMessage, Telemetry, VisionMessage,
};
use pylonloc_common::msg::{FrameId, Header, MsgKind};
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
    /// Where the flight controller's (or router's) datagrams arrive.
    listen: String,
    /// Where estimates go; empty: back to whoever sent the last datagram.
    send_to: String,
    /// A serial device (e.g. /dev/ttyACM0, /dev/ttyTHS1) instead of UDP; `listen`
    /// and `send_to` are then unused.
    serial: String,
    /// Serial line rate (PX4's TELEM2 to a companion computer: 921600).
    baud: u32,
    send: Send,
    system_id: u8,
    /// MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY.
    component_id: u8,
    frame_id: String,
    #[serde(flatten)]
    link: FcuParams,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            listen: "0.0.0.0:14540".into(),
            send_to: String::new(),
            serial: String::new(),
            baud: 921_600,
            send: Send::Odometry,
            system_id: 1,
            component_id: 197,
            frame_id: "uav1/pylonloc_origin".into(),
            link: FcuParams::default(),
        }
    }
}

#[derive(Debug, Default)]
struct Counts {
    messages: u64,
    /// UDP: datagrams without one CRC-valid message of the dialect; serial: bytes
    /// outside valid frames (garbage, CRC errors, unknown message ids).
    undecodable: u64,
    /// Frames missing from the senders' sequence numbers (CRC errors, bytes or
    /// datagrams lost on the way).
    lost: u64,
    sent: u64,
    /// Estimates not sent: no peer yet, or the socket or serial buffer was full.
    not_sent: u64,
}

struct Fcu {
    link: Link,
    state: State,
}

/// Everything but the transport, so that a message read from the link can be
/// published while the link is borrowed.
struct State {
    params: Params,
    telemetry: FcuLink,
    framer: Framer,
    gaps: SequenceGaps,
    seq: [u64; 2],
    counts: Counts,
    warned_undecodable: bool,
    warned_lost: bool,
}

const GPS: usize = 0;
const FCU: usize = 1;

impl Stage for Fcu {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("estimate", MsgKind::Estimate)];
    const OUTPUTS: &'static [PortSpec] = &[
        PortSpec::new("gps", MsgKind::Odometry),
        PortSpec::new("fcu", MsgKind::Odometry),
    ];

    fn new(params: Params) -> Result<Self, StageError> {
        let invalid = |key, reason: String| StageError::InvalidParam { key, reason };
        let link = if params.serial.is_empty() {
            let listen: SocketAddr = params
                .listen
                .parse()
                .map_err(|e| invalid("listen", format!("`{}`: {e}", params.listen)))?;
            let send_to = match params.send_to.as_str() {
                "" => None,
                s => Some(
                    s.parse()
                        .map_err(|e| invalid("send_to", format!("`{s}`: {e}")))?,
                ),
            };
            Link::udp(listen, send_to).map_err(|e| invalid("listen", format!("{listen}: {e}")))?
        } else {
            Link::serial(&params.serial, params.baud)
                .map_err(|e| invalid("serial", format!("{}: {e}", params.serial)))?
        };
        if let Some([lat, lon, _]) = params.link.origin {
            if !(lat.abs() <= 90.0 && lon.abs() <= 180.0) {
                return Err(invalid(
                    "origin",
                    format!("{lat}, {lon} is not a latitude, longitude"),
                ));
            }
        }
        tracing::info!(
            "fcu: MAVLink on {}, estimates as {:?}",
            link.describe(),
            params.send
        );
        Ok(Self {
            link,
            state: State {
                telemetry: FcuLink::new(params.link),
                framer: Framer::new(params.system_id, params.component_id),
                gaps: SequenceGaps::default(),
                params,
                seq: [0; 2],
                counts: Counts::default(),
                warned_undecodable: false,
                warned_lost: false,
            },
        })
    }

    fn device(&self) -> Option<RawFd> {
        Some(self.link.fd())
    }

    fn warn_when_silent(&self, _port: usize) -> bool {
        // No estimate before the first GPS fix is normal.
        false
    }

    fn on_readable(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let state = &mut self.state;
        let lost_before = state.counts.lost;
        let got = self.link.receive(256, |header, msg| {
            state.counts.lost += state.gaps.missing_before(header);
            state.publish(msg, out)
        })?;
        state.counts.messages += got.messages as u64;
        state.counts.undecodable += got.undecodable;
        if got.undecodable > 0 && !std::mem::replace(&mut state.warned_undecodable, true) {
            tracing::warn!(
                "fcu: input on {} holds no valid MAVLink message (CRC error, unknown id or not MAVLink); counted from now on",
                self.link.describe()
            );
        }
        if state.counts.lost > lost_before && !std::mem::replace(&mut state.warned_lost, true) {
            tracing::warn!(
                "fcu: MAVLink frames lost on {} (gaps in the sender's sequence numbers: CRC errors, bytes or datagrams lost); counted from now on",
                self.link.describe()
            );
        }
        Ok(())
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let Payload::Estimate(est) = input.payload else {
            return Err(StageError::BadInput("expected an estimate".into()));
        };
        let state = &mut self.state;
        let kind = match state.params.send {
            Send::None => return Ok(()),
            Send::Odometry => VisionMessage::Odometry,
            Send::VisionPositionEstimate => VisionMessage::VisionPositionEstimate,
        };
        let msg = vision_message(est, input.header.stamp_ns / 1000, kind);
        let frame = state
            .framer
            .frame(&msg)
            .map_err(|e| StageError::BadInput(format!("encoding {kind:?}: {e}")))?;
        // A slow or gone link must not hold the pipeline: drop and count.
        if self.link.send(frame) {
            state.counts.sent += 1;
        } else {
            state.counts.not_sent += 1;
        }
        Ok(())
    }

    fn stop(&mut self) {
        let state = &self.state;
        tracing::info!(
            "fcu: {:?}, {:?}, origin {:?}",
            state.counts,
            state.telemetry.counts,
            state.telemetry.origin()
        );
    }
}

impl State {
    fn publish(&mut self, msg: &MavMessage, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let (port, odometry, period_ns) = match self.telemetry.ingest(msg) {
            Some(Telemetry::Gps(o)) => (GPS, o, 100_000_000),
            Some(Telemetry::FlightController(o)) => (FCU, o, 10_000_000),
            None => return Ok(()),
        };
        let now = realtime_ns();
        // Continues after a restart (from the pipeline clock), one step per message.
        let from_clock = now.saturating_sub(out.epoch_ns()) / period_ns;
        self.seq[port] = (self.seq[port] + 1).max(from_clock);
        *out.header_mut() = Header::new(self.seq[port], now, FrameId::new(&self.params.frame_id));
        out.send(port, odometry)
    }
}

fn main() -> ExitCode {
    run_main::<Fcu>("fcu")
}
