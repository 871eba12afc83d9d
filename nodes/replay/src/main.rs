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

use pylonloc_common::io::log::publisher::{self, LogPublisher};
use pylonloc_common::io::log::replay_params::ReplayParams;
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

const PERIOD: Duration = Duration::from_millis(5);

struct Replay(LogPublisher);

impl PacedSource for Replay {
    type Params = Params;
    const OUTPUTS: &'static [PortSpec] = publisher::OUTPUTS;

    fn new(p: Params) -> Result<(Self, Pacer), StageError> {
        let (playback, headers) = p.log.open(p.pacing.lockstep())?;
        // A replay starts from the log's beginning whenever it starts: an answer
        // it did not wait for releases the next scan too.
        let pacer = p.pacing.pacer(PERIOD, false);
        Ok((Self(LogPublisher::new(playback, headers)), pacer))
    }

    fn next_scan(&self) -> u64 {
        self.0.next_scan()
    }

    fn step(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        self.0.step(out)
    }

    fn tick(&mut self, _tick: Tick, out: &mut Outputs<'_>) -> Result<(), StageError> {
        self.0.publish_due(out)
    }

    fn stop(&mut self) {
        self.0.log_counts();
    }
}

fn main() -> ExitCode {
    run_main::<Paced<Replay>>("replay")
}
