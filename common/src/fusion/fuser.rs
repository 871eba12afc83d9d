//! The two filters behind one time-ordered history: a measurement that arrives
//! late (a tower fix is up to a scan period behind the flight controller) is
//! applied at its own capture time and everything after it is re-applied.

use std::collections::VecDeque;

use super::fix::FixPose;
use super::kalman::Update;
use super::models::{FusionParams, HeadingFilter, PositionFilter};
use crate::angle::wrap;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Measurement {
    /// GPS position with the receiver's reported horizontal sigma.
    Gps { x: f64, y: f64, sigma: f64 },
    /// Flight-controller velocity (world frame).
    Velocity { vx: f64, vy: f64 },
    /// Compass (flight-controller) heading, and the gyro's turn rate (rad/s; NaN
    /// when the flight controller does not report it).
    Compass {
        heading: f64,
        sigma: f64,
        yaw_rate: f64,
    },
    /// A tower fix: position and heading with their joint covariance, the tower
    /// it was taken from, and the heading's symmetric ambiguity (0: a
    /// position-only fix, its heading unknown).
    Fix { pose: FixPose, ambiguity: f64 },
}

/// Counts over everything applied so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct Counts {
    pub fixes_used: u32,
    pub fixes_rejected: u32,
    pub gps_used: u32,
    pub gps_rejected: u32,
    /// Fixes that arrived after older measurements and were applied in the past.
    pub fixes_late: u32,
    /// Measurements older than the history (dropped).
    pub too_old: u32,
    /// Compass readings rejected as jumps.
    pub compass_rejected: u32,
    /// Persistent GPS and compass offsets taken as real (bias re-initialised).
    pub gps_reacquired: u32,
    pub compass_reacquired: u32,
}

#[derive(Debug, Clone, PartialEq)]
struct Filters {
    t: f64,
    pos: Option<PositionFilter>,
    hdg: Option<HeadingFilter>,
}

#[derive(Debug, Clone)]
struct Entry {
    t: f64,
    m: Measurement,
    before: Filters,
    /// Whether it was applied (true) or gated (false); `None` if not counted.
    accepted: Option<bool>,
}

/// The fused state at one time.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct State {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    pub heading: f64,
    /// Row-major covariance of (x, y).
    pub pos_cov: [f64; 4],
    pub vel_cov: [f64; 4],
    pub heading_var: f64,
    pub bias: [f64; 2],
}

pub struct Fuser {
    params: FusionParams,
    now: Filters,
    history: VecDeque<Entry>,
    history_s: f64,
    pub counts: Counts,
}

impl Fuser {
    pub fn new(params: FusionParams, history_s: f64) -> Self {
        Self {
            params,
            now: Filters {
                t: f64::NEG_INFINITY,
                pos: None,
                hdg: None,
            },
            history: VecDeque::new(),
            history_s,
            counts: Counts::default(),
        }
    }

    pub fn is_initialised(&self) -> bool {
        self.now.pos.is_some() && self.now.hdg.is_some()
    }

    /// Adds a measurement captured at `t` (s).
    pub fn add(&mut self, t: f64, m: Measurement) {
        let oldest = self.history.front().map_or(f64::NEG_INFINITY, |e| e.t);
        if t < oldest {
            self.counts.too_old += 1;
            return;
        }
        let at = self.history.partition_point(|e| e.t <= t);
        if at < self.history.len() && matches!(m, Measurement::Fix { .. }) {
            self.counts.fixes_late += 1;
        }
        // From just before the first later entry (or from now), forward again.
        let mut filters = match self.history.get(at) {
            Some(later) => later.before.clone(),
            None => self.now.clone(),
        };
        let before = filters.clone();
        let accepted = apply(&mut filters, t, &m, &self.params);
        self.tally(&m, accepted, 1);
        self.history.insert(
            at,
            Entry {
                t,
                m,
                before,
                accepted,
            },
        );
        for i in at + 1..self.history.len() {
            let (em, et, old) = {
                let e = &self.history[i];
                (e.m, e.t, e.accepted)
            };
            self.history[i].before = filters.clone();
            let now = apply(&mut filters, et, &em, &self.params);
            self.tally(&em, old, -1);
            self.tally(&em, now, 1);
            self.history[i].accepted = now;
        }
        self.now = filters;
        // Kept in the filters' own state, so replays after a late fix count right.
        if let Some(pos) = &self.now.pos {
            self.counts.gps_reacquired = pos.gps_reacquired;
        }
        if let Some(hdg) = &self.now.hdg {
            self.counts.compass_rejected = hdg.compass_rejected;
            self.counts.compass_reacquired = hdg.compass_reacquired;
        }
        let horizon = self.now.t - self.history_s;
        while self.history.front().is_some_and(|e| e.t < horizon) {
            self.history.pop_front();
        }
    }

    fn tally(&mut self, m: &Measurement, accepted: Option<bool>, sign: i32) {
        let Some(ok) = accepted else { return };
        let c = &mut self.counts;
        let bump = |v: &mut u32| *v = (*v as i64 + sign as i64).max(0) as u32;
        match (m, ok) {
            (Measurement::Fix { .. }, true) => bump(&mut c.fixes_used),
            (Measurement::Fix { .. }, false) => bump(&mut c.fixes_rejected),
            (Measurement::Gps { .. }, true) => bump(&mut c.gps_used),
            (Measurement::Gps { .. }, false) => bump(&mut c.gps_rejected),
            _ => {}
        }
    }

    /// Capture time of the newest measurement applied, s.
    pub fn time(&self) -> f64 {
        self.now.t
    }

    /// The state predicted to `t` (not stored); `None` before initialisation.
    pub fn state_at(&self, t: f64) -> Option<State> {
        let mut f = self.now.clone();
        predict(&mut f, t, &self.params);
        let (pos, hdg) = (f.pos.as_ref()?, f.hdg.as_ref()?);
        let k = &pos.kf;
        Some(State {
            t,
            x: k.state(0),
            y: k.state(1),
            vx: k.state(2),
            vy: k.state(3),
            heading: wrap(hdg.kf.state(0)),
            pos_cov: [k.cov(0, 0), k.cov(0, 1), k.cov(1, 0), k.cov(1, 1)],
            vel_cov: [k.cov(2, 2), k.cov(2, 3), k.cov(3, 2), k.cov(3, 3)],
            heading_var: hdg.kf.cov(0, 0),
            bias: [k.state(4), k.state(5)],
        })
    }
}

fn predict(f: &mut Filters, t: f64, p: &FusionParams) {
    if f.t.is_finite() && t > f.t {
        let dt = t - f.t;
        if let Some(pos) = f.pos.as_mut() {
            pos.predict(dt, p);
        }
        if let Some(hdg) = f.hdg.as_mut() {
            hdg.predict(dt, p);
        }
    }
    f.t = f.t.max(t);
}

/// Predicts to `t` and applies `m`; Some(applied) for gated kinds, None otherwise.
fn apply(f: &mut Filters, t: f64, m: &Measurement, p: &FusionParams) -> Option<bool> {
    predict(f, t, p);
    let ok = |u: Update| matches!(u, Update::Applied { .. });
    match *m {
        Measurement::Gps { x, y, sigma } => match f.pos.as_mut() {
            Some(pos) => Some(ok(pos.gps(t, x, y, sigma, p))),
            None => {
                f.pos = Some(PositionFilter::new(x, y, p));
                Some(true)
            }
        },
        Measurement::Velocity { vx, vy } => {
            if let Some(pos) = f.pos.as_mut() {
                pos.velocity(vx, vy, p);
            }
            None
        }
        Measurement::Compass {
            heading,
            sigma,
            yaw_rate,
        } => {
            match f.hdg.as_mut() {
                Some(h) => {
                    h.compass(t, heading, sigma, p);
                }
                None => f.hdg = Some(HeadingFilter::new(heading, p)),
            }
            if let (Some(h), true) = (f.hdg.as_mut(), yaw_rate.is_finite()) {
                h.turn_rate(yaw_rate, p);
            }
            None
        }
        Measurement::Fix { pose, ambiguity } => {
            let (pos, hdg) = (f.pos.as_mut()?, f.hdg.as_mut()?);
            // A fix is one measurement: gated as a whole.
            let backup = (pos.clone(), hdg.clone());
            if ambiguity > 0.0 && !ok(hdg.fix(pose.heading, pose.cov[8], ambiguity, p)) {
                return Some(false);
            }
            // Its range and bearing from the tower, at the heading the filter now
            // holds (the fix's own heading in it, when it gave one): `fix.rs`.
            let heading = if p.fix_at_fused_heading {
                hdg.kf.state(0)
            } else {
                f64::NAN
            };
            let var = hdg
                .kf
                .cov(0, 0)
                .max(p.fused_heading_floor_deg.to_radians().powi(2));
            let at = pose.at_heading(heading, var, p.fix_cov_scale);
            if !ok(pos.fix(at.x, at.y, at.cov, p)) {
                *pos = backup.0;
                *hdg = backup.1;
                return Some(false);
            }
            Some(true)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fusion::fix::testing::east_of;

    fn fix(x: f64, y: f64, heading: f64) -> Measurement {
        fix_of_ambiguity(x, y, heading, std::f64::consts::PI)
    }

    fn fix_of_ambiguity(x: f64, y: f64, heading: f64, ambiguity: f64) -> Measurement {
        // No lever arm: the tower stands where the fix puts the UAV.
        Measurement::Fix {
            pose: FixPose {
                x,
                y,
                heading,
                cov: [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 1e-4],
                tower: [x, y],
            },
            ambiguity,
        }
    }

    /// Standing still: GPS at (`gps_x`, 0), no velocity, the compass and gyro.
    fn standing(f: &mut Fuser, t: f64, gps_x: f64, heading: f64, yaw_rate: f64) {
        f.add(
            t,
            Measurement::Gps {
                x: gps_x,
                y: 0.0,
                sigma: 0.3,
            },
        );
        f.add(t, Measurement::Velocity { vx: 0.0, vy: 0.0 });
        f.add(
            t,
            Measurement::Compass {
                heading,
                sigma: 0.02,
                yaw_rate,
            },
        );
    }

    #[test]
    fn fixes_remove_a_gps_bias_that_then_persists() {
        let mut f = Fuser::new(FusionParams::default(), 1.0);
        // Standing still at the origin; GPS reads 3 m east, the compass 20 deg off.
        for i in 0..600 {
            let t = i as f64 * 0.1;
            standing(&mut f, t, 3.0, 0.35, f64::NAN);
            if (100..300).contains(&i) {
                f.add(t - 0.05, fix(0.0, 0.0, 0.0));
            }
        }
        let s = f.state_at(60.0).unwrap();
        // 30 s after the last fix the learned bias still holds most of the way.
        assert!(s.x.abs() < 1.0, "x = {}", s.x);
        assert!(s.bias[0] > 2.0, "bias {:?}", s.bias);
        assert!(
            f.counts.fixes_used > 150 && f.counts.fixes_late > 150,
            "{:?}",
            f.counts
        );
    }

    #[test]
    fn a_wrong_fix_and_a_gps_jump_are_gated_and_counted() {
        let mut f = Fuser::new(FusionParams::default(), 1.0);
        for i in 0..300 {
            let t = i as f64 * 0.1;
            let jump = if i == 250 { 20.0 } else { 0.0 };
            standing(&mut f, t, jump, 3.1, f64::NAN);
            f.add(t, fix(if i == 200 { 15.0 } else { 0.0 }, 0.0, -3.1));
        }
        assert_eq!(f.counts.fixes_rejected, 1, "{:?}", f.counts);
        assert_eq!(f.counts.gps_rejected, 1, "{:?}", f.counts);
        let s = f.state_at(30.0).unwrap();
        assert!(s.x.abs() < 0.2);
        // Across the +-pi seam the compass (3.1) and the fixes (-3.1) are 0.08 rad
        // apart, not 6.2: the fixes win and the compass bias takes the rest.
        assert!(wrap(s.heading + 3.1).abs() < 0.01, "{}", s.heading);
    }

    #[test]
    fn the_first_fix_is_taken_as_far_from_the_compass_as_its_bias_may_be() {
        // The compass 58 deg off from takeoff (2.3 of its bias sigma, 25 deg): a
        // second of it, then true fixes. Had the heading filter taken its first
        // reading's heading and bias as independent, the second reading would
        // have halved their variances, and the gate turned these fixes away.
        let mut f = Fuser::new(FusionParams::default(), 1.0);
        for i in 0..30 {
            let t = i as f64 * 0.1;
            standing(&mut f, t, 1.0, 58f64.to_radians(), 0.0);
            if i >= 10 {
                f.add(t, fix(0.0, 0.0, 0.0));
            }
        }
        assert_eq!(f.counts.fixes_rejected, 0, "{:?}", f.counts);
        let s = f.state_at(3.0).unwrap();
        assert!(s.heading.to_degrees().abs() < 1.0, "heading {}", s.heading);
        assert!(s.x.abs() < 0.3, "x {}", s.x);
    }

    /// GPS and compass at 10 Hz, standing still at the origin facing east, with
    /// GPS off by `gps_off(t)` and the compass by `compass_off(t)`.
    fn flight(gps_off: impl Fn(f64) -> f64, compass_off: impl Fn(f64) -> f64, until: f64) -> Fuser {
        let mut f = Fuser::new(FusionParams::default(), 1.0);
        for i in 0..(until * 10.0) as usize {
            let t = i as f64 * 0.1;
            standing(&mut f, t, gps_off(t), compass_off(t), f64::NAN);
        }
        f
    }

    /// Standing still facing east: fixes at heading 0 for 20 s, then none while
    /// the compass swings 40 deg off within 3 s (a conductor's field); the gyro,
    /// when there is one, says the UAV did not turn. The heading after the swing.
    fn heading_after_compass_swing(yaw_rate: f64) -> f64 {
        let mut f = Fuser::new(FusionParams::default(), 1.0);
        for i in 0..230 {
            let t = i as f64 * 0.1;
            let swing = (t - 20.0).clamp(0.0, 3.0) / 3.0 * 40f64.to_radians();
            standing(&mut f, t, 0.0, 0.1 + swing, yaw_rate);
            if t < 20.0 {
                f.add(t, fix(0.0, 0.0, 0.0));
            }
        }
        f.state_at(23.0).unwrap().heading.to_degrees()
    }

    #[test]
    fn the_gyro_holds_the_heading_while_the_compass_swings_between_fixes() {
        let held = heading_after_compass_swing(0.0);
        let followed = heading_after_compass_swing(f64::NAN);
        assert!(held.abs() < 3.0, "with the gyro: {held} deg");
        assert!(
            followed > 10.0,
            "without it the compass pulls: {followed} deg"
        );
    }

    #[test]
    fn a_position_only_fix_moves_the_position_and_leaves_the_heading() {
        let mut f = Fuser::new(FusionParams::default(), 1.0);
        for i in 0..100 {
            let t = i as f64 * 0.1;
            standing(&mut f, t, 2.0, 0.3, 0.0);
            // A pole: its fit's heading (here 1.0 rad off) is not to be used.
            f.add(t, fix_of_ambiguity(0.0, 0.0, 1.3, 0.0));
        }
        let s = f.state_at(10.0).unwrap();
        assert!(s.x.abs() < 0.3, "x {}", s.x);
        assert!((s.heading - 0.3).abs() < 0.01, "heading {}", s.heading);
        assert_eq!(f.counts.fixes_used, 100, "{:?}", f.counts);
    }

    /// 30 s standing at the origin, GPS 3 m north of it, a true compass and a
    /// gyro that sees no turn, and a fix per scan from a tower 40 m west whose
    /// heading is 2 deg off, to one side and then the other (a fit's heading
    /// error at that range): each fix stands 1.4 m to the side. The fused
    /// position's RMS north error over the last 20 s, and its sigma at the end,
    /// with the fixes taken at the fused heading or at their own.
    fn north_after_far_fixes(fix_at_fused_heading: bool) -> (f64, f64) {
        let params = FusionParams {
            fix_cov_scale: 25.0,
            fix_heading_var_scale: 3.0,
            fix_at_fused_heading,
            ..Default::default()
        };
        let mut f = Fuser::new(params, 1.0);
        let r = 40.0;
        let mut north2 = Vec::new();
        for i in 0..300 {
            let t = i as f64 * 0.1;
            f.add(
                t,
                Measurement::Gps {
                    x: 0.0,
                    y: 3.0,
                    sigma: 0.3,
                },
            );
            f.add(t, Measurement::Velocity { vx: 0.0, vy: 0.0 });
            f.add(
                t,
                Measurement::Compass {
                    heading: 0.3,
                    sigma: 0.02,
                    yaw_rate: 0.0,
                },
            );
            let e = if i % 2 == 0 { 2.0 } else { -2.0f64 }.to_radians();
            let pose = east_of([-r, 0.0], r, 0.3, e, 1.0);
            f.add(
                t + 0.05,
                Measurement::Fix {
                    pose,
                    ambiguity: std::f64::consts::PI,
                },
            );
            if t >= 10.0 {
                north2.push(f.state_at(t + 0.05).unwrap().y.powi(2));
            }
        }
        let rms = (north2.iter().sum::<f64>() / north2.len() as f64).sqrt();
        (rms, f.state_at(30.0).unwrap().pos_cov[3].sqrt())
    }

    #[test]
    fn a_far_fix_gives_its_range_and_bearing_at_the_fused_heading() {
        let (north, sigma) = north_after_far_fixes(true);
        let (as_given, sigma_as_given) = north_after_far_fixes(false);
        eprintln!("north error {north:.3} m RMS (sigma {sigma:.3}); as given {as_given:.3} m ({sigma_as_given:.3})");
        assert!(north < 0.05, "north error {north} m RMS");
        // Taken as given, each fix pulls the estimate to its side.
        assert!(north < 0.5 * as_given, "{north} m against {as_given} m");
        assert!(
            sigma < 0.5 * sigma_as_given,
            "{sigma} against {sigma_as_given}"
        );
    }

    #[test]
    fn a_short_compass_flip_is_rejected_and_a_lasting_one_becomes_the_new_bias() {
        let flip =
            |from: f64, to: f64| move |t: f64| if (from..to).contains(&t) { 1.5 } else { 0.0 };
        let short = flight(|_| 0.0, flip(20.0, 23.0), 30.0);
        assert_eq!(short.counts.compass_rejected, 30, "{:?}", short.counts);
        assert_eq!(short.counts.compass_reacquired, 0);
        let during = flight(|_| 0.0, flip(20.0, 23.0), 22.0)
            .state_at(22.0)
            .unwrap();
        assert!(
            during.heading.abs() < 0.02,
            "heading {} during the flip",
            during.heading
        );

        // Longer than reacquire_s (5 s): the compass's new offset is real.
        let lasting = flight(|_| 0.0, flip(20.0, 60.0), 60.0);
        assert_eq!(lasting.counts.compass_reacquired, 1, "{:?}", lasting.counts);
        assert!(lasting.counts.compass_rejected >= 49 && lasting.counts.compass_rejected <= 51);
    }

    #[test]
    fn a_short_gps_jump_is_rejected_and_a_lasting_one_becomes_the_new_bias() {
        let jump =
            |from: f64, to: f64| move |t: f64| if (from..to).contains(&t) { 20.0 } else { 0.0 };
        let short = flight(jump(20.0, 23.0), |_| 0.0, 30.0);
        assert_eq!(short.counts.gps_rejected, 30, "{:?}", short.counts);
        assert_eq!(short.counts.gps_reacquired, 0);
        assert!(short.state_at(30.0).unwrap().x.abs() < 0.3);

        let lasting = flight(jump(20.0, 60.0), |_| 0.0, 60.0);
        assert_eq!(lasting.counts.gps_reacquired, 1, "{:?}", lasting.counts);
        // The jump went into the GPS bias, not into the position (which, with GPS
        // alone, follows it back only as slowly as the bias model forgets).
        let s = lasting.state_at(60.0).unwrap();
        assert!(s.x.abs() < 2.0 && s.bias[0] > 17.0, "{s:?}");
    }
}
