//! The simulated flight as a source stage: publishes what a real sensor driver and
//! flight controller would (scans, GPS, FCU odometry) plus ground truth for
//! evaluation, paced by the wall clock (real time).

use std::process::ExitCode;

use pylonloc_common::msg::{FrameId, Header, MsgKind};
use pylonloc_common::runtime::{
    is_restart, run_main, Input, Next, Outputs, Pacer, Pacing, PortSpec, Stage, StageError, Tick,
};
use pylonloc_common::sim::feed::{Feed, Reading, FCU_PERIOD};

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// Scenario file.
    scenario: String,
    /// Scenario overrides, `key.path=value`.
    set: Vec<String>,
    frame_id: String,
    /// `realtime`: 10 Hz wall clock, as a sensor. `lockstep`: scan k+1 only once the
    /// pipeline has answered scan k on the `done` input (an estimate whose header
    /// seq is k or later), or after `lockstep_timeout_ms`.
    pacing: Pacing,
    lockstep_timeout_ms: u64,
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
            pacing: Pacing::Realtime,
            lockstep_timeout_ms: 200,
            render_ahead: true,
        }
    }
}

const SCAN: usize = 0;
const GPS: usize = 1;
const FCU: usize = 2;
const TRUTH: usize = 3;

struct SimStage {
    feed: Feed,
    frame_id: FrameId,
    pacer: Pacer,
}

impl Stage for SimStage {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("done", MsgKind::Estimate)];
    const OUTPUTS: &'static [PortSpec] = &[
        PortSpec::new("scan", MsgKind::Cloud),
        PortSpec::new("gps", MsgKind::Odometry),
        PortSpec::new("fcu", MsgKind::Odometry),
        PortSpec::new("truth", MsgKind::GroundTruth),
    ];

    fn new(params: Params) -> Result<Self, StageError> {
        // In real time a scan must be ready when it is due.
        let render_ahead = params.render_ahead || params.pacing == Pacing::Realtime;
        let scenario = std::path::Path::new(&params.scenario);
        let feed = Feed::open(scenario, &params.set, render_ahead).map_err(|reason| {
            StageError::InvalidParam {
                key: "scenario",
                reason,
            }
        })?;
        Ok(Self {
            feed,
            frame_id: FrameId::new(&params.frame_id),
            pacer: Pacer::new(params.pacing, params.lockstep_timeout_ms, FCU_PERIOD, true),
        })
    }

    fn period(&self) -> Option<std::time::Duration> {
        self.pacer.period()
    }

    fn deadline(&self, _port: usize) -> Option<std::time::Duration> {
        Some(self.pacer.deadline())
    }

    fn warn_when_silent(&self, _port: usize) -> bool {
        false
    }

    /// Only lockstep pacing waits for the pipeline's answers.
    fn uses_input(&self, _port: usize) -> bool {
        self.pacer.lockstep()
    }

    /// Lockstep: the pipeline answered a scan (the only pacing that reads `done`).
    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        match self.pacer.answered(input.header.seq, self.feed.next_scan()) {
            Next::Wait => Ok(()),
            Next::Step => self.step(out),
            Next::ResumeAfter(answered) => {
                let scan = self.feed.resume_after(answered);
                tracing::warn!(
                    "resuming the flight at scan {scan} ({:.1} s): the pipeline answered scan {answered}",
                    self.feed.sim().scan_time(scan)
                );
                self.step(out)
            }
        }
    }

    /// Lockstep: nobody answered in time; go on (also starts the flight).
    fn on_idle(&mut self, _port: usize, out: &mut Outputs<'_>) -> Result<(), StageError> {
        match self.pacer.idle() {
            Next::Wait => Ok(()),
            _ => self.step(out),
        }
    }

    fn tick(&mut self, tick: Tick, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let Some(t) = self.feed.realtime_tick(tick.seq, is_restart()) else {
            out.finish();
            return Ok(());
        };
        self.publish_until(t, out)?;
        if self.feed.scan_is_due(t) {
            self.publish_scan(out)?;
        }
        Ok(())
    }
}

impl SimStage {
    /// Lockstep: the samples of the next scan period, then its scan.
    fn step(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        if self.feed.scans_over() {
            out.finish();
            return Ok(());
        }
        self.publish_until(self.feed.next_period_end(), out)?;
        self.publish_scan(out)
    }

    /// The samples stamped up to flight time `t`, in the feed's order.
    fn publish_until(&mut self, t: f64, out: &mut Outputs<'_>) -> Result<(), StageError> {
        while let Some(sample) = self.feed.next_sample(t) {
            let stamp_ns = out.epoch_ns() + sample.offset_ns;
            match sample.reading {
                Reading::Gps(fix) => {
                    *out.header_mut() = Header::new(sample.seq, stamp_ns, FrameId::new("uav1/gps"));
                    out.send(GPS, fix)?;
                }
                Reading::Fcu { odometry, truth } => {
                    *out.header_mut() = Header::new(sample.seq, stamp_ns, FrameId::new("uav1/fcu"));
                    out.send(FCU, odometry)?;
                    out.send(TRUTH, truth)?;
                }
            }
        }
        Ok(())
    }

    /// The next scan, with the pose the flight controller reported at its start.
    fn publish_scan(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        // `None`: the flight is over, or a scheduled LiDAR outage (in lockstep the
        // missing answer paces the flight on at the timeout).
        let Some(scan) = self.feed.take_scan() else {
            return Ok(());
        };
        *out.header_mut() = Header {
            pose: scan.pose,
            layout: scan.layout,
            ..Header::new(scan.seq, out.epoch_ns() + scan.offset_ns, self.frame_id)
        };
        let result = out.send_cloud(SCAN, &scan.points);
        self.feed.recycle(scan.points);
        result
    }
}

fn main() -> ExitCode {
    run_main::<SimStage>("sim")
}
