//! How much of a tower model a fitted cluster explains: the fitness seen from the
//! model's side. The cluster-side fitness of ICP counts every cluster point the
//! model lacks against the fit, so a model of one side of a tower, or a model
//! without the conductors a scan holds, fails it on a true tower; from the model's
//! side those points do not count, while a tree, a pole or a bundle of wires
//! leaves most of a lattice model unexplained.
//!
//! Each cluster point, in the tower frame, marks the model point nearest it (when
//! within the radius) with the distance; a model point no cluster point marks is
//! unexplained. Only model points at heights the cluster spans count: the top of a
//! tower out of the sensor's field of view is not held against it.

use nalgebra::{Isometry3, Point3};

use super::icp::IcpTarget;
use crate::msg::PointXYZI;

/// Model points this far above or below the cluster's extremes still count, m.
const HEIGHT_MARGIN_M: f32 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Explained {
    /// Share of the model points in the cluster's height span that some cluster
    /// point lies nearest to, within the radius.
    pub coverage: f64,
    /// Mean squared distance of those model points to the nearest cluster point
    /// marking them, m².
    pub fitness_m2: f64,
}

/// How well `cluster`, moved by `fit` into the model's frame, explains `model`
/// within `radius_m`. `nearest` is scratch (one slot per model point).
pub fn explained(
    cluster: &[PointXYZI],
    fit: &Isometry3<f64>,
    model: &IcpTarget,
    radius_m: f32,
    nearest: &mut Vec<f32>,
) -> Explained {
    let r2 = radius_m * radius_m;
    nearest.clear();
    nearest.resize(model.len(), f32::INFINITY);
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for p in cluster.iter().filter(|p| p.is_finite()) {
        let q = fit * Point3::new(p.x as f64, p.y as f64, p.z as f64);
        let q = [q.x as f32, q.y as f32, q.z as f32];
        lo = lo.min(q[2]);
        hi = hi.max(q[2]);
        if let Some((j, d2)) = model.nearest(&q, r2) {
            nearest[j] = nearest[j].min(d2);
        }
    }
    let (mut counted, mut marked, mut sum) = (0usize, 0usize, 0.0f64);
    for (q, d2) in model.points().iter().zip(nearest.iter()) {
        if q[2] < lo - HEIGHT_MARGIN_M || q[2] > hi + HEIGHT_MARGIN_M {
            continue;
        }
        counted += 1;
        if d2.is_finite() {
            marked += 1;
            sum += *d2 as f64;
        }
    }
    Explained {
        coverage: if counted == 0 {
            0.0
        } else {
            marked as f64 / counted as f64
        },
        fitness_m2: if marked == 0 {
            f64::MAX
        } else {
            sum / marked as f64
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::perception::icp::xy_yaw;

    /// Two vertical members 2 m apart, 10 m tall, points every 0.125 m (exact in
    /// binary, so the height span's edge is not a rounding question).
    fn two_members() -> Vec<PointXYZI> {
        (0..80)
            .flat_map(|k| {
                let z = k as f32 * 0.125;
                [
                    PointXYZI::new(0.0, 0.0, z, 0.0),
                    PointXYZI::new(2.0, 0.0, z, 0.0),
                ]
            })
            .collect()
    }

    #[test]
    fn points_the_model_lacks_do_not_count_and_what_it_has_but_was_not_seen_does() {
        let model = two_members();
        let target = IcpTarget::new(&model, 10).unwrap();
        let mut scratch = Vec::new();
        // The whole model seen, 5 cm off, among a conductor the model lacks.
        let mut cluster: Vec<PointXYZI> = model
            .iter()
            .map(|p| PointXYZI::new(p.x + 0.05, p.y, p.z, 0.0))
            .collect();
        cluster.extend((0..300).map(|k| PointXYZI::new(k as f32 * 0.1 - 15.0, 3.0, 9.0, 0.0)));
        let fit = Isometry3::identity();
        let e = explained(&cluster, &fit, &target, 1.0, &mut scratch);
        assert_eq!(e.coverage, 1.0);
        assert!((e.fitness_m2 - 0.0025).abs() < 1e-6, "{e:?}");
        // One member only: half the model unexplained.
        let one: Vec<PointXYZI> = model.iter().copied().filter(|p| p.x < 1.0).collect();
        let e = explained(&one, &fit, &target, 1.0, &mut scratch);
        assert_eq!(e.coverage, 0.5);
        // The lower half of both members: the top, above the span, does not count.
        let low: Vec<PointXYZI> = model.iter().copied().filter(|p| p.z < 5.0).collect();
        let e = explained(&low, &fit, &target, 1.0, &mut scratch);
        // Up to 4.875 m seen, so model points up to 5.875 m count: 48 a member.
        assert!((e.coverage - 80.0 / 96.0).abs() < 1e-9, "{e:?}");
        // Moved 3 m away by the fit: nothing within the radius.
        let e = explained(
            &model,
            &xy_yaw(0.0, 3.0, 0.0, 0.0),
            &target,
            1.0,
            &mut scratch,
        );
        assert_eq!((e.coverage, e.fitness_m2), (0.0, f64::MAX));
    }
}
