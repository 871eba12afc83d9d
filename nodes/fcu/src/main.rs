//! The flight controller's MAVLink link over UDP (PX4, ArduPilot, or a MAVLink
//! router): GPS_RAW_INT, ATTITUDE and LOCAL_POSITION_NED / ODOMETRY in, published as
//! `gps` and `fcu` odometry in the local ENU frame; every fused estimate out as the
//! flight controller's external-vision input. Sending never blocks: a full socket
//! drops the estimate (counted).

use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::process::ExitCode;

use mavlink::{MavHeader, MavlinkVersion};
use pylonloc_common::clock::realtime_ns;
use pylonloc_common::fcu::{
    vision_message, FcuLink, FcuParams, MavMessage, Telemetry, VisionMessage,
};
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
    /// Where the flight controller's (or router's) datagrams arrive.
    listen: String,
    /// Where estimates go; empty: back to whoever sent the last datagram.
    send_to: String,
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
    datagrams: u64,
    /// Datagrams without one CRC-valid message of the dialect (garbage, CRC errors,
    /// unknown message ids).
    undecodable: u64,
    sent: u64,
    /// Estimates not sent: no peer yet, or the socket was full.
    not_sent: u64,
}

struct Fcu {
    params: Params,
    socket: UdpSocket,
    peer: Option<SocketAddr>,
    link: FcuLink,
    buf: Vec<u8>,
    out_buf: Vec<u8>,
    sequence: u8,
    seq: [u64; 2],
    counts: Counts,
    warned_undecodable: bool,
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
        let listen: SocketAddr = params
            .listen
            .parse()
            .map_err(|e| invalid("listen", format!("`{}`: {e}", params.listen)))?;
        let socket =
            UdpSocket::bind(listen).map_err(|e| invalid("listen", format!("{listen}: {e}")))?;
        socket.set_nonblocking(true)?;
        let peer = match params.send_to.as_str() {
            "" => None,
            s => Some(
                s.parse()
                    .map_err(|e| invalid("send_to", format!("`{s}`: {e}")))?,
            ),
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
            "fcu: MAVLink on udp {listen}, estimates as {:?}",
            params.send
        );
        Ok(Self {
            link: FcuLink::new(params.link),
            params,
            socket,
            peer,
            buf: vec![0; 65_536],
            out_buf: Vec::with_capacity(512),
            sequence: 0,
            seq: [0; 2],
            counts: Counts::default(),
            warned_undecodable: false,
        })
    }

    fn device(&self) -> Option<RawFd> {
        Some(self.socket.as_raw_fd())
    }

    fn warn_when_silent(&self, _port: usize) -> bool {
        // No estimate before the first GPS fix is normal.
        false
    }

    fn on_readable(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        for _ in 0..256 {
            let (len, from) = match self.socket.recv_from(&mut self.buf) {
                Ok(r) => r,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) => return Err(e.into()),
            };
            self.counts.datagrams += 1;
            if self.params.send_to.is_empty() {
                self.peer = Some(from);
            }
            // Taken out for the loop, so publishing may borrow the stage.
            let buf = std::mem::take(&mut self.buf);
            let mut reader = mavlink::MavlinkReader::new(&buf[..len]);
            let (mut decoded, mut result) = (0, Ok(()));
            while let Ok((_, msg)) = reader.read_any_message::<MavMessage>() {
                decoded += 1;
                result = result.and(self.publish(&msg, out));
            }
            self.buf = buf;
            result?;
            if decoded == 0 {
                self.counts.undecodable += 1;
                if !std::mem::replace(&mut self.warned_undecodable, true) {
                    tracing::warn!("fcu: a datagram of {len} bytes from {from} holds no valid MAVLink message (CRC error, unknown id or not MAVLink); counted from now on");
                }
            }
        }
        Ok(())
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let Payload::Estimate(est) = input.payload else {
            return Err(StageError::BadInput("expected an estimate".into()));
        };
        let kind = match self.params.send {
            Send::None => return Ok(()),
            Send::Odometry => VisionMessage::Odometry,
            Send::VisionPositionEstimate => VisionMessage::VisionPositionEstimate,
        };
        let Some(peer) = self.peer else {
            self.counts.not_sent += 1;
            return Ok(());
        };
        let msg = vision_message(est, input.header.stamp_ns / 1000, kind);
        let header = MavHeader {
            system_id: self.params.system_id.into(),
            component_id: self.params.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.out_buf.clear();
        mavlink::write_versioned_msg(&mut self.out_buf, MavlinkVersion::V2, header, &msg)
            .map_err(|e| StageError::BadInput(format!("encoding {kind:?}: {e}")))?;
        match self.socket.send_to(&self.out_buf, peer) {
            Ok(_) => self.counts.sent += 1,
            // A slow or gone link must not hold the pipeline: drop and count.
            Err(_) => self.counts.not_sent += 1,
        }
        Ok(())
    }

    fn stop(&mut self) {
        tracing::info!(
            "fcu: {:?}, {:?}, origin {:?}",
            self.counts,
            self.link.counts,
            self.link.origin()
        );
    }
}

impl Fcu {
    fn publish(&mut self, msg: &MavMessage, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let (port, odometry, period_ns) = match self.link.ingest(msg) {
            Some(Telemetry::Gps(o)) => (GPS, o, 100_000_000),
            Some(Telemetry::FlightController(o)) => (FCU, o, 10_000_000),
            None => return Ok(()),
        };
        let now = realtime_ns();
        // Continues after a restart (from the pipeline clock), one step per message.
        let from_clock = now.saturating_sub(out.epoch_ns()) / period_ns;
        self.seq[port] = (self.seq[port] + 1).max(from_clock);
        let header = out.header_mut();
        header.seq = self.seq[port];
        header.stamp_ns = now;
        header.frame_id = FrameId::new(&self.params.frame_id);
        out.send(port, odometry)
    }
}

fn main() -> ExitCode {
    run_main::<Fcu>("fcu")
}
