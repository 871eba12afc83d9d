//! Trajectory alignment before an absolute error: the rigid SE(3) Umeyama
//! alignment (evo's `--align`) and the position-and-yaw alignment rpg uses for
//! visual-inertial estimates (`posyaw`), both over every matched pose.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

fn centroid(v: &[Vector3<f64>]) -> Vector3<f64> {
    v.iter().sum::<Vector3<f64>>() / v.len().max(1) as f64
}

/// The rigid transform that best maps `est` onto `reference` (Umeyama 1991,
/// without scale).
pub fn umeyama_se3(est: &[Vector3<f64>], reference: &[Vector3<f64>]) -> Isometry3<f64> {
    let (mx, my) = (centroid(est), centroid(reference));
    let n = est.len().max(1) as f64;
    let mut sigma = Matrix3::zeros();
    for (x, y) in est.iter().zip(reference) {
        sigma += (y - my) * (x - mx).transpose();
    }
    sigma /= n;
    let svd = sigma.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Isometry3::identity();
    };
    let mut s = Matrix3::identity();
    if u.determinant() * v_t.determinant() < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let r = u * s * v_t;
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    Isometry3::from_parts(Translation3::from(my - rot * mx), rot)
}

/// The yaw and translation that best map `est` onto `reference` (rpg's posyaw).
pub fn position_yaw(est: &[Vector3<f64>], reference: &[Vector3<f64>]) -> Isometry3<f64> {
    let (mx, my) = (centroid(est), centroid(reference));
    let mut c = Matrix3::zeros();
    for (x, y) in est.iter().zip(reference) {
        c += (x - mx) * (y - my).transpose();
    }
    let yaw = (c[(0, 1)] - c[(1, 0)]).atan2(c[(0, 0)] + c[(1, 1)]);
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    Isometry3::from_parts(Translation3::from(my - rot * mx), rot)
}

/// Distances between the aligned estimate and the reference, pose by pose;
/// `horizontal` drops the vertical component.
pub fn residuals(
    align: &Isometry3<f64>,
    est: &[Vector3<f64>],
    reference: &[Vector3<f64>],
    horizontal: bool,
) -> Vec<f64> {
    est.iter()
        .zip(reference)
        .map(|(e, g)| {
            let d = align * nalgebra::Point3::from(*e) - nalgebra::Point3::from(*g);
            if horizontal {
                d.x.hypot(d.y)
            } else {
                d.norm()
            }
        })
        .collect()
}
