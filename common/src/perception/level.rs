//! Into the untilted frame: the sensor's frame with roll and pitch removed (as the
//! flight controller reports them), so that "vertical" means vertical.

use nalgebra::{Point3, UnitQuaternion};

use crate::msg::PointXYZI;

/// Rotates points by roll and pitch (rad, intrinsic x-y as in the header pose).
pub fn untilt_in_place(points: &mut [PointXYZI], roll: f64, pitch: f64) {
    let r = UnitQuaternion::from_euler_angles(roll as f32, pitch as f32, 0.0);
    if r.angle() == 0.0 {
        return;
    }
    for p in points.iter_mut() {
        let q = r * Point3::new(p.x, p.y, p.z);
        (p.x, p.y, p.z) = (q.x, q.y, q.z);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tilted_vertical_pole_becomes_vertical() {
        let (roll, pitch) = (0.1f64, -0.2f64);
        let tilt = UnitQuaternion::from_euler_angles(roll as f32, pitch as f32, 0.0).inverse();
        // A vertical pole in the level frame, seen from the tilted sensor.
        let mut pts: Vec<PointXYZI> = (0..10)
            .map(|i| {
                let q = tilt * Point3::new(3.0, 1.0, i as f32);
                PointXYZI::new(q.x, q.y, q.z, 0.0)
            })
            .collect();
        untilt_in_place(&mut pts, roll, pitch);
        for p in &pts {
            assert!(
                (p.x - 3.0).abs() < 1e-5 && (p.y - 1.0).abs() < 1e-5,
                "{p:?}"
            );
        }
    }
}
