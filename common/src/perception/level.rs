//! Into the untilted frame: the sensor's frame with roll and pitch removed (as the
//! flight controller reports them), so that "vertical" means vertical.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::msg::PointXYZI;

/// The rotation by roll and pitch (rad, intrinsic x-y as in the header pose).
#[derive(Debug, Clone, Copy)]
pub struct Untilt(Matrix3<f32>);

impl Untilt {
    pub fn new(roll: f64, pitch: f64) -> Self {
        Self(
            *UnitQuaternion::from_euler_angles(roll as f32, pitch as f32, 0.0)
                .to_rotation_matrix()
                .matrix(),
        )
    }

    #[inline(always)]
    pub fn apply(&self, p: &PointXYZI) -> PointXYZI {
        let q = self.0 * Vector3::new(p.x, p.y, p.z);
        PointXYZI::new(q.x, q.y, q.z, p.intensity)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn a_tilted_vertical_pole_becomes_vertical() {
        let (roll, pitch) = (0.1f64, -0.2f64);
        let tilt = UnitQuaternion::from_euler_angles(roll as f32, pitch as f32, 0.0).inverse();
        // A vertical pole in the level frame, seen from the tilted sensor.
        let pts: Vec<PointXYZI> = (0..10)
            .map(|i| {
                let q = tilt * Point3::new(3.0, 1.0, i as f32);
                PointXYZI::new(q.x, q.y, q.z, 0.0)
            })
            .collect();
        let untilt = Untilt::new(roll, pitch);
        for p in pts.iter().map(|p| untilt.apply(p)) {
            assert!(
                (p.x - 3.0).abs() < 1e-5 && (p.y - 1.0).abs() < 1e-5,
                "{p:?}"
            );
        }
    }
}
