//! What the simulated sensors report, one message at a time in the order of their
//! stamps: the flight controller's 100 Hz odometry with the true state of the same
//! instant, the GPS fixes at their rate (a fix before the odometry of the same
//! instant), and the LiDAR scans. One order for every run is what makes a lockstep
//! flight (and its replay) repeat bit for bit: fuse handles the samples in that
//! order whatever its wake-ups. The `sim` stage only stamps and publishes them.

use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

use super::render_ahead::ScanWorker;
use super::simulation::Simulation;
use crate::msg::{CloudLayout, GroundTruth, Odometry, OdometrySource, PointXYZI, Pose};

/// The flight controller's period.
pub const FCU_PERIOD: Duration = Duration::from_millis(10);

/// A source that fell behind catches up on 0.1 s of flight-controller samples at most.
const CATCH_UP_SAMPLES: usize = 10;

/// A sensor sample, `seq` of its own stream, stamped `offset_ns` after the flight's
/// start.
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub seq: u64,
    pub offset_ns: u64,
    pub reading: Reading,
}

#[derive(Debug, Clone, Copy)]
pub enum Reading {
    Gps(Odometry),
    /// Odometry as the flight controller reports it, and the true state then.
    Fcu {
        odometry: Odometry,
        truth: GroundTruth,
    },
}

/// A scan as the LiDAR delivers it, stamped `offset_ns` after the flight's start.
pub struct Scan {
    pub seq: u64,
    pub offset_ns: u64,
    /// The sensor pose the flight controller reported at the scan's start.
    pub pose: Pose,
    pub layout: CloudLayout,
    /// Organised, `layout.height` rows of `layout.width`; hand it back by
    /// [`Feed::recycle`] once it is published.
    pub points: Vec<PointXYZI>,
}

/// The flight's sensor streams and how far each has been reported.
pub struct Feed {
    sim: Arc<Simulation>,
    worker: ScanWorker,
    render_ahead: bool,
    next_fcu: usize,
    next_gps: usize,
    next_scan: u64,
}

fn offset_ns(time_s: f64) -> u64 {
    (time_s * 1e9).round() as u64
}

fn fcu_time(i: usize) -> f64 {
    i as f64 * FCU_PERIOD.as_secs_f64()
}

impl Feed {
    /// `render_ahead`: render scan k+1 on a thread of its own once scan k is taken;
    /// else each scan is rendered when it is taken.
    pub fn new(sim: Arc<Simulation>, render_ahead: bool) -> Self {
        Self {
            worker: ScanWorker::start(sim.clone()),
            sim,
            render_ahead,
            next_fcu: 0,
            next_gps: 0,
            next_scan: 0,
        }
    }

    /// The flight of scenario file `path` with `key.path=value` overrides, said in
    /// the log (and why the repository's stand-in flies, if it does).
    pub fn open(path: &Path, overrides: &[String], render_ahead: bool) -> Result<Self, String> {
        let sim = super::load_with_overrides(path, overrides)?;
        if let Some(why) = &sim.default_reason {
            tracing::warn!("scenario {}: {why}", path.display());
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
        Ok(Self::new(Arc::new(sim), render_ahead))
    }

    /// Real time, at flight-controller tick `tick` of the pipeline clock: the flight
    /// time whose samples are due, `None` once the flight is over. Flight time
    /// follows the pipeline clock, so a restarted simulator resumes the same flight
    /// at the same moment; a source that fell behind (a scan copy delayed a tick)
    /// catches up on the recent samples only, and one `restarted` in mid-flight
    /// resumes at the scan due: the scans of the downtime are gone, as a sensor's
    /// would be, and computing them now would only delay the live one. (A first
    /// start that is late catches up: the flight has every scan.)
    pub fn realtime_tick(&mut self, tick: u64, restarted: bool) -> Option<f64> {
        let t = fcu_time(tick as usize);
        if t > self.sim.duration_s() {
            return None;
        }
        self.skip_fcu_before((tick as usize).saturating_sub(CATCH_UP_SAMPLES));
        let due = self.scan_due_at(t);
        if self.next_scan == 0 && due > 1 && restarted {
            tracing::warn!("resuming the flight at scan {due} ({t:.1} s)");
            self.resume_at(due);
        }
        Some(t)
    }

    /// Real time: the next scan has started by flight time `t`. Every scan comes in
    /// order, each once it is due: a late one is late, not lost.
    pub fn scan_is_due(&self, t: f64) -> bool {
        self.next_scan <= self.scan_due_at(t)
    }

    pub fn sim(&self) -> &Simulation {
        &self.sim
    }

    /// The scan [`Self::take_scan`] gives next.
    pub fn next_scan(&self) -> u64 {
        self.next_scan
    }

    /// Every scan of the flight has been taken.
    pub fn scans_over(&self) -> bool {
        self.next_scan >= self.sim.scans()
    }

    /// The last scan whose start is at or before flight time `t`.
    pub fn scan_due_at(&self, t: f64) -> u64 {
        (t * self.sim.scenario.lidar.rate_hz).floor() as u64
    }

    /// Just before the next scan's period ends: the samples up to there belong to it.
    pub fn next_period_end(&self) -> f64 {
        self.sim.scan_time(self.next_scan + 1) - 1e-6
    }

    /// The next sample stamped at or before flight time `t`, if any is left.
    pub fn next_sample(&mut self, t: f64) -> Option<Sample> {
        let upto =
            ((t / FCU_PERIOD.as_secs_f64()).floor() as usize).min(self.sim.fcu_samples() - 1);
        let gps_rate = self.sim.scenario.gps.rate_hz;
        let gps_upto = ((t * gps_rate).floor() as usize).min(self.sim.gps_fixes() - 1);
        loop {
            let fcu = (self.next_fcu <= upto).then(|| offset_ns(fcu_time(self.next_fcu)));
            let gps =
                (self.next_gps <= gps_upto).then(|| offset_ns(self.next_gps as f64 / gps_rate));
            match (gps, fcu) {
                (Some(g), f) if f.is_none_or(|f| g <= f) => {
                    if let Some(sample) = self.gps_sample(g) {
                        return Some(sample);
                    }
                }
                (_, Some(f)) => return Some(self.fcu_sample(f)),
                _ => return None,
            }
        }
    }

    /// GPS fix `next_gps`; `None` in a scheduled outage (the fix is skipped).
    fn gps_sample(&mut self, offset_ns: u64) -> Option<Sample> {
        let j = self.next_gps;
        self.next_gps += 1;
        let (p, e) = self.sim.gps(j)?;
        let vertical = e.claimed_sigma_m * self.sim.scenario.gps.vertical_factor;
        Some(Sample {
            seq: j as u64,
            offset_ns,
            reading: Reading::Gps(Odometry::gps_position(
                [p.x, p.y, p.z],
                e.claimed_sigma_m,
                vertical,
            )),
        })
    }

    fn fcu_sample(&mut self, offset_ns: u64) -> Sample {
        let i = self.next_fcu;
        self.next_fcu += 1;
        let f = self.sim.fcu_reported(i).expect("below fcu_samples");
        let truth = self.sim.truth(fcu_time(i));
        let odometry = Odometry {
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
        };
        let truth = GroundTruth {
            x: truth.position.x,
            y: truth.position.y,
            z: truth.position.z,
            vx: truth.velocity.x,
            vy: truth.velocity.y,
            vz: truth.velocity.z,
            roll: truth.roll,
            pitch: truth.pitch,
            yaw: truth.yaw,
        };
        Sample {
            seq: i as u64,
            offset_ns,
            reading: Reading::Fcu { odometry, truth },
        }
    }

    /// Flight-controller samples before `index` are not reported any more (a source
    /// that fell behind catches up on recent samples only).
    pub fn skip_fcu_before(&mut self, index: usize) {
        self.next_fcu = self.next_fcu.max(index);
    }

    /// The next scan, or `None` when the flight has none left or the LiDAR does not
    /// deliver it (a scheduled outage); either way the feed moves on.
    pub fn take_scan(&mut self) -> Option<Scan> {
        let scan = self.next_scan;
        if scan >= self.sim.scans() {
            return None;
        }
        self.next_scan = scan + 1;
        if !self.sim.scan_delivered(scan) {
            return None;
        }
        let points = self.worker.take(scan);
        if self.render_ahead {
            self.worker.request(scan + 1);
        }
        let start = self.sim.scan_time(scan);
        let p = self.sim.reported_sensor_pose(start);
        let (roll, pitch, yaw) = p.rotation.euler_angles();
        Some(Scan {
            seq: scan,
            offset_ns: offset_ns(start),
            pose: Pose {
                x: p.translation.x as f64,
                y: p.translation.y as f64,
                z: p.translation.z as f64,
                roll: roll as f64,
                pitch: pitch as f64,
                yaw: yaw as f64,
            },
            layout: CloudLayout {
                width: self.sim.lidar.width() as u32,
                height: self.sim.lidar.beams.beams() as u32,
                sweep_ns: (self.sim.scenario.lidar.sweep_s() * 1e9) as u64,
            },
            points,
        })
    }

    /// Gives a published scan's buffer back for the next one.
    pub fn recycle(&mut self, points: Vec<PointXYZI>) {
        self.worker.recycle(points);
    }

    /// Continues the flight at scan `scan`: the scans before it are gone, as a
    /// sensor's would be after a restart.
    pub fn resume_at(&mut self, scan: u64) {
        self.next_scan = scan;
    }

    /// Continues the flight at the scan after `answered`, with the samples of its
    /// period (lockstep, after a restart of this source); the scan resumed at.
    pub fn resume_after(&mut self, answered: u64) -> u64 {
        let scan = (answered + 1).min(self.sim.scans());
        let t = self.sim.scan_time(scan);
        self.next_scan = scan;
        self.skip_fcu_before((t / FCU_PERIOD.as_secs_f64()).floor() as usize);
        self.next_gps = self
            .next_gps
            .max((t * self.sim.scenario.gps.rate_hz).floor() as usize);
        scan
    }
}
