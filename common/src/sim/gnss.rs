//! GPS receiver errors: a slowly wandering bias (first-order Gauss-Markov, time
//! constant of minutes), white noise, and near conductors and tower steel an extra
//! multipath/EMI error that grows as the distance shrinks, with occasional jumps.
//! The accuracy the receiver claims ignores the EMI part, as real receivers do.

use super::noise::Rng;
use super::trajectory::V3d;
use crate::invalid::{Invalid, Rule};

#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct GpsConfig {
    pub rate_hz: f64,
    /// Steady-state sigma of the bias per horizontal axis, m.
    pub bias_sigma_m: f64,
    pub bias_tau_s: f64,
    pub white_sigma_m: f64,
    /// Vertical errors are this much larger than horizontal ones.
    pub vertical_factor: f64,
    /// Sigma of the EMI/multipath error at zero distance, m; it falls to 0 at `emi_range_m`.
    pub emi_peak_m: f64,
    pub emi_range_m: f64,
    pub emi_tau_s: f64,
    /// Jumps per second while inside the EMI range (scaled by closeness).
    pub jump_rate_hz: f64,
    pub jump_m: f64,
    pub jump_duration_s: f64,
    /// Factor on the true (non-EMI) sigma in the reported accuracy: below 1 is optimistic.
    pub claimed_factor: f64,
}

impl Default for GpsConfig {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            bias_sigma_m: 1.5,
            bias_tau_s: 180.0,
            white_sigma_m: 0.3,
            vertical_factor: 1.5,
            emi_peak_m: 4.0,
            emi_range_m: 12.0,
            emi_tau_s: 4.0,
            jump_rate_hz: 0.05,
            jump_m: 8.0,
            jump_duration_s: 2.0,
            claimed_factor: 0.7,
        }
    }
}

/// One fix: the error added to the truth, and what the receiver claims.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsError {
    pub error: V3d,
    /// The bias part alone (what a filter may learn near a tower).
    pub bias: V3d,
    pub claimed_sigma_m: f64,
}

impl GpsConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        let positive = [
            ("rate_hz", self.rate_hz),
            ("bias_tau_s", self.bias_tau_s),
            ("emi_range_m", self.emi_range_m),
            ("emi_tau_s", self.emi_tau_s),
        ];
        for (name, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return Err(Invalid::new(name, v, Rule::Positive));
            }
        }
        Ok(())
    }

    /// Errors for fixes at k / rate_hz, k = 0..n; `emi_distance(k)` is the distance
    /// of fix k's true position to the nearest conductor or tower.
    pub fn errors(
        &self,
        seed: u64,
        n: usize,
        emi_distance: impl Fn(usize) -> f64,
    ) -> Vec<GpsError> {
        let mut rng = Rng::new(seed ^ 0x6750_5300);
        let dt = 1.0 / self.rate_hz;
        let phi = (-dt / self.bias_tau_s).exp();
        let q = self.bias_sigma_m * (1.0 - phi * phi).sqrt();
        let phi_emi = (-dt / self.emi_tau_s).exp();
        let q_emi = (1.0 - phi_emi * phi_emi).sqrt();
        let vf = self.vertical_factor;
        // Start in the steady state: a receiver that has been on for a while.
        let mut bias = V3d::new(rng.normal(), rng.normal(), vf * rng.normal()) * self.bias_sigma_m;
        let mut emi = V3d::zeros();
        let mut jump = V3d::zeros();
        let mut jump_left = 0.0f64;
        let mut out = Vec::with_capacity(n);
        for k in 0..n {
            bias = bias * phi + V3d::new(rng.normal(), rng.normal(), vf * rng.normal()) * q;
            emi = emi * phi_emi + V3d::new(rng.normal(), rng.normal(), vf * rng.normal()) * q_emi;
            let closeness = (1.0 - emi_distance(k) / self.emi_range_m).max(0.0);
            let emi_sigma = self.emi_peak_m * closeness * closeness;
            if jump_left > 0.0 {
                jump_left -= dt;
                if jump_left <= 0.0 {
                    jump = V3d::zeros();
                }
            } else if rng.uniform() < self.jump_rate_hz * dt * closeness {
                let a = rng.uniform() * core::f64::consts::TAU;
                jump = V3d::new(a.cos(), a.sin(), 0.0) * self.jump_m * (0.5 + rng.uniform());
                jump_left = self.jump_duration_s;
            }
            let white =
                V3d::new(rng.normal(), rng.normal(), vf * rng.normal()) * self.white_sigma_m;
            let true_sigma = (self.bias_sigma_m.powi(2) + self.white_sigma_m.powi(2)).sqrt();
            out.push(GpsError {
                error: bias + white + emi * emi_sigma + jump,
                bias,
                claimed_sigma_m: true_sigma * self.claimed_factor,
            });
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn autocorrelation(x: &[f64], lag: usize) -> f64 {
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
        x.windows(lag + 1)
            .map(|w| (w[0] - mean) * (w[lag] - mean))
            .sum::<f64>()
            / var
    }

    #[test]
    fn the_bias_decorrelates_over_its_time_constant_and_has_its_sigma() {
        let cfg = GpsConfig {
            bias_tau_s: 20.0,
            emi_peak_m: 0.0,
            jump_rate_hz: 0.0,
            ..Default::default()
        };
        // 20,000 time constants at 10 Hz.
        let errs = cfg.errors(1, 4_000_000, |_| 100.0);
        let bx: Vec<f64> = errs.iter().map(|e| e.bias.x).collect();
        let lag = (cfg.bias_tau_s * cfg.rate_hz) as usize;
        let r = autocorrelation(&bx, lag);
        assert!(
            (r - (-1.0f64).exp()).abs() < 0.03,
            "autocorrelation at tau {r}"
        );
        let sigma = (bx.iter().map(|v| v * v).sum::<f64>() / bx.len() as f64).sqrt();
        assert!((sigma - 1.5).abs() < 0.08, "{sigma}");
    }

    #[test]
    fn the_emi_error_grows_as_the_distance_shrinks() {
        let cfg = GpsConfig {
            bias_sigma_m: 0.0,
            white_sigma_m: 0.0,
            jump_rate_hz: 0.0,
            ..Default::default()
        };
        let rms = |d: f64| {
            let e = cfg.errors(2, 200_000, |_| d);
            (e.iter().map(|e| e.error.xy().norm_squared()).sum::<f64>() / e.len() as f64 / 2.0)
                .sqrt()
        };
        let (near, mid, far) = (rms(2.0), rms(6.0), rms(15.0));
        assert!(near > mid && mid > far, "{near} {mid} {far}");
        let expect = |d: f64| cfg.emi_peak_m * (1.0 - d / cfg.emi_range_m).powi(2);
        assert!(
            (near - expect(2.0)).abs() < 0.1 * expect(2.0),
            "{near} vs {}",
            expect(2.0)
        );
        assert_eq!(far, 0.0);
    }

    #[test]
    fn jumps_happen_only_near_the_lines() {
        let cfg = GpsConfig {
            bias_sigma_m: 0.0,
            white_sigma_m: 0.0,
            emi_peak_m: 0.0,
            ..Default::default()
        };
        let near = cfg.errors(3, 100_000, |_| 1.0);
        let far = cfg.errors(3, 100_000, |_| 50.0);
        assert!(near.iter().filter(|e| e.error.norm() > 3.0).count() > 1000);
        assert!(far.iter().all(|e| e.error.norm() == 0.0));
    }
}
