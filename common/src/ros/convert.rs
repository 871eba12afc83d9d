//! ROS messages to pylonloc's and back, with ROS's conventions spelled out: poses
//! in the parent frame, twist in the child (body) frame, covariances row-major over
//! (x, y, z, roll, pitch, yaw), a zero covariance meaning "unknown".

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::msgs::{Header, NavSatFix, Odometry as RosOdometry, PoseWithCovarianceStamped};
use crate::geo::LocalFrame;
use crate::msg::{Estimate, FixStatus, Odometry, OdometrySource, TowerFix};

/// sqrt of a variance, NaN when the variance is unknown (0) or invalid.
fn sigma(variance: f64) -> f64 {
    if variance > 0.0 && variance.is_finite() {
        variance.sqrt()
    } else {
        f64::NAN
    }
}

/// A `nav_msgs/Odometry` as the pipeline's odometry from `source`; None for a
/// non-finite position or an orientation that is not a rotation.
pub fn odometry(ros: &RosOdometry, source: OdometrySource) -> Option<Odometry> {
    let [qx, qy, qz, qw] = ros.orientation;
    let q = Quaternion::new(qw, qx, qy, qz);
    let norm = q.norm();
    if !(ros.position.iter().all(|v| v.is_finite()) && norm.is_finite() && norm > 0.5) {
        return None;
    }
    let rotation = UnitQuaternion::from_quaternion(q);
    let (roll, pitch, yaw) = rotation.euler_angles();
    let v = rotation * Vector3::from(ros.linear);
    let c = |i: usize| ros.pose_covariance.get(i).copied().unwrap_or(0.0);
    Some(Odometry {
        source,
        x: ros.position[0],
        y: ros.position[1],
        z: ros.position[2],
        vx: v.x,
        vy: v.y,
        vz: v.z,
        roll,
        pitch,
        heading: yaw,
        horizontal_sigma: sigma((c(0) + c(7)) / 2.0),
        vertical_sigma: sigma(c(14)),
        heading_sigma: sigma(c(35)),
        // The twist is in the body frame: its z is the turn rate for small tilts.
        yaw_rate: ros.angular[2],
    })
}

/// A GNSS fix in the local frame as GPS odometry; None without a fix.
pub fn gps_fix(fix: &NavSatFix, frame: &LocalFrame) -> Option<Odometry> {
    if fix.status < 0
        || ![fix.latitude, fix.longitude, fix.altitude]
            .iter()
            .all(|v| v.is_finite())
    {
        return None;
    }
    let known = fix.covariance_type > 0;
    let c = fix.position_covariance;
    let (h, v) = if known {
        (sigma((c[0] + c[4]) / 2.0), sigma(c[8]))
    } else {
        (f64::NAN, f64::NAN)
    };
    Some(Odometry::gps_position(
        frame.enu(fix.latitude, fix.longitude, fix.altitude),
        h,
        v,
    ))
}

/// The fused estimate as `nav_msgs/Odometry`: pose in `header.frame_id`, the
/// velocity turned into the body frame (as ROS wants the twist).
pub fn estimate(est: &Estimate, header: Header) -> RosOdometry {
    let (orientation, linear) =
        orientation_and_body_velocity([0.0, 0.0, est.heading], [est.vx, est.vy, est.vz]);
    RosOdometry {
        header,
        child_frame_id: est.child_frame_id.as_str().to_owned(),
        position: [est.x, est.y, est.z],
        orientation,
        pose_covariance: est.pose_covariance.to_vec(),
        linear,
        angular: [0.0; 3],
        twist_covariance: est.twist_covariance.to_vec(),
    }
}

/// A `nav_msgs/Odometry` of another pipeline (received over the bridge) as an
/// estimate: pose, world-frame velocity and both covariances. The counters of
/// fixes and rejections are not on the wire and stay 0; `gps_only` is the
/// receiver's to say. None for what `odometry` refuses.
pub fn estimate_from_ros(ros: &RosOdometry, gps_only: bool) -> Option<Estimate> {
    let o = odometry(ros, OdometrySource::Unknown)?;
    let mut est = Estimate {
        child_frame_id: crate::msg::FrameId::new(&ros.child_frame_id),
        x: o.x,
        y: o.y,
        z: o.z,
        heading: o.heading,
        vx: o.vx,
        vy: o.vy,
        vz: o.vz,
        gps_only,
        ..Default::default()
    };
    for (out, v) in [
        (&mut est.pose_covariance, &ros.pose_covariance),
        (&mut est.twist_covariance, &ros.twist_covariance),
    ] {
        for (o, x) in out.iter_mut().zip(v) {
            *o = *x;
        }
    }
    Some(est)
}

/// A valid tower fix as a pose: x, y, z and yaw with their covariance (x/y/yaw block),
/// -1 on the diagonal of what the fit does not estimate (z, roll, pitch). A fix that
/// is no fix (no tower, rejected) has no pose.
pub fn tower_fix(fix: &TowerFix, header: Header) -> Option<PoseWithCovarianceStamped> {
    if fix.status != FixStatus::Valid {
        return None;
    }
    let (orientation, _) = orientation_and_body_velocity([0.0, 0.0, fix.yaw], [0.0; 3]);
    let mut covariance = [0.0; 36];
    // (x, y, yaw) are rows/columns 0, 1 and 5 of ROS's 6x6.
    let at = [0, 1, 5];
    for (r, &i) in at.iter().enumerate() {
        for (c, &j) in at.iter().enumerate() {
            covariance[i * 6 + j] = fix.covariance[r * 3 + c];
        }
    }
    for i in [2, 3, 4] {
        covariance[i * 7] = -1.0;
    }
    Some(PoseWithCovarianceStamped {
        header,
        position: [fix.x, fix.y, fix.z],
        orientation,
        covariance,
    })
}

/// Pipeline odometry as `nav_msgs/Odometry`: what is not known (NaN angles of a GPS
/// fix, NaN accuracies) gets a variance of -1, ROS's mark for "not measured".
pub fn to_ros_odometry(o: &Odometry, header: Header, child_frame_id: &str) -> RosOdometry {
    let known = |v: f64| if v.is_finite() { v } else { 0.0 };
    let (orientation, linear) = orientation_and_body_velocity(
        [known(o.roll), known(o.pitch), known(o.heading)],
        [known(o.vx), known(o.vy), known(o.vz)],
    );
    let variance = |sigma: f64| {
        if sigma.is_finite() {
            sigma * sigma
        } else {
            -1.0
        }
    };
    let mut pose_covariance = vec![0.0; 36];
    let angles = if o.roll.is_finite() { 0.0 } else { -1.0 };
    for (i, var) in [
        variance(o.horizontal_sigma),
        variance(o.horizontal_sigma),
        variance(o.vertical_sigma),
        angles,
        angles,
        variance(o.heading_sigma),
    ]
    .into_iter()
    .enumerate()
    {
        pose_covariance[i * 7] = var;
    }
    RosOdometry {
        header,
        child_frame_id: child_frame_id.to_owned(),
        position: [o.x, o.y, o.z],
        orientation,
        pose_covariance,
        linear,
        angular: [0.0, 0.0, known(o.yaw_rate)],
        twist_covariance: vec![0.0; 36],
    }
}

/// The quaternion (x, y, z, w) of roll, pitch, yaw and a world-frame velocity turned
/// into that body frame, as a ROS twist is given.
fn orientation_and_body_velocity(
    [roll, pitch, yaw]: [f64; 3],
    v: [f64; 3],
) -> ([f64; 4], [f64; 3]) {
    let rotation = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
    let q = rotation.quaternion();
    let body = rotation.inverse() * Vector3::from(v);
    ([q.i, q.j, q.k, q.w], body.into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn twist_in_the_body_frame_becomes_a_world_velocity() {
        let yaw = std::f64::consts::FRAC_PI_2;
        let ros = RosOdometry {
            orientation: [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()],
            linear: [1.0, 0.0, 0.0],
            pose_covariance: vec![0.0; 36],
            ..Default::default()
        };
        let o = odometry(&ros, OdometrySource::FlightController).unwrap();
        assert!((o.heading - yaw).abs() < 1e-12);
        assert!(o.vx.abs() < 1e-12 && (o.vy - 1.0).abs() < 1e-12);
        assert!(o.horizontal_sigma.is_nan(), "a zero covariance is unknown");

        let est = Estimate {
            heading: yaw,
            vy: 1.0,
            ..Default::default()
        };
        let back = estimate(&est, Header::default());
        assert!((back.linear[0] - 1.0).abs() < 1e-12 && back.linear[1].abs() < 1e-12);
        let again = odometry(&back, OdometrySource::Unknown).unwrap();
        assert!((again.heading - yaw).abs() < 1e-12);
    }

    #[test]
    fn a_zero_quaternion_is_refused() {
        let ros = RosOdometry::default();
        assert!(odometry(&ros, OdometrySource::Gps).is_none());
    }
}
