//! What the flight controller reports: attitude with small noise, a magnetometer
//! heading disturbed near the conductors, and its own fused odometry at 100 Hz:
//! smooth, but carrying the GPS bias and the compass error (it fuses both).

use super::noise::Rng;
use super::trajectory::{wrap, FlightState, V3d};

#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct CompassConfig {
    pub white_sigma_deg: f64,
    /// Static offset (calibration residual), deg.
    pub offset_deg: f64,
    /// Heading disturbance right at a conductor, deg; halves at `emi_scale_m`.
    pub emi_peak_deg: f64,
    pub emi_scale_m: f64,
}

impl Default for CompassConfig {
    fn default() -> Self {
        Self {
            white_sigma_deg: 1.0,
            offset_deg: 2.0,
            emi_peak_deg: 40.0,
            emi_scale_m: 8.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct FcuConfig {
    pub rate_hz: f64,
    pub attitude_sigma_deg: f64,
    pub velocity_sigma_mps: f64,
    /// How slowly the autopilot's estimator follows GPS, s.
    pub gps_lag_s: f64,
    pub heading_lag_s: f64,
    /// White noise of the gyro's turn rate, deg/s (the magnetic field does not
    /// reach it: it is what holds a heading through a compass disturbance).
    pub gyro_sigma_dps: f64,
}

impl Default for FcuConfig {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            attitude_sigma_deg: 0.3,
            velocity_sigma_mps: 0.05,
            gps_lag_s: 2.0,
            heading_lag_s: 0.5,
            gyro_sigma_dps: 0.3,
        }
    }
}

impl CompassConfig {
    /// Heading error (rad) at a state, given the nearest conductor's distance and
    /// direction. The disturbance field is perpendicular to the conductor, so the
    /// error depends on the heading relative to the line.
    pub fn disturbance(&self, state: &FlightState, conductor: Option<(f64, f64)>) -> f64 {
        let Some((d, direction)) = conductor else {
            return self.offset_deg.to_radians();
        };
        let closeness = 1.0 / (1.0 + (d / self.emi_scale_m).powi(2));
        let relative = state.yaw - direction;
        (self.offset_deg + self.emi_peak_deg * closeness * (0.6 + 0.4 * (2.0 * relative).sin()))
            .to_radians()
    }
}

/// The flight controller's report at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FcuSample {
    pub position: V3d,
    pub velocity: V3d,
    pub roll: f64,
    pub pitch: f64,
    /// The heading as the compass-fused estimator reports it.
    pub heading: f64,
    /// Raw compass heading (disturbed, noisy).
    pub compass: f64,
    /// The gyro's turn rate, rad/s.
    pub yaw_rate: f64,
}

impl FcuConfig {
    /// FCU samples at k / rate_hz. `gps_error(t)` is the GPS error in force at t,
    /// `compass_error(k)` the disturbance at sample k.
    pub fn samples(
        &self,
        seed: u64,
        compass: &CompassConfig,
        states: &[FlightState],
        gps_error: impl Fn(f64) -> V3d,
        compass_error: impl Fn(usize) -> f64,
    ) -> Vec<FcuSample> {
        let mut rng = Rng::new(seed ^ 0x0FC0_0000);
        // Its own stream: the other readings stay those of a flight without a gyro.
        let mut gyro = Rng::new(seed ^ 0x0FC0_6E70);
        let gyro_sigma = self.gyro_sigma_dps.to_radians();
        let dt = 1.0 / self.rate_hz;
        let a_pos = dt / (self.gps_lag_s + dt);
        let a_hdg = dt / (self.heading_lag_s + dt);
        let mut pos_err = gps_error(0.0);
        let mut hdg_err = compass_error(0);
        let att = self.attitude_sigma_deg.to_radians();
        states
            .iter()
            .enumerate()
            .map(|(k, s)| {
                pos_err += (gps_error(k as f64 * dt) - pos_err) * a_pos;
                let raw = compass_error(k) + compass.white_sigma_deg.to_radians() * rng.normal();
                hdg_err += wrap(raw - hdg_err) * a_hdg;
                FcuSample {
                    // The barometer keeps altitude honest: only the horizontal GPS error leaks in.
                    position: s.position + V3d::new(pos_err.x, pos_err.y, 0.1 * rng.normal()),
                    velocity: s.velocity
                        + V3d::new(rng.normal(), rng.normal(), rng.normal())
                            * self.velocity_sigma_mps,
                    roll: s.roll + att * rng.normal(),
                    pitch: s.pitch + att * rng.normal(),
                    heading: wrap(s.yaw + hdg_err),
                    compass: wrap(s.yaw + raw),
                    yaw_rate: s.yaw_rate + gyro_sigma * gyro.normal(),
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_compass_is_disturbed_by_tens_of_degrees_only_near_a_conductor() {
        let c = CompassConfig::default();
        let s = FlightState {
            position: V3d::zeros(),
            velocity: V3d::zeros(),
            roll: 0.0,
            pitch: 0.0,
            yaw: 0.3,
            yaw_rate: 0.0,
        };
        let at = |d: f64| c.disturbance(&s, Some((d, 0.0))).to_degrees();
        assert!(at(5.0) > 15.0, "{}", at(5.0));
        assert!(at(12.0) > 5.0 && at(12.0) < at(5.0));
        assert!(at(60.0) < 4.0, "{}", at(60.0));
    }
}
