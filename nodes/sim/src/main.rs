//! The simulated flight as a source stage: publishes what a real sensor driver and
//! flight controller would (scans, GPS, FCU odometry) plus ground truth for
//! evaluation, paced by the wall clock (real time).

use std::process::ExitCode;

use pylonloc_common::msg::FrameId;
use pylonloc_common::runtime::{
    run_main, Outputs, Paced, PacedSource, Pacer, PacingParams, PortSpec, StageError, Tick,
};
use pylonloc_common::sim::feed::{Feed, FCU_PERIOD};
use pylonloc_common::sim::publisher::{self, FlightPublisher};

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
    const OUTPUTS: &'static [PortSpec] = publisher::OUTPUTS;

    fn new(params: Params) -> Result<(Self, Pacer), StageError> {
        // In real time a scan must be ready when it is due.
        let render_ahead = params.render_ahead || !params.pacing.lockstep();
        let scenario = std::path::Path::new(&params.scenario);
        let feed = Feed::open(scenario, &params.set, render_ahead)
            .map_err(|e| StageError::invalid_param("scenario", e))?;
        let sim = Self(FlightPublisher::new(feed, FrameId::new(&params.frame_id)));
        // A restarted flight resumes where the pipeline's last answer says.
        Ok((sim, params.pacing.pacer(FCU_PERIOD, true)))
    }

    fn next_scan(&self) -> u64 {
        self.0.next_scan()
    }

    fn step(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        self.0.step(out)
    }

    fn resume_after(&mut self, answered: u64, out: &mut Outputs<'_>) -> Result<(), StageError> {
        self.0.resume_after(answered, out)
    }

    fn tick(&mut self, tick: Tick, out: &mut Outputs<'_>) -> Result<(), StageError> {
        self.0.tick(tick.seq, out)
    }
}

fn main() -> ExitCode {
    run_main::<Paced<SimStage>>("sim")
}
