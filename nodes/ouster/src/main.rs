//! An Ouster OS lidar as a source: lidar packets from UDP (or from a pcap file,
//! paced as recorded) are assembled into frames, projected, and published zero-copy
//! as an organised, destaggered cloud (rows = beams, NaN where there is no return),
//! and, when the launch file connects `returns`, every pixel's range, reflectivity,
//! signal, near-IR, ring and column time beside it.

use std::os::fd::RawFd;
use std::path::Path;
use std::process::ExitCode;

use pylonloc_common::clock::realtime_ns;
use pylonloc_common::msg::{CloudLayout, FrameId, Header, MsgKind};
use pylonloc_common::ouster::{
    returns, Field, Frame, FrameAssembler, FrameSeq, Intensity, PacketSource, Received, SensorInfo,
    XyzLut,
};
use pylonloc_common::pose_history::PoseHistory;
use pylonloc_common::runtime::{run_main, Input, Outputs, Payload, PortSpec, Stage, StageError};

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
enum Clock {
    /// Stamp frames with the host's clock at reception (a sensor without PTP counts
    /// from its own boot).
    #[default]
    Host,
    /// The sensor's column timestamps (PTP-synchronised sensors, recordings).
    Sensor,
}

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// The sensor's metadata JSON (as the sensor or ouster-sdk wrote it).
    metadata: String,
    /// Where to receive lidar packets; port 0 takes the metadata's `udp_port_lidar`.
    bind: String,
    /// Read this pcap instead of the network, paced as recorded.
    pcap: String,
    /// Replay speed of a pcap (2 = twice as fast as recorded).
    rate: f64,
    /// The lidar packets' destination port in the pcap; 0 takes the metadata's.
    pcap_port: u16,
    frame_id: String,
    intensity: Intensity,
    /// Publish frames that lack columns (NaN there) instead of dropping them.
    publish_incomplete: bool,
    clock: Clock,
    /// Kernel receive buffer: a 2048x10 sensor sends 12.7 MB/s.
    recv_buffer_bytes: usize,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            metadata: String::new(),
            bind: "0.0.0.0:0".into(),
            pcap: String::new(),
            rate: 1.0,
            pcap_port: 0,
            frame_id: "os_sensor".into(),
            intensity: Intensity::Reflectivity,
            publish_incomplete: true,
            clock: Clock::Host,
            recv_buffer_bytes: 8 << 20,
        }
    }
}

struct Ouster {
    source: PacketSource,
    assembler: FrameAssembler,
    publisher: Publisher,
    buf: Vec<u8>,
    logged_bad_packet: bool,
    all_fields: bool,
}

/// Output port of the per-pixel returns.
const RETURNS: usize = 1;

/// Turns finished frames into clouds.
struct Publisher {
    params: Params,
    info: SensorInfo,
    lut: XyzLut,
    seq: FrameSeq,
    dropped_incomplete: u64,
    poses: PoseHistory,
    warned_no_pose: bool,
}

impl Stage for Ouster {
    type Params = Params;
    /// The flight controller's odometry: each scan carries the pose at its capture.
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("fcu", MsgKind::Odometry)];
    const OUTPUTS: &'static [PortSpec] = &[
        PortSpec::new("scan", MsgKind::Cloud),
        // Costs every field's decoding and 4 MiB a frame: only when asked for.
        PortSpec::optional("returns", MsgKind::Returns),
    ];

    fn new(params: Params) -> Result<Self, StageError> {
        let invalid = |key, reason: String| StageError::InvalidParam { key, reason };
        if params.metadata.is_empty() {
            return Err(invalid(
                "metadata",
                "the sensor's metadata JSON is required".into(),
            ));
        }
        let info = SensorInfo::from_file(Path::new(&params.metadata))
            .map_err(|e| invalid("metadata", e.to_string()))?;
        if !(params.rate > 0.0 && params.rate.is_finite()) {
            return Err(invalid(
                "rate",
                format!("{} is not a positive speed-up", params.rate),
            ));
        }
        let source = if params.pcap.is_empty() {
            let mut addr: std::net::SocketAddr = params
                .bind
                .parse()
                .map_err(|e| invalid("bind", format!("`{}`: {e}", params.bind)))?;
            if addr.port() == 0 {
                addr.set_port(info.udp_port_lidar.unwrap_or(7502));
            }
            let source = PacketSource::udp(addr, params.recv_buffer_bytes)
                .map_err(|e| invalid("bind", format!("{addr}: {e}")))?;
            tracing::info!(
                "{} {} ({}, {} {}x{}) on udp {addr}",
                info.prod_line,
                info.prod_sn,
                info.firmware,
                info.profile,
                info.columns_per_frame,
                info.pixels_per_column
            );
            source
        } else {
            let port = match params.pcap_port {
                0 => info.udp_port_lidar.unwrap_or(7502),
                p => p,
            };
            PacketSource::pcap(Path::new(&params.pcap), port, params.rate)
                .map_err(|e| invalid("pcap", e.to_string()))?
        };
        Ok(Self {
            // Only what the cloud carries: the range and the chosen intensity.
            assembler: FrameAssembler::with_fields(&info, &[params.intensity.field()]),
            source,
            buf: vec![0; 65_536],
            logged_bad_packet: false,
            all_fields: false,
            publisher: Publisher {
                lut: XyzLut::new(&info),
                info,
                params,
                seq: FrameSeq::default(),
                dropped_incomplete: 0,
                // 2 s of a 100 Hz flight controller.
                poses: PoseHistory::new(200, 200_000_000),
                warned_no_pose: false,
            },
        })
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        if let Payload::Odometry(odometry) = input.payload {
            self.publisher.poses.push(input.header.stamp_ns, odometry);
        }
        Ok(())
    }

    fn warn_when_silent(&self, _port: usize) -> bool {
        // A bench setup or a recording without a flight controller is normal.
        false
    }

    fn device(&self) -> Option<RawFd> {
        Some(self.source.fd())
    }

    fn on_readable(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        if out.is_open(RETURNS) && !self.all_fields {
            // Before the first packet: every frame published has every field.
            self.assembler
                .set_fields(&[Field::Reflectivity, Field::Signal, Field::NearIr]);
            self.all_fields = true;
        }
        // Bounded, so statistics and shutdown are served between bursts.
        for _ in 0..1024 {
            match self.source.recv(&mut self.buf)? {
                Received::Packet(len) => self.packet(len, out)?,
                Received::Nothing => return Ok(()),
                Received::End => {
                    let mut result = Ok(());
                    self.assembler
                        .flush(&mut self.publisher.each(out, &mut result));
                    out.finish();
                    return result;
                }
            }
        }
        Ok(())
    }

    fn stop(&mut self) {
        tracing::info!(
            "ouster: {:?}; incomplete frames not published: {}",
            self.assembler.stats,
            self.publisher.dropped_incomplete
        );
    }
}

impl Ouster {
    fn packet(&mut self, len: usize, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let mut result = Ok(());
        let Self {
            assembler,
            publisher,
            buf,
            ..
        } = self;
        let pushed = assembler.push(&buf[..len], &mut publisher.each(out, &mut result));
        if let Err(e) = pushed {
            if !std::mem::replace(&mut self.logged_bad_packet, true) {
                tracing::warn!(
                    "ouster: dropping packets that do not match the metadata ({}): {e}; counted from now on",
                    self.publisher.params.metadata
                );
            }
        }
        result
    }
}

impl Publisher {
    /// What the assembler hands finished frames to: publishes each, keeping the
    /// last error for the caller.
    fn each<'a, 'o>(
        &'a mut self,
        out: &'a mut Outputs<'o>,
        result: &'a mut Result<(), StageError>,
    ) -> impl FnMut(&Frame) + use<'a, 'o> {
        move |frame| {
            if let Err(e) = self.publish(frame, out) {
                *result = Err(e);
            }
        }
    }

    fn publish(&mut self, frame: &Frame, out: &mut Outputs<'_>) -> Result<(), StageError> {
        if !frame.is_complete() && !self.params.publish_incomplete {
            self.dropped_incomplete += 1;
            return Ok(());
        }
        let Some((first_ts, last_ts)) = frame.time_span_ns() else {
            return Ok(());
        };
        let period = self.info.frame_period_ns();
        // The pipeline clock's scan index, for the first frame of a sensor run.
        let from_clock = realtime_ns().saturating_sub(out.epoch_ns()) / period;
        let seq = self.seq.next(frame.frame_id, frame.init_id, from_clock);
        let stamp_ns = match self.params.clock {
            Clock::Sensor => first_ts,
            Clock::Host => realtime_ns().saturating_sub(last_ts - first_ts),
        };
        let pose = self.poses.at(stamp_ns);
        if pose.is_none() && !std::mem::replace(&mut self.warned_no_pose, true) {
            tracing::warn!("ouster: no flight-controller pose near the capture time; scans go out level at the origin until one arrives");
        }
        *out.header_mut() = Header {
            pose: pose.unwrap_or_default(),
            layout: CloudLayout {
                width: self.info.columns_per_frame as u32,
                height: self.info.pixels_per_column as u32,
                sweep_ns: period,
            },
            ..Header::new(seq, stamp_ns, FrameId::new(&self.params.frame_id))
        };
        let (lut, intensity) = (&self.lut, self.params.intensity);
        out.send_cloud_with(0, lut.points(), |cloud| {
            lut.project(frame, intensity, cloud)
        })?;
        if out.is_open(RETURNS) {
            out.send_returns_with(RETURNS, lut.points(), |r| returns(frame, lut, first_ts, r))?;
        }
        Ok(())
    }
}

fn main() -> ExitCode {
    run_main::<Ouster>("ouster")
}
