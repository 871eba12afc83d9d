//! A recorded flight as the pipeline's source: scans, flight-controller odometry and
//! GPS from a ROS 1 bag, an MCAP file or a ROS 2 bag directory, published as the
//! sensor drivers would. Paced by the recording's log times (times `rate`), or in
//! lockstep with the pipeline as the simulator is: each scan is released with the
//! FCU and GPS samples stamped before the next scan, in stamp order (GPS first at
//! equal stamps), whatever order the recorder wrote them in.
//!
//! Stamps are moved to the pipeline clock (epoch + log-relative time / rate), so
//! latency figures mean the same as live; a scan carries the flight controller's
//! pose at its capture, as the ouster stage stamps it. A log pylonloc recorded has
//! every message's exact header (and odometry) beside its ROS form: then what is
//! published is what the live run published, stamps moved from its epoch to this
//! one, so a lockstep replay repeats the live run's estimates bit for bit.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use pylonloc_common::geo::LocalFrame;
use pylonloc_common::io::log::headers::Headers;
use pylonloc_common::io::log::playback::{Due, Pending, Playback, Stream};
use pylonloc_common::io::log::replay::{ReplaySource, ReplayTopics, Replayed};
use pylonloc_common::msg::{FrameId, MsgKind};
use pylonloc_common::runtime::{
    run_main, Input, Next, Outputs, Pacer, Pacing, PortSpec, Stage, StageError, Tick,
};

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// The log: `.bag` (ROS 1), `.mcap`, or a ROS 2 bag directory with one `.mcap`.
    file: String,
    cloud_topic: String,
    /// nav_msgs/Odometry of the flight controller (attitude and heading for the scans
    /// and the heading filter).
    odometry_topic: String,
    /// nav_msgs/Odometry of GPS positions in the local frame ("" for none).
    gps_odometry_topic: String,
    /// sensor_msgs/NavSatFix ("" for none); needs `origin`.
    navsat_topic: String,
    /// Latitude, longitude (deg) and height (m) of the local frame's origin.
    origin: Option<[f64; 3]>,
    /// Frame id of the published scans ("" keeps the recorded one).
    frame_id: String,
    /// One rotation of the lidar, s, for clouds stamped when their sweep began with
    /// column 0 along -x of the cloud's frame, turning clockwise (an Ouster cloud in
    /// its sensor frame, as ouster-ros stamps it): icp then stamps a fix when the
    /// sweep passed the tower. 0: unknown, fixes keep the scan's stamp. A ROS cloud
    /// does not say it, and a recording of pylonloc's own carries its live value.
    sweep_s: f64,
    pacing: Pacing,
    /// Real-time speed factor (2 = twice as fast).
    rate: f64,
    lockstep_timeout_ms: u64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            file: String::new(),
            cloud_topic: "/uav1/os_cloud_nodelet/points".into(),
            odometry_topic: "/uav1/hw_api/odometry".into(),
            gps_odometry_topic: String::new(),
            navsat_topic: "/uav1/hw_api/gnss".into(),
            origin: None,
            frame_id: String::new(),
            sweep_s: 0.0,
            pacing: Pacing::Realtime,
            rate: 1.0,
            lockstep_timeout_ms: 200,
        }
    }
}

const SCAN: usize = 0;
const GPS: usize = 1;
const FCU: usize = 2;
const PERIOD: Duration = Duration::from_millis(5);

struct Replay {
    playback: Playback,
    pacer: Pacer,
    headers: Headers,
    /// Header seq of the last scan published: the answer that releases the next.
    released: Option<u64>,
    ended: bool,
}

impl Stage for Replay {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("done", MsgKind::Estimate)];
    const OUTPUTS: &'static [PortSpec] = &[
        PortSpec::new("scan", MsgKind::Cloud),
        PortSpec::new("gps", MsgKind::Odometry),
        PortSpec::new("fcu", MsgKind::Odometry),
    ];

    fn new(p: Params) -> Result<Self, StageError> {
        let invalid = |key, reason: String| StageError::InvalidParam { key, reason };
        if p.file.is_empty() {
            return Err(invalid("file", "no log file given".into()));
        }
        if !(p.rate > 0.0 && p.rate.is_finite()) {
            return Err(invalid(
                "rate",
                format!("{} is not a positive factor", p.rate),
            ));
        }
        if !(0.0..1.0).contains(&p.sweep_s) {
            return Err(invalid(
                "sweep_s",
                format!(
                    "{} is not a lidar's rotation time in s (0 for unknown, else below 1)",
                    p.sweep_s
                ),
            ));
        }
        let origin = match p.origin {
            Some([lat, lon, h]) if lat.abs() <= 90.0 && lon.abs() <= 180.0 => {
                Some(LocalFrame::new(lat, lon, h))
            }
            Some(o) => return Err(invalid("origin", format!("{o:?} is not lat, lon, height"))),
            None if !p.navsat_topic.is_empty() => {
                return Err(invalid(
                    "origin",
                    format!(
                        "NavSatFix on `{}` needs the local frame's origin [lat, lon, height]",
                        p.navsat_topic
                    ),
                ))
            }
            None => None,
        };
        let topics = ReplayTopics {
            cloud: p.cloud_topic,
            odometry: p.odometry_topic,
            gps_odometry: p.gps_odometry_topic,
            navsat: p.navsat_topic,
        };
        let source = ReplaySource::open(
            &PathBuf::from(&p.file),
            topics,
            origin,
            pylonloc_common::msg::CLOUD_CAPACITY * 64,
        )
        .map_err(|e| invalid("file", e.to_string()))?;
        let rate = if p.pacing == Pacing::Lockstep {
            1.0
        } else {
            p.rate
        };
        Ok(Self {
            playback: Playback::new(source, rate),
            // A replay starts from the log's beginning whenever it starts.
            pacer: Pacer::new(p.pacing, p.lockstep_timeout_ms, PERIOD, false),
            headers: Headers::new(
                (!p.frame_id.is_empty()).then(|| FrameId::new(&p.frame_id)),
                (p.sweep_s * 1e9).round() as u64,
            ),
            released: None,
            ended: false,
        })
    }

    fn period(&self) -> Option<Duration> {
        self.pacer.period()
    }

    fn deadline(&self, _port: usize) -> Option<Duration> {
        Some(self.pacer.deadline())
    }

    fn warn_when_silent(&self, _port: usize) -> bool {
        false
    }

    /// Lockstep: the pipeline answered a scan.
    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let next = self.released.map_or(0, |s| s + 1);
        match self.pacer.answered(input.header.seq, next) {
            Next::Wait => Ok(()),
            // A replay never resumes: an answer it did not wait for releases too.
            Next::Step | Next::ResumeAfter(_) => self.step(out),
        }
    }

    /// Lockstep: nobody answered in time; go on (also starts the replay).
    fn on_idle(&mut self, _port: usize, out: &mut Outputs<'_>) -> Result<(), StageError> {
        match self.pacer.idle() {
            Next::Wait => Ok(()),
            _ => self.step(out),
        }
    }

    /// Real time: everything whose log time has come, in log order.
    fn tick(&mut self, _tick: Tick, out: &mut Outputs<'_>) -> Result<(), StageError> {
        loop {
            match self.playback.next_due(out.epoch_ns()) {
                Due::Message(p) => self.publish(out, p)?,
                Due::Later => return Ok(()),
                Due::Ended => {
                    self.end(out);
                    return Ok(());
                }
            }
        }
    }

    fn stop(&mut self) {
        tracing::info!(
            "replay: {} scans, {} GPS, {} FCU messages published; {} messages skipped",
            self.headers.count(Stream::Scan),
            self.headers.count(Stream::Gps),
            self.headers.count(Stream::Fcu),
            self.playback.skipped()
        );
    }
}

impl Replay {
    /// Lockstep: the next scan, after the samples stamped before the scan that
    /// follows it (as the simulator releases them).
    fn step(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let (due, scan) = self.playback.next_scan(out.epoch_ns());
        for p in due {
            self.publish(out, p)?;
        }
        match scan {
            Some(scan) => self.publish(out, scan),
            None => {
                self.end(out);
                Ok(())
            }
        }
    }

    fn end(&mut self, out: &mut Outputs<'_>) {
        if !self.ended {
            self.ended = true;
            out.finish();
        }
    }

    fn publish(&mut self, out: &mut Outputs<'_>, p: Pending) -> Result<(), StageError> {
        *out.header_mut() = self.headers.next(&self.playback, &p);
        match p.item.message {
            Replayed::Scan { points, .. } => {
                self.released = Some(out.header().seq);
                out.send_cloud(SCAN, &points)
            }
            Replayed::Fcu { odometry, .. } => out.send(FCU, odometry),
            Replayed::Gps { odometry, .. } => out.send(GPS, odometry),
        }
    }
}

fn main() -> ExitCode {
    run_main::<Replay>("replay")
}
