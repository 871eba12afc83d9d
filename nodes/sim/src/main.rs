//! The simulated flight as a source stage: publishes what a real sensor driver and
//! flight controller would (scans, GPS, FCU odometry) plus ground truth for
//! evaluation, paced by the wall clock (real time).

mod worker;

use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;

use pylonloc_common::msg::{
    CloudLayout, FrameId, GroundTruth, MsgKind, Odometry, OdometrySource, Pose,
};
use pylonloc_common::runtime::{
    is_restart, run_main, Input, Next, Outputs, Pacer, Pacing, PortSpec, Stage, StageError, Tick,
};
use pylonloc_common::sim::simulation::Simulation;

use worker::ScanWorker;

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
const FCU_PERIOD: Duration = Duration::from_millis(10);

struct SimStage {
    sim: Arc<Simulation>,
    worker: ScanWorker,
    frame_id: FrameId,
    next_fcu: usize,
    next_gps: usize,
    next_scan: u64,
    pacer: Pacer,
    render_ahead: bool,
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
        let sim = pylonloc_common::sim::load_with_overrides(
            std::path::Path::new(&params.scenario),
            &params.set,
        )
        .map_err(|e| StageError::InvalidParam {
            key: "scenario",
            reason: e.to_string(),
        })?;
        let sim = Arc::new(sim);
        if let Some(why) = &sim.default_reason {
            tracing::warn!("scenario {}: {why}", params.scenario);
        }
        tracing::info!(
            "scenario `{}`: {:.0} s flight, {} scans of {} points, {} primitives, beams from {}",
            sim.scenario.name,
            sim.duration_s(),
            sim.scans(),
            sim.lidar.points_per_scan(),
            sim.scene.primitives(),
            sim.lidar.beams.source
        );
        Ok(Self {
            worker: ScanWorker::start(sim.clone()),
            sim,
            frame_id: FrameId::new(&params.frame_id),
            next_fcu: 0,
            next_gps: 0,
            next_scan: 0,
            pacer: Pacer::new(params.pacing, params.lockstep_timeout_ms, FCU_PERIOD, true),
            // In real time a scan must be ready when it is due.
            render_ahead: params.render_ahead || params.pacing == Pacing::Realtime,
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

    /// Only lockstep pacing waits for the pipeline's answers.
    fn uses_input(&self, _port: usize) -> bool {
        self.pacer.lockstep()
    }

    /// Lockstep: the pipeline answered a scan (the only pacing that reads `done`).
    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        match self.pacer.answered(input.header.seq, self.next_scan) {
            Next::Wait => Ok(()),
            Next::Step => self.step(out),
            Next::ResumeAfter(answered) => {
                self.resume_after(answered);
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
        // Flight time follows the pipeline clock, so a restarted simulator resumes
        // the same flight at the same moment.
        let t = tick.seq as f64 * FCU_PERIOD.as_secs_f64();
        if t > self.sim.duration_s() {
            out.finish();
            return Ok(());
        }
        // A scan copy may delay a tick: catch up on every sample since the last one,
        // but never on more than 0.1 s of them.
        self.next_fcu = self.next_fcu.max((tick.seq as usize).saturating_sub(10));
        self.publish_until(t, out)?;
        let due = (t * self.sim.scenario.lidar.rate_hz).floor() as u64;
        if self.next_scan == 0 && due > 1 && is_restart() {
            // A restart in mid-flight: the scans of the downtime are gone, as a
            // sensor's would be; computing them now would only delay the live one.
            // (A first start that is late catches up: the flight has every scan.)
            tracing::warn!("resuming the flight at scan {due} ({t:.1} s)");
            self.next_scan = due;
        }
        // Every scan in order, each once it is due: a late one is late, not lost.
        if self.next_scan <= due {
            self.publish_scan(out)?;
        }
        Ok(())
    }
}

impl SimStage {
    /// Continues the flight at the scan after `answered`, with the samples of its period.
    fn resume_after(&mut self, answered: u64) {
        let scan = (answered + 1).min(self.sim.scans());
        let t = self.sim.scan_time(scan);
        tracing::warn!(
            "resuming the flight at scan {scan} ({t:.1} s): the pipeline answered scan {answered}"
        );
        self.next_scan = scan;
        self.next_fcu = self
            .next_fcu
            .max((t / FCU_PERIOD.as_secs_f64()).floor() as usize);
        self.next_gps = self
            .next_gps
            .max((t * self.sim.scenario.gps.rate_hz).floor() as usize);
    }

    /// Lockstep: the samples of the next scan period, then its scan.
    fn step(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        if self.next_scan >= self.sim.scans() {
            out.finish();
            return Ok(());
        }
        let end = self.sim.scan_time(self.next_scan + 1) - 1e-6;
        self.publish_until(end, out)?;
        self.publish_scan(out)
    }

    fn stamp(out: &Outputs<'_>, time_s: f64) -> u64 {
        out.epoch_ns() + (time_s * 1e9).round() as u64
    }

    /// FCU, ground-truth and GPS samples up to flight time `t`, in the order of their
    /// stamps, a GPS fix before the FCU sample of the same instant. One order for
    /// every run is what makes a lockstep flight (and its replay) repeat bit for bit:
    /// fuse then handles them in that order whatever its wake-ups.
    fn publish_until(&mut self, t: f64, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let upto =
            ((t / FCU_PERIOD.as_secs_f64()).floor() as usize).min(self.sim.fcu_samples() - 1);
        let gps_rate = self.sim.scenario.gps.rate_hz;
        let gps_upto = ((t * gps_rate).floor() as usize).min(self.sim.gps_fixes() - 1);
        loop {
            let fcu = (self.next_fcu <= upto)
                .then(|| Self::stamp(out, self.next_fcu as f64 * FCU_PERIOD.as_secs_f64()));
            let gps = (self.next_gps <= gps_upto)
                .then(|| Self::stamp(out, self.next_gps as f64 / gps_rate));
            match (gps, fcu) {
                (Some(g), f) if f.is_none_or(|f| g <= f) => self.publish_gps(g, out)?,
                (_, Some(f)) => self.publish_fcu(f, out)?,
                _ => return Ok(()),
            }
        }
    }

    fn publish_fcu(&mut self, stamp_ns: u64, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let i = self.next_fcu;
        let time = i as f64 * FCU_PERIOD.as_secs_f64();
        let f = self.sim.fcu_reported(i).expect("in range");
        let truth = self.sim.truth(time);
        set_header(
            out,
            i as u64,
            stamp_ns,
            FrameId::new("uav1/fcu"),
            Pose::default(),
        );
        out.send(
            FCU,
            Odometry {
                source: OdometrySource::FlightController,
                x: f.position.x,
                y: f.position.y,
                z: f.position.z,
                vx: f.velocity.x,
                vy: f.velocity.y,
                vz: f.velocity.z,
                roll: f.roll,
                pitch: f.pitch,
                heading: f.heading,
                horizontal_sigma: f64::NAN,
                vertical_sigma: f64::NAN,
                heading_sigma: self.sim.scenario.compass.white_sigma_deg.to_radians(),
                yaw_rate: f.yaw_rate,
            },
        )?;
        out.send(
            TRUTH,
            GroundTruth {
                x: truth.position.x,
                y: truth.position.y,
                z: truth.position.z,
                vx: truth.velocity.x,
                vy: truth.velocity.y,
                vz: truth.velocity.z,
                roll: truth.roll,
                pitch: truth.pitch,
                yaw: truth.yaw,
            },
        )?;
        self.next_fcu += 1;
        Ok(())
    }

    fn publish_gps(&mut self, stamp_ns: u64, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let j = self.next_gps;
        let Some((p, e)) = self.sim.gps(j) else {
            // A scheduled GPS outage.
            self.next_gps += 1;
            return Ok(());
        };
        set_header(
            out,
            j as u64,
            stamp_ns,
            FrameId::new("uav1/gps"),
            Pose::default(),
        );
        let vertical = e.claimed_sigma_m * self.sim.scenario.gps.vertical_factor;
        out.send(
            GPS,
            Odometry::gps_position([p.x, p.y, p.z], e.claimed_sigma_m, vertical),
        )?;
        self.next_gps += 1;
        Ok(())
    }

    /// The next scan, with the pose the flight controller reported at its start.
    fn publish_scan(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let scan = self.next_scan;
        if scan >= self.sim.scans() {
            return Ok(());
        }
        if !self.sim.scan_delivered(scan) {
            // A scheduled LiDAR outage: this scan never comes (in lockstep the
            // missing answer paces the flight on at the timeout).
            self.next_scan = scan + 1;
            return Ok(());
        }
        let points = self.worker.take(scan);
        if self.render_ahead {
            self.worker.request(scan + 1);
        }
        let start = self.sim.scan_time(scan);
        let p = self.sim.reported_sensor_pose(start);
        let (roll, pitch, yaw) = p.rotation.euler_angles();
        let pose = Pose {
            x: p.translation.x as f64,
            y: p.translation.y as f64,
            z: p.translation.z as f64,
            roll: roll as f64,
            pitch: pitch as f64,
            yaw: yaw as f64,
        };
        set_header(out, scan, Self::stamp(out, start), self.frame_id, pose);
        out.header_mut().layout = CloudLayout {
            width: self.sim.lidar.width() as u32,
            height: self.sim.lidar.beams.beams() as u32,
            sweep_ns: (self.sim.scenario.lidar.sweep_s() * 1e9) as u64,
        };
        let result = out.send_cloud(SCAN, &points);
        self.worker.recycle(points);
        self.next_scan = scan + 1;
        result
    }
}

fn set_header(out: &mut Outputs<'_>, seq: u64, stamp_ns: u64, frame_id: FrameId, pose: Pose) {
    let h = out.header_mut();
    h.seq = seq;
    h.stamp_ns = stamp_ns;
    h.frame_id = frame_id;
    h.pose = pose;
    h.layout = CloudLayout::default();
    // A new message: not the trace of the estimate that released it (lockstep).
    h.trace = pylonloc_common::msg::Trace::default();
}

fn main() -> ExitCode {
    run_main::<SimStage>("sim")
}
