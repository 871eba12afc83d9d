//! The simulated flight as a source stage: publishes what a real sensor driver and
//! flight controller would (scans, GPS, FCU odometry) plus ground truth for
//! evaluation, paced by the wall clock (real time).

use std::process::ExitCode;

use pylonloc_common::msg::{FrameId, MsgKind};
use pylonloc_common::runtime::{
    is_restart, run_main, Outputs, Paced, PacedSource, Pacer, PacingParams, PortSpec, StageError,
    Tick,
};
use pylonloc_common::sim::feed::{Feed, FCU_PERIOD};
use pylonloc_common::sim::publisher::FlightPublisher;

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// Scenario file.
    scenario: String,
    /// Scenario overrides, `key.path=value`.
    set: Vec<String>,
    frame_id: String,
    /// Real time: 10 Hz scans on the wall clock.
    #[serde(flatten)]
    pacing: PacingParams,
    /// Render scan k+1 on a worker thread while the pipeline handles scan k (the
    /// flight runs faster). `false`, lockstep only: render it once scan k is
    /// answered, so that the ray casting never competes with the pipeline for the
    /// cores, as no LiDAR driver would (latency benchmarks). Real time always
    /// renders ahead.
    render_ahead: bool,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            scenario: "scenarios/emi.toml".into(),
            set: Vec::new(),
            frame_id: "uav1/os_sensor".into(),
            pacing: PacingParams::default(),
            render_ahead: true,
        }
    }
}

struct SimStage(FlightPublisher);

impl PacedSource for SimStage {
    type Params = Params;
    const OUTPUTS: &'static [PortSpec] = &[
        PortSpec::new("scan", MsgKind::Cloud),
        PortSpec::new("gps", MsgKind::Odometry),
        PortSpec::new("fcu", MsgKind::Odometry),
        PortSpec::new("truth", MsgKind::GroundTruth),
    ];

    fn new(params: Params) -> Result<(Self, Pacer), StageError> {
        // In real time a scan must be ready when it is due.
        let render_ahead = params.render_ahead || !params.pacing.lockstep();
        let scenario = std::path::Path::new(&params.scenario);
        let feed = Feed::open(scenario, &params.set, render_ahead).map_err(|reason| {
            StageError::InvalidParam {
                key: "scenario",
                reason,
            }
        })?;
        let sim = Self(FlightPublisher::new(feed, FrameId::new(&params.frame_id)));
        // A restarted flight resumes where the pipeline's last answer says.
        Ok((sim, params.pacing.pacer(FCU_PERIOD, true)))
    }

    fn next_scan(&self) -> u64 {
        self.0.feed.next_scan()
    }

    fn step(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        self.0.step(out)
    }

    fn resume_after(&mut self, answered: u64, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let scan = self.0.feed.resume_after(answered);
        tracing::warn!(
            "resuming the flight at scan {scan} ({:.1} s): the pipeline answered scan {answered}",
            self.0.feed.sim().scan_time(scan)
        );
        self.0.step(out)
    }

    fn tick(&mut self, tick: Tick, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let Some(t) = self.0.feed.realtime_tick(tick.seq, is_restart()) else {
            out.finish();
            return Ok(());
        };
        self.0.publish_until(t, out)?;
        if self.0.feed.scan_is_due(t) {
            self.0.publish_scan(out)?;
        }
        Ok(())
    }
}

fn main() -> ExitCode {
    run_main::<Paced<SimStage>>("sim")
}
