//! The simulated flight as a source stage: publishes what a real sensor driver and
//! flight controller would (scans, GPS, FCU odometry) plus ground truth for
//! evaluation, paced by the wall clock (real time).

use std::process::ExitCode;

use pylonloc_common::msg::{FrameId, Header, MsgKind};
use pylonloc_common::runtime::{
    is_restart, run_main, Outputs, Paced, PacedSource, Pacer, PacingParams, PortSpec, StageError,
    Tick,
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

const SCAN: usize = 0;
const GPS: usize = 1;
const FCU: usize = 2;
const TRUTH: usize = 3;

struct SimStage {
    feed: Feed,
    frame_id: FrameId,
}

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
        let sim = Self {
            feed,
            frame_id: FrameId::new(&params.frame_id),
        };
        // A restarted flight resumes where the pipeline's last answer says.
        let pacer = params.pacing.pacer(FCU_PERIOD, true);
        Ok((sim, pacer))
    }

    fn next_scan(&self) -> u64 {
        self.feed.next_scan()
    }

    /// Lockstep: the samples of the next scan period, then its scan.
    fn step(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        if self.feed.scans_over() {
            out.finish();
            return Ok(());
        }
        self.publish_until(self.feed.next_period_end(), out)?;
        self.publish_scan(out)
    }

    fn resume_after(&mut self, answered: u64, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let scan = self.feed.resume_after(answered);
        tracing::warn!(
            "resuming the flight at scan {scan} ({:.1} s): the pipeline answered scan {answered}",
            self.feed.sim().scan_time(scan)
        );
        self.step(out)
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
    run_main::<Paced<SimStage>>("sim")
}
