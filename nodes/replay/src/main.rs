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

use std::process::ExitCode;
use std::time::Duration;

use pylonloc_common::io::log::headers::Headers;
use pylonloc_common::io::log::playback::{Due, Pending, Playback, Stream};
use pylonloc_common::io::log::replay::Replayed;
use pylonloc_common::io::log::replay_params::ReplayParams;
use pylonloc_common::msg::MsgKind;
use pylonloc_common::runtime::{
    run_main, Outputs, Paced, PacedSource, Pacer, PacingParams, PortSpec, StageError, Tick,
};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    #[serde(flatten)]
    log: ReplayParams,
    /// Real time: the recording's log times (times `rate`).
    #[serde(flatten)]
    pacing: PacingParams,
}

const SCAN: usize = 0;
const GPS: usize = 1;
const FCU: usize = 2;
const PERIOD: Duration = Duration::from_millis(5);

struct Replay {
    playback: Playback,
    headers: Headers,
    /// Header seq of the last scan published: the answer that releases the next.
    released: Option<u64>,
    ended: bool,
}

impl PacedSource for Replay {
    type Params = Params;
    const OUTPUTS: &'static [PortSpec] = &[
        PortSpec::new("scan", MsgKind::Cloud),
        PortSpec::new("gps", MsgKind::Odometry),
        PortSpec::new("fcu", MsgKind::Odometry),
    ];

    fn new(p: Params) -> Result<(Self, Pacer), StageError> {
        let (playback, headers) = p.log.open(p.pacing.lockstep())?;
        let replay = Self {
            playback,
            headers,
            released: None,
            ended: false,
        };
        // A replay starts from the log's beginning whenever it starts: an answer
        // it did not wait for releases the next scan too.
        let pacer = p.pacing.pacer(PERIOD, false);
        Ok((replay, pacer))
    }

    fn next_scan(&self) -> u64 {
        self.released.map_or(0, |s| s + 1)
    }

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
    run_main::<Paced<Replay>>("replay")
}
