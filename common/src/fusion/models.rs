//! The two filters of the method, as models for [`Kalman`]: horizontal position
//! with velocity and a GPS bias (so that the correction learned near a tower
//! outlives the tower), and heading with its rate and a compass bias.

use std::f64::consts::PI;

use crate::angle::wrap;

use faer::Mat;

use super::kalman::{chi2_gate, Kalman, Update};

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct FusionParams {
    /// White acceleration driving the velocity, m/s².
    pub accel_sigma: f64,
    /// GPS bias as a Gauss-Markov process: stationary sigma (m) and time constant (s).
    pub gps_bias_sigma_m: f64,
    pub gps_bias_tau_s: f64,
    /// Receivers claim too much: their reported sigma times this, and at least the floor.
    pub gps_sigma_scale: f64,
    pub gps_sigma_floor_m: f64,
    /// Flight-controller velocity noise, m/s.
    pub velocity_sigma_mps: f64,
    /// Tower-fix position covariance times this: ICP's own covariance only sees the
    /// point residuals, not the model's mismatch, whose error persists from scan to
    /// scan (launch.toml calibrates it against the flight's NEES).
    pub fix_cov_scale: f64,
    /// Tower-fix heading variance times this (overconfident by another factor).
    pub fix_heading_var_scale: f64,
    /// A fix's position is its range and bearing from the tower at the fused
    /// heading (`fix.rs`); false takes it at the fix's own heading, as ICP gave
    /// it, to see what that buys.
    pub fix_at_fused_heading: bool,
    /// The fused heading's sigma is taken as at least this when a fix is turned to
    /// it, deg: the heading can be off by more than its variance says, and the
    /// same error would then be turned into every fix (scenarios/heading_hold.toml:
    /// its fits' headings average -0.7 deg, and the fused heading follows them, 0.9
    /// deg off on average at its fixes; with 0 its ATE is 18 % worse than with
    /// fixes taken as given, with 1 6 % better).
    pub fused_heading_floor_deg: f64,
    /// White angular acceleration driving the heading rate, rad/s².
    pub yaw_accel_sigma: f64,
    /// Noise of the gyro's turn rate, deg/s. Between tower fixes the gyro, which
    /// no magnetic field disturbs, holds the heading, and a change of the compass
    /// that the gyro did not see goes into the compass bias.
    pub gyro_sigma_dps: f64,
    /// Compass bias (EMI, lag) as a Gauss-Markov process, rad and s.
    pub compass_bias_sigma: f64,
    pub compass_bias_tau_s: f64,
    /// Compass white noise floor, rad.
    pub compass_sigma_floor: f64,
    /// Chi-square gate on every update (a quantile; 0 disables gating).
    pub gate_sigma: f64,
    /// A compass reading further than this from the filter's heading plus bias is a
    /// jump (a flipped or disturbed magnetometer) and is rejected, deg; 0: never.
    pub compass_jump_deg: f64,
    /// After this long of rejections in a row, a GPS or compass offset that persists
    /// is taken as real: the bias is re-initialised from it (counted), s.
    pub reacquire_s: f64,
}

impl Default for FusionParams {
    fn default() -> Self {
        Self {
            accel_sigma: 1.5,
            gps_bias_sigma_m: 2.5,
            gps_bias_tau_s: 120.0,
            gps_sigma_scale: 1.5,
            gps_sigma_floor_m: 0.3,
            velocity_sigma_mps: 0.1,
            fix_cov_scale: 1.0,
            fix_heading_var_scale: 1.0,
            fix_at_fused_heading: true,
            fused_heading_floor_deg: 1.0,
            yaw_accel_sigma: 2.0,
            gyro_sigma_dps: 0.5,
            compass_bias_sigma: 25f64.to_radians(),
            compass_bias_tau_s: 20.0,
            compass_sigma_floor: 2f64.to_radians(),
            gate_sigma: 1.0,
            compass_jump_deg: 30.0,
            reacquire_s: 5.0,
        }
    }
}

fn mat(rows: usize, cols: usize, v: &[f64]) -> Mat<f64> {
    Mat::from_fn(rows, cols, |r, c| v[r * cols + c])
}

/// State (x, y, vx, vy, bx, by): GPS reads position plus bias.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionFilter {
    pub kf: Kalman,
    /// Since when GPS has been rejected without a break (s), if it is.
    gps_rejected_since: Option<f64>,
    /// GPS offsets taken as real after `reacquire_s` of rejections.
    pub gps_reacquired: u32,
}

impl PositionFilter {
    pub fn new(x: f64, y: f64, p: &FusionParams) -> Self {
        let b2 = p.gps_bias_sigma_m.powi(2);
        Self {
            kf: Kalman::new(
                &[x, y, 0.0, 0.0, 0.0, 0.0],
                &[b2 + 1.0, b2 + 1.0, 4.0, 4.0, b2, b2],
            ),
            gps_rejected_since: None,
            gps_reacquired: 0,
        }
    }

    pub fn predict(&mut self, dt: f64, p: &FusionParams) {
        if dt <= 0.0 {
            return;
        }
        let a = (-dt / p.gps_bias_tau_s).exp();
        let f = mat(
            6,
            6,
            &[
                1.0, 0.0, dt, 0.0, 0.0, 0.0, //
                0.0, 1.0, 0.0, dt, 0.0, 0.0, //
                0.0, 0.0, 1.0, 0.0, 0.0, 0.0, //
                0.0, 0.0, 0.0, 1.0, 0.0, 0.0, //
                0.0, 0.0, 0.0, 0.0, a, 0.0, //
                0.0, 0.0, 0.0, 0.0, 0.0, a,
            ],
        );
        let qa = p.accel_sigma.powi(2);
        let (q11, q12, q22) = (qa * dt.powi(3) / 3.0, qa * dt.powi(2) / 2.0, qa * dt);
        let qb = p.gps_bias_sigma_m.powi(2) * (1.0 - a * a);
        let q = mat(
            6,
            6,
            &[
                q11, 0.0, q12, 0.0, 0.0, 0.0, //
                0.0, q11, 0.0, q12, 0.0, 0.0, //
                q12, 0.0, q22, 0.0, 0.0, 0.0, //
                0.0, q12, 0.0, q22, 0.0, 0.0, //
                0.0, 0.0, 0.0, 0.0, qb, 0.0, //
                0.0, 0.0, 0.0, 0.0, 0.0, qb,
            ],
        );
        self.kf.predict(&f, &q);
    }

    fn gate(p: &FusionParams, dof: usize) -> f64 {
        if p.gate_sigma <= 0.0 {
            f64::INFINITY
        } else {
            chi2_gate(dof)
        }
    }

    /// A GPS fix at time `t` (s). A jump is gated; one that persists for
    /// `reacquire_s` is a new bias (a receiver that re-converged elsewhere), and
    /// the bias is re-initialised from it rather than rejecting GPS for good.
    pub fn gps(&mut self, t: f64, x: f64, y: f64, sigma: f64, p: &FusionParams) -> Update {
        let s = (sigma * p.gps_sigma_scale).max(p.gps_sigma_floor_m);
        let h = mat(
            2,
            6,
            &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        );
        let r = mat(2, 2, &[s * s, 0.0, 0.0, s * s]);
        let u = self.kf.update(&h, &[x, y], &r, Self::gate(p, 2), |_, v| v);
        if !matches!(u, Update::Gated { .. }) {
            self.gps_rejected_since = None;
            return u;
        }
        let since = *self.gps_rejected_since.get_or_insert(t);
        if p.reacquire_s <= 0.0 || t - since < p.reacquire_s {
            return u;
        }
        self.gps_rejected_since = None;
        self.gps_reacquired += 1;
        let b2 = p.gps_bias_sigma_m.powi(2);
        for (i, z) in [(4, x - self.kf.state(0)), (5, y - self.kf.state(1))] {
            self.kf.x[(i, 0)] = z;
            for j in 0..self.kf.dim() {
                self.kf.p[(i, j)] = 0.0;
                self.kf.p[(j, i)] = 0.0;
            }
            self.kf.p[(i, i)] = b2 + s * s;
        }
        self.kf.update(&h, &[x, y], &r, f64::INFINITY, |_, v| v)
    }

    pub fn velocity(&mut self, vx: f64, vy: f64, p: &FusionParams) -> Update {
        let s2 = p.velocity_sigma_mps.powi(2);
        let h = mat(
            2,
            6,
            &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        );
        let r = mat(2, 2, &[s2, 0.0, 0.0, s2]);
        // Velocity is never gated: the flight controller's own estimate is smooth.
        self.kf.update(&h, &[vx, vy], &r, f64::INFINITY, |_, v| v)
    }

    /// A tower fix: the position itself, with its 2x2 covariance (row-major, as
    /// the filter takes it: `fix.rs` scales ICP's by `fix_cov_scale`).
    pub fn fix(&mut self, x: f64, y: f64, cov: [f64; 4], p: &FusionParams) -> Update {
        let h = mat(
            2,
            6,
            &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        );
        let r = mat(2, 2, &cov);
        self.kf.update(&h, &[x, y], &r, Self::gate(p, 2), |_, v| v)
    }
}

/// A gyro silent for longer than this no longer drives the heading, s.
const GYRO_TIMEOUT_S: f64 = 0.5;

/// State (heading, rate, compass bias). With a gyro the rate is its reading (an
/// input, as in an autopilot's attitude estimator); without one, a random walk.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadingFilter {
    pub kf: Kalman,
    /// Time since the last gyro reading, s (infinite: none yet).
    since_gyro: f64,
    /// The compass's jump in force: since when (s) and by how much (rad).
    compass_jump: Option<(f64, f64)>,
    pub compass_rejected: u32,
    /// Compass offsets taken as real after `reacquire_s` of rejections.
    pub compass_reacquired: u32,
}

impl HeadingFilter {
    pub fn new(heading: f64, p: &FusionParams) -> Self {
        let b2 = p.compass_bias_sigma.powi(2);
        let mut kf = Kalman::new(&[heading, 0.0, 0.0], &[b2 + 0.01, 1.0, b2]);
        // One reading of heading plus bias knows their sum, not each: the heading
        // is as uncertain as the bias, the other way. Taken as independent, the
        // next reading of the same sum would seem new evidence and halve both
        // variances, and the gate would then turn away true fixes as far from the
        // compass as its bias may be (heading_hold starts 55 deg off: a sigma of
        // 18 deg instead of 25 kept 7 true fixes out when its first fit failed).
        // The position filter starts without this: its GPS-only baseline, started
        // so, came out 5-34 % worse on the six flights, its fused figures the same.
        kf.p[(0, 2)] = -b2;
        kf.p[(2, 0)] = -b2;
        Self {
            kf,
            since_gyro: f64::INFINITY,
            compass_jump: None,
            compass_rejected: 0,
            compass_reacquired: 0,
        }
    }

    pub fn predict(&mut self, dt: f64, p: &FusionParams) {
        if dt <= 0.0 {
            return;
        }
        let a = (-dt / p.compass_bias_tau_s).exp();
        let f = mat(3, 3, &[1.0, dt, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, a]);
        let qb = p.compass_bias_sigma.powi(2) * (1.0 - a * a);
        self.since_gyro += dt;
        let [qhh, qhr, qrr] = if self.since_gyro <= GYRO_TIMEOUT_S {
            // The rate is the gyro's, white noise integrated over the step.
            [(p.gyro_sigma_dps.to_radians() * dt).powi(2), 0.0, 0.0]
        } else {
            let qa = p.yaw_accel_sigma.powi(2);
            [qa * dt.powi(3) / 3.0, qa * dt.powi(2) / 2.0, qa * dt]
        };
        let q = mat(3, 3, &[qhh, qhr, 0.0, qhr, qrr, 0.0, 0.0, 0.0, qb]);
        self.kf.predict(&f, &q);
        self.kf.x[(0, 0)] = wrap(self.kf.x[(0, 0)]);
    }

    /// A compass heading at time `t` (s), as the flight controller reports it (its
    /// own gyro-integrated heading). Slow disturbances go into the bias. A jump
    /// beyond `compass_jump_deg` (a flipped or disturbed magnetometer) is an offset:
    /// its readings are counted as rejected and used only for how they change, with
    /// the jump taken out, until they come back; one that lasts `reacquire_s` is the
    /// compass's new offset, and the bias takes it.
    pub fn compass(&mut self, t: f64, heading: f64, sigma: f64, p: &FusionParams) -> Update {
        let s = sigma.max(p.compass_sigma_floor);
        let h = mat(1, 3, &[1.0, 0.0, 1.0]);
        let r = mat(1, 1, &[s * s]);
        let limit = p.compass_jump_deg.to_radians();
        let innovation = wrap(heading - self.kf.state(0) - self.kf.state(2));
        let mut z = heading;
        if p.compass_jump_deg > 0.0 {
            match self.compass_jump {
                None if innovation.abs() > limit => {
                    self.compass_jump = Some((t, innovation));
                }
                Some(_) if innovation.abs() <= limit => self.compass_jump = None,
                _ => {}
            }
            if let Some((since, offset)) = self.compass_jump {
                if p.reacquire_s > 0.0 && t - since >= p.reacquire_s {
                    self.compass_jump = None;
                    self.compass_reacquired += 1;
                    self.kf.x[(2, 0)] = wrap(self.kf.state(2) + offset);
                } else {
                    self.compass_rejected += 1;
                    z = wrap(heading - offset);
                }
            }
        }
        let u = self.kf.update(&h, &[z], &r, f64::INFINITY, |_, v| wrap(v));
        self.kf.x[(0, 0)] = wrap(self.kf.x[(0, 0)]);
        u
    }

    /// The gyro's turn rate, rad/s: the rate until the next reading. Taken as an
    /// input, not a measurement: a measurement would leave the rate free to
    /// wander between readings, and the heading with it, so that the compass
    /// would move the heading where only its bias moved.
    pub fn turn_rate(&mut self, rate: f64, p: &FusionParams) {
        self.kf.x[(1, 0)] = rate;
        for j in 0..self.kf.dim() {
            self.kf.p[(1, j)] = 0.0;
            self.kf.p[(j, 1)] = 0.0;
        }
        self.kf.p[(1, 1)] = p.gyro_sigma_dps.to_radians().powi(2);
        self.since_gyro = 0.0;
    }

    /// An ICP heading, ambiguous by multiples of `ambiguity` (resolved towards the
    /// filter's own heading, which knows the compass bias).
    pub fn fix(&mut self, heading: f64, var: f64, ambiguity: f64, p: &FusionParams) -> Update {
        let current = self.kf.state(0);
        let mut z = heading;
        if ambiguity > 0.0 && ambiguity < 2.0 * PI - 1e-9 {
            let k = (wrap(current - heading) / ambiguity).round();
            z = wrap(heading + k * ambiguity);
        }
        let h = mat(1, 3, &[1.0, 0.0, 0.0]);
        let r = mat(1, 1, &[var * p.fix_heading_var_scale]);
        let gate = if p.gate_sigma <= 0.0 {
            f64::INFINITY
        } else {
            chi2_gate(1)
        };
        let u = self.kf.update(&h, &[z], &r, gate, |_, v| wrap(v));
        self.kf.x[(0, 0)] = wrap(self.kf.x[(0, 0)]);
        u
    }
}
