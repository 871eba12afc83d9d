//! Where the UAV is: the flight paths of the evaluation, sampled at 100 Hz and
//! interpolated. Attitude follows from the motion (coordinated flight).

pub use crate::angle::wrap;
use std::path::Path;

use nalgebra::{UnitQuaternion, Vector3};

pub type V3d = Vector3<f64>;

pub const SAMPLE_HZ: f64 = 100.0;
const G: f64 = 9.81;

/// The true state of the UAV body at one instant (world frame ENU, yaw from east).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightState {
    pub position: V3d,
    pub velocity: V3d,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    /// Turn rate about the vertical, rad/s.
    pub yaw_rate: f64,
}

/// One leg of an orbit: radius and height, flown for `duration_s`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct OrbitLeg {
    pub radius_m: f64,
    pub height_m: f64,
    pub duration_s: f64,
}

#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TrajectorySpec {
    /// Circles around a tower at several distances and heights, always looking at
    /// it, with fast yaw swings as in the original evaluation.
    Orbit {
        tower: u32,
        speed_mps: f64,
        legs: Vec<OrbitLeg>,
        #[serde(default = "default_transition")]
        transition_s: f64,
        #[serde(default)]
        yaw_swing_deg: f64,
        #[serde(default = "default_swing_period")]
        yaw_swing_period_s: f64,
        #[serde(default = "default_yaw_rate")]
        yaw_rate_max_dps: f64,
    },
    /// Along the line of towers at a lateral offset, heading along the line.
    Corridor {
        offset_m: f64,
        height_m: f64,
        speed_mps: f64,
        #[serde(default)]
        overshoot_m: f64,
    },
    /// A real recorded drone motion (TUM file: t x y z qx qy qz qw), placed with its
    /// start at (x, y, z) and rotated by `yaw_deg`.
    Recorded {
        file: String,
        x: f64,
        y: f64,
        z: f64,
        #[serde(default)]
        yaw_deg: f64,
        #[serde(default)]
        max_duration_s: f64,
    },
}

fn default_transition() -> f64 {
    6.0
}
fn default_swing_period() -> f64 {
    10.0
}
fn default_yaw_rate() -> f64 {
    90.0
}

/// A flight sampled at 100 Hz: positions and yaw; velocity and attitude derived.
#[derive(Debug, Clone)]
pub struct Trajectory {
    positions: Vec<V3d>,
    yaws: Vec<f64>,
}

impl Trajectory {
    pub fn from_samples(positions: Vec<V3d>, yaws: Vec<f64>) -> Self {
        assert!(positions.len() >= 2 && positions.len() == yaws.len());
        Self {
            positions,
            yaws: unwrap_angles(&yaws),
        }
    }

    pub fn duration_s(&self) -> f64 {
        (self.positions.len() - 1) as f64 / SAMPLE_HZ
    }

    /// Circle legs around `center` (xy of the tower, z of its base).
    pub fn orbit(
        center: V3d,
        speed: f64,
        legs: &[OrbitLeg],
        transition_s: f64,
        swing_deg: f64,
        swing_period_s: f64,
        yaw_rate_dps: f64,
    ) -> Self {
        let total: f64 = legs.iter().map(|l| l.duration_s).sum();
        let n = (total * SAMPLE_HZ).ceil() as usize + 1;
        let dt = 1.0 / SAMPLE_HZ;
        let (mut angle, mut yaw_offset) = (0.0f64, 0.0f64);
        let mut positions = Vec::with_capacity(n);
        let mut yaws = Vec::with_capacity(n);
        let max_step = yaw_rate_dps.to_radians() * dt;
        for i in 0..n {
            let t = i as f64 * dt;
            let (radius, height) = leg_at(legs, t, transition_s);
            let p = center + V3d::new(radius * angle.cos(), radius * angle.sin(), height);
            angle += speed / radius.max(1.0) * dt;
            // Swing the heading by +-swing every half period, rate-limited like an autopilot.
            let target = if swing_deg > 0.0 {
                let phase = (t / (swing_period_s / 2.0)).floor() as i64;
                if phase % 2 == 0 {
                    swing_deg.to_radians()
                } else {
                    -swing_deg.to_radians()
                }
            } else {
                0.0
            };
            yaw_offset += (target - yaw_offset).clamp(-max_step, max_step);
            let to_tower = (center.y - p.y).atan2(center.x - p.x);
            positions.push(p);
            yaws.push(to_tower + yaw_offset);
        }
        Self::from_samples(positions, yaws)
    }

    /// Along the polyline through `towers` (their xy), offset to the left by `offset`.
    pub fn corridor(towers: &[V3d], offset: f64, height: f64, speed: f64, overshoot: f64) -> Self {
        let mut way: Vec<V3d> = Vec::new();
        for w in towers.windows(2) {
            let d = (w[1] - w[0]).xy().normalize();
            let left = V3d::new(-d.y, d.x, 0.0) * offset;
            let z = V3d::new(0.0, 0.0, height);
            if way.is_empty() {
                way.push(w[0] - V3d::new(d.x, d.y, 0.0) * overshoot + left + z);
            }
            way.push(w[1] + left + z);
        }
        if let (Some(last), Some(prev)) = (way.last().copied(), way.iter().rev().nth(1).copied()) {
            let d = (last - prev).normalize();
            *way.last_mut().expect("non-empty") = last + d * overshoot;
        }
        let mut positions = Vec::new();
        let mut yaws = Vec::new();
        let step = speed / SAMPLE_HZ;
        for w in way.windows(2) {
            let d = w[1] - w[0];
            let steps = (d.norm() / step).ceil().max(1.0) as usize;
            for k in 0..steps {
                positions.push(w[0] + d * (k as f64 / steps as f64));
                yaws.push(d.y.atan2(d.x));
            }
        }
        if let Some(&last) = way.last() {
            positions.push(last);
            yaws.push(*yaws.last().unwrap_or(&0.0));
        }
        Self::from_samples(positions, yaws)
    }

    /// A recorded TUM trajectory, resampled to 100 Hz and placed at `start`.
    pub fn recorded(
        path: &Path,
        start: V3d,
        yaw: f64,
        max_duration_s: f64,
    ) -> Result<Self, String> {
        let rows = crate::eval::tum::read(path).map_err(|e| e.to_string())?;
        if rows.len() < 2 {
            return Err(format!("{}: fewer than two poses", path.display()));
        }
        let (t0, p0) = (rows[0].t, V3d::from(rows[0].p));
        let rot = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
        let place = |r: &crate::eval::tum::Stamped| {
            (
                r.t - t0,
                start + rot * (V3d::from(r.p) - p0),
                r.rpy[2] + yaw,
            )
        };
        let placed: Vec<(f64, V3d, f64)> = rows.iter().map(place).collect();
        let mut end = placed.last().map_or(0.0, |p| p.0);
        if max_duration_s > 0.0 {
            end = end.min(max_duration_s);
        }
        let yaws_raw: Vec<f64> = unwrap_angles(&placed.iter().map(|p| p.2).collect::<Vec<_>>());
        let n = (end * SAMPLE_HZ).floor() as usize + 1;
        let (mut positions, mut yaws) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let mut j = 0;
        for i in 0..n {
            let t = i as f64 / SAMPLE_HZ;
            while j + 2 < placed.len() && placed[j + 1].0 < t {
                j += 1;
            }
            let (a, b) = (&placed[j], &placed[j + 1]);
            let s = ((t - a.0) / (b.0 - a.0).max(1e-9)).clamp(0.0, 1.0);
            positions.push(a.1 + (b.1 - a.1) * s);
            yaws.push(yaws_raw[j] + (yaws_raw[j + 1] - yaws_raw[j]) * s);
        }
        if positions.len() < 2 {
            return Err(format!("{}: shorter than one sample", path.display()));
        }
        Ok(Self::from_samples(positions, yaws))
    }

    /// The true state at time `t` (clamped to the flight).
    pub fn state(&self, t: f64) -> FlightState {
        let position = self.lerp(&self.positions, t);
        let h = 1.0 / SAMPLE_HZ;
        // The differences are taken inside the flight: a stencil clamped at an end
        // sees the UAV stop dead there, an acceleration of v/2h that tilted the
        // first scan's attitude by 86 deg. The flight starts and ends in motion.
        let end = self.duration_s();
        let inside = |t: f64, reach: f64| t.clamp(reach, (end - reach).max(reach));
        let p = |t: f64| self.lerp(&self.positions, t);
        let tv = inside(t, h);
        let velocity = (p(tv + h) - p(tv - h)) / (2.0 * h);
        let ta = inside(t, 2.0 * h);
        let v_next = (p(ta + 2.0 * h) - p(ta)) / (2.0 * h);
        let v_prev = (p(ta) - p(ta - 2.0 * h)) / (2.0 * h);
        let acc = (v_next - v_prev) / (2.0 * h);
        let yaw = self.lerp_scalar(t);
        let yaw_rate = (self.lerp_scalar(tv + h) - self.lerp_scalar(tv - h)) / (2.0 * h);
        // Coordinated flight: the thrust vector tilts into the acceleration.
        let (s, c) = yaw.sin_cos();
        let forward = acc.x * c + acc.y * s;
        let left = -acc.x * s + acc.y * c;
        FlightState {
            position,
            velocity,
            roll: (-left / G).atan(),
            pitch: (forward / G).atan(),
            yaw: wrap(yaw),
            yaw_rate,
        }
    }

    fn lerp(&self, v: &[V3d], t: f64) -> V3d {
        let (i, s) = self.index(t);
        v[i] + (v[i + 1] - v[i]) * s
    }

    fn lerp_scalar(&self, t: f64) -> f64 {
        let (i, s) = self.index(t);
        self.yaws[i] + (self.yaws[i + 1] - self.yaws[i]) * s
    }

    fn index(&self, t: f64) -> (usize, f64) {
        let x = (t * SAMPLE_HZ).clamp(0.0, (self.positions.len() - 1) as f64);
        let i = (x.floor() as usize).min(self.positions.len() - 2);
        (i, x - i as f64)
    }
}

fn leg_at(legs: &[OrbitLeg], t: f64, transition: f64) -> (f64, f64) {
    let mut start = 0.0;
    for (i, leg) in legs.iter().enumerate() {
        let end = start + leg.duration_s;
        if t < end || i + 1 == legs.len() {
            // Blend from the previous leg during the first `transition` seconds.
            if i > 0 && t - start < transition {
                let prev = &legs[i - 1];
                let s = ((t - start) / transition).clamp(0.0, 1.0);
                let s = s * s * (3.0 - 2.0 * s);
                return (
                    prev.radius_m + (leg.radius_m - prev.radius_m) * s,
                    prev.height_m + (leg.height_m - prev.height_m) * s,
                );
            }
            return (leg.radius_m, leg.height_m);
        }
        start = end;
    }
    (10.0, 10.0)
}

fn unwrap_angles(a: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(a.len());
    let mut prev = 0.0;
    for (i, &x) in a.iter().enumerate() {
        let v = if i == 0 { x } else { prev + wrap(x - prev) };
        out.push(v);
        prev = v;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_orbit_keeps_its_radius_and_looks_at_the_tower() {
        let legs = [
            OrbitLeg {
                radius_m: 10.0,
                height_m: 12.0,
                duration_s: 30.0,
            },
            OrbitLeg {
                radius_m: 25.0,
                height_m: 20.0,
                duration_s: 30.0,
            },
        ];
        let tr = Trajectory::orbit(V3d::new(5.0, -3.0, 0.0), 2.0, &legs, 6.0, 0.0, 10.0, 90.0);
        assert!((tr.duration_s() - 60.0).abs() < 0.02);
        for (t, r, h) in [(10.0, 10.0, 12.0), (50.0, 25.0, 20.0)] {
            let s = tr.state(t);
            let d = (s.position - V3d::new(5.0, -3.0, 0.0)).xy().norm();
            assert!(
                (d - r).abs() < 1e-6 && (s.position.z - h).abs() < 1e-9,
                "t={t}: {d} {}",
                s.position.z
            );
            let bearing = (-3.0 - s.position.y).atan2(5.0 - s.position.x);
            assert!(wrap(s.yaw - bearing).abs() < 1e-3);
            assert!(
                (s.velocity.norm() - 2.0).abs() < 0.02,
                "{}",
                s.velocity.norm()
            );
            // Centripetal acceleration v^2/r tilts the UAV towards the tower; facing
            // it, that is a pitch forward.
            let tilt = s.roll.hypot(s.pitch);
            assert!(
                (tilt - (4.0 / r / G).atan()).abs() < 0.01,
                "{} {}",
                s.roll,
                s.pitch
            );
            assert!(s.pitch > 0.0);
        }
    }

    #[test]
    fn the_attitude_at_either_end_of_a_flight_is_the_one_next_to_it() {
        let legs = [OrbitLeg {
            radius_m: 15.0,
            height_m: 12.0,
            duration_s: 20.0,
        }];
        let tr = Trajectory::orbit(V3d::zeros(), 3.0, &legs, 6.0, 0.0, 10.0, 90.0);
        let end = tr.duration_s();
        for (at, near) in [(0.0, 0.05), (end, end - 0.05)] {
            let (a, b) = (tr.state(at), tr.state(near));
            assert!(
                (a.roll - b.roll).abs() < 0.01 && (a.pitch - b.pitch).abs() < 0.01,
                "t={at}: roll {} pitch {} against {} {}",
                a.roll,
                a.pitch,
                b.roll,
                b.pitch
            );
            assert!((a.velocity - b.velocity).norm() < 0.05, "t={at}");
        }
    }

    #[test]
    fn a_corridor_runs_along_the_line_at_its_offset() {
        let towers = [
            V3d::new(0.0, 0.0, 0.0),
            V3d::new(40.0, 0.0, 0.0),
            V3d::new(80.0, 0.0, 0.0),
        ];
        let tr = Trajectory::corridor(&towers, 8.0, 15.0, 4.0, 10.0);
        assert!((tr.duration_s() - 100.0 / 4.0).abs() < 0.1);
        let s = tr.state(10.0);
        assert!((s.position.y - 8.0).abs() < 1e-9 && (s.position.z - 15.0).abs() < 1e-9);
        assert!(s.yaw.abs() < 1e-9);
    }
}
