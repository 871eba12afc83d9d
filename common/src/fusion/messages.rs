//! Between the filters and the topics: the measurements a GPS, flight-controller
//! or tower-fix message gives, and the estimate message of a filter state, so that
//! the fuse stage only routes its ports to a [`Fuser`](super::fuser::Fuser).

use super::fix::FixPose;
use super::fuser::{Counts, Measurement, State};
use crate::msg::{Estimate, FixStatus, FrameId, Odometry, TowerFix};

/// Horizontal sigma assumed for a GPS message that does not report one, m.
const UNREPORTED_GPS_SIGMA_M: f64 = 1.0;

/// Variance given to z, which the flight controller's altitude passes through
/// unfiltered, m².
const PASSED_THROUGH_Z_VAR: f64 = 1.0;

/// A GPS position, `None` when the receiver has no fix (NaN position).
pub fn gps(g: &Odometry) -> Option<Measurement> {
    (g.x.is_finite() && g.y.is_finite()).then(|| Measurement::Gps {
        x: g.x,
        y: g.y,
        sigma: if g.horizontal_sigma.is_finite() {
            g.horizontal_sigma
        } else {
            UNREPORTED_GPS_SIGMA_M
        },
    })
}

/// A flight-controller sample's velocity and compass heading.
pub fn flight_controller(f: &Odometry) -> [Measurement; 2] {
    [
        Measurement::Velocity { vx: f.vx, vy: f.vy },
        Measurement::Compass {
            heading: f.heading,
            sigma: f.heading_sigma,
            yaw_rate: f.yaw_rate,
        },
    ]
}

/// A valid tower fix's position and heading; `None` for a scan without one.
pub fn tower_fix(fix: &TowerFix) -> Option<Measurement> {
    (fix.status == FixStatus::Valid).then_some(Measurement::Fix {
        pose: FixPose {
            x: fix.x,
            y: fix.y,
            heading: fix.yaw,
            cov: fix.covariance,
            tower: [fix.tower_position[0], fix.tower_position[1]],
        },
        ambiguity: fix.heading_ambiguity,
    })
}

/// The estimate message of filter state `s` (nav_msgs/Odometry semantics: 6x6
/// row-major covariances of x, y, z, roll, pitch, yaw and of the twist), at
/// altitude `z`, with the filters' counts.
pub fn estimate(
    s: &State,
    z: f64,
    counts: &Counts,
    child_frame_id: FrameId,
    gps_only: bool,
) -> Estimate {
    let mut e = Estimate {
        child_frame_id,
        x: s.x,
        y: s.y,
        z,
        heading: s.heading,
        vx: s.vx,
        vy: s.vy,
        vz: 0.0,
        fixes_used: counts.fixes_used,
        fixes_rejected: counts.fixes_rejected,
        gps_rejected: counts.gps_rejected,
        compass_rejected: counts.compass_rejected,
        gps_reacquired: counts.gps_reacquired,
        compass_reacquired: counts.compass_reacquired,
        gps_only: gps_only || counts.fixes_used == 0,
        ..Default::default()
    };
    e.set_covariances(s.pos_cov, PASSED_THROUGH_Z_VAR, s.heading_var, s.vel_cov);
    e
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_puts_each_variance_where_ros_reads_it() {
        let s = State {
            t: 1.0,
            x: 1.0,
            y: 2.0,
            vx: 0.5,
            vy: -0.5,
            heading: 0.3,
            pos_cov: [0.04, 0.01, 0.01, 0.09],
            vel_cov: [0.2, 0.0, 0.0, 0.3],
            heading_var: 0.001,
            bias: [0.0; 2],
        };
        let e = estimate(
            &s,
            10.0,
            &Counts::default(),
            FrameId::new("uav1/fcu"),
            false,
        );
        let p = &e.pose_covariance;
        assert_eq!([p[0], p[1], p[6], p[7]], s.pos_cov);
        assert_eq!((p[14], p[35]), (PASSED_THROUGH_Z_VAR, 0.001));
        let t = &e.twist_covariance;
        assert_eq!([t[0], t[1], t[6], t[7]], s.vel_cov);
        assert_eq!(p.iter().filter(|v| **v != 0.0).count(), 6);
        // No fix fused yet: the estimate is GPS-only whatever the caller says.
        assert!(e.gps_only);
    }

    #[test]
    fn a_gps_without_a_fix_gives_nothing_and_one_without_a_sigma_the_assumed_one() {
        let mut g = Odometry::gps_position([1.0, 2.0, 3.0], f64::NAN, 1.0);
        assert_eq!(
            gps(&g),
            Some(Measurement::Gps {
                x: 1.0,
                y: 2.0,
                sigma: UNREPORTED_GPS_SIGMA_M
            })
        );
        g.x = f64::NAN;
        assert_eq!(gps(&g), None);
        assert_eq!(tower_fix(&TowerFix::default()), None);
    }
}
