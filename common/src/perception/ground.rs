//! Ground removal by repeated RANSAC plane fitting. Hypotheses whose normal is
//! farther from vertical than allowed are rejected inside the loop (PCL's
//! perpendicular-plane model), so walls do not eat the iteration budget.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use super::preallocated;
use crate::invalid::{self, Invalid};
use crate::msg::PointXYZI;
use crate::noise::Rng;

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct GroundParams {
    /// Inlier distance to the plane, m.
    pub inlier_m: f32,
    /// Valid hypotheses per plane.
    pub iterations: u32,
    /// Largest angle between the plane normal and the vertical, deg.
    pub max_tilt_deg: f32,
    /// Stop when fewer than this fraction of the input points remain.
    pub stop_fraction: f32,
    /// A plane with fewer inliers (fraction of the input) is not ground: stop.
    pub min_plane_fraction: f32,
    /// A plane with more than this fraction of the remaining points below it is not ground.
    pub max_below_fraction: f32,
    /// Stop after this many planes in a row could not be found horizontal.
    pub max_rejected_planes: u32,
    pub max_planes: u32,
    pub seed: u64,
}

impl Default for GroundParams {
    fn default() -> Self {
        Self {
            inlier_m: 0.5,
            iterations: 100,
            max_tilt_deg: 10.0,
            stop_fraction: 0.01,
            min_plane_fraction: 0.05,
            max_below_fraction: 0.02,
            max_rejected_planes: 2,
            max_planes: 4,
            seed: 1,
        }
    }
}

impl GroundParams {
    pub fn validate(&self) -> Result<(), Invalid> {
        invalid::positive("inlier_m", self.inlier_m)?;
        invalid::at_least("iterations", self.iterations, 1)?;
        invalid::within("max_tilt_deg", self.max_tilt_deg, 0.0..=90.0)?;
        invalid::within("stop_fraction", self.stop_fraction, 0.0..=1.0)?;
        invalid::within("min_plane_fraction", self.min_plane_fraction, 0.0..=1.0)?;
        invalid::within("max_below_fraction", self.max_below_fraction, 0.0..=1.0)
    }
}

/// n . p + d = 0 with |n| = 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub normal: Vector3<f32>,
    pub d: f32,
}

impl Plane {
    pub fn distance(&self, p: &PointXYZI) -> f32 {
        (self.normal.x * p.x + self.normal.y * p.y + self.normal.z * p.z + self.d).abs()
    }

    fn through(a: &PointXYZI, b: &PointXYZI, c: &PointXYZI) -> Option<Self> {
        let (a, b, c) = (
            Vector3::new(a.x, a.y, a.z),
            Vector3::new(b.x, b.y, b.z),
            Vector3::new(c.x, c.y, c.z),
        );
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        (len > 1e-9).then(|| {
            let normal = n / len;
            Self {
                normal,
                d: -normal.dot(&a),
            }
        })
    }

    /// Least-squares plane through `points` (smallest principal axis).
    fn fit(points: &[PointXYZI], inliers: &[u32]) -> Option<Self> {
        let n = inliers.len() as f64;
        if n < 3.0 {
            return None;
        }
        let mean = inliers.iter().fold(Vector3::<f64>::zeros(), |m, &i| {
            let p = &points[i as usize];
            m + Vector3::new(p.x as f64, p.y as f64, p.z as f64)
        }) / n;
        let cov = inliers.iter().fold(Matrix3::<f64>::zeros(), |c, &i| {
            let p = &points[i as usize];
            let d = Vector3::new(p.x as f64, p.y as f64, p.z as f64) - mean;
            c + d * d.transpose()
        });
        let eig = SymmetricEigen::new(cov);
        let (k, _) = eig
            .eigenvalues
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))?;
        let normal = eig.eigenvectors.column(k).into_owned();
        let normal = Vector3::new(normal.x as f32, normal.y as f32, normal.z as f32);
        Some(Self {
            normal,
            d: -(normal.x * mean.x as f32 + normal.y * mean.y as f32 + normal.z * mean.z as f32),
        })
    }
}

/// Buffers of one plane fit, kept from call to call.
#[derive(Debug, Default)]
pub struct PlaneScratch {
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    /// Indices of the inliers of the last plane found.
    pub inliers: Vec<u32>,
    refined: Vec<u32>,
}

/// Hypotheses are scored on a subsample of this many points; the winner on all.
const SUBSAMPLE: usize = 4096;

/// RANSAC for one plane (PCL's SACSegmentation with refinement). With `max_tilt`
/// (rad), only near-horizontal hypotheses count. Returns the plane and its inliers.
pub fn fit_plane(
    points: &[PointXYZI],
    inlier_m: f32,
    iterations: u32,
    max_tilt: Option<f32>,
    rng: &mut Rng,
) -> Option<(Plane, Vec<u32>)> {
    let mut scratch = PlaneScratch::default();
    let plane = fit_plane_with(points, inlier_m, iterations, max_tilt, rng, &mut scratch)?;
    Some((plane, scratch.inliers))
}

/// As [`fit_plane`], leaving the inliers in `scratch.inliers`.
pub fn fit_plane_with(
    points: &[PointXYZI],
    inlier_m: f32,
    iterations: u32,
    max_tilt: Option<f32>,
    rng: &mut Rng,
    scratch: &mut PlaneScratch,
) -> Option<Plane> {
    let n = points.len();
    if n < 3 {
        return None;
    }
    // The subsample is laid out as three coordinate arrays so that scoring one
    // hypothesis is a straight loop the compiler vectorises.
    let PlaneScratch {
        xs,
        ys,
        zs,
        inliers,
        refined,
    } = scratch;
    xs.clear();
    ys.clear();
    zs.clear();
    let mut take = |p: &PointXYZI| {
        xs.push(p.x);
        ys.push(p.y);
        zs.push(p.z);
    };
    if n > SUBSAMPLE {
        for _ in 0..SUBSAMPLE {
            take(&points[(rng.next_u64() % n as u64) as usize]);
        }
    } else {
        points.iter().for_each(take);
    }
    let cos_max = max_tilt.map(|t| t.cos());
    let mut best: Option<(Plane, usize)> = None;
    let (mut valid, mut tries) = (0, 0);
    // As PCL: up to 10x the budget in rejected samples before giving up.
    while valid < iterations && tries < iterations * 10 {
        tries += 1;
        let pick = |rng: &mut Rng| &points[(rng.next_u64() % n as u64) as usize];
        let Some(mut plane) = Plane::through(pick(rng), pick(rng), pick(rng)) else {
            continue;
        };
        if plane.normal.z < 0.0 {
            plane.normal = -plane.normal;
            plane.d = -plane.d;
        }
        if cos_max.is_some_and(|c| plane.normal.z < c) {
            continue;
        }
        valid += 1;
        let (a, b, c, d) = (plane.normal.x, plane.normal.y, plane.normal.z, plane.d);
        let score = xs
            .iter()
            .zip(ys.iter())
            .zip(zs.iter())
            .map(|((x, y), z)| u32::from((a * x + b * y + c * z + d).abs() <= inlier_m))
            .sum::<u32>() as usize;
        if best.is_none_or(|(_, s)| score > s) {
            best = Some((plane, score));
        }
    }
    let (plane, _) = best?;
    let inliers_of = |plane: &Plane, into: &mut Vec<u32>| {
        into.clear();
        into.extend((0..n as u32).filter(|&i| plane.distance(&points[i as usize]) <= inlier_m));
    };
    inliers_of(&plane, inliers);
    // Refine on the inliers, keep the refinement only if it still satisfies the tilt limit.
    let refined_plane = Plane::fit(points, inliers).map(|mut p| {
        if p.normal.z < 0.0 {
            p.normal = -p.normal;
            p.d = -p.d;
        }
        p
    });
    match refined_plane {
        Some(r) if cos_max.is_none_or(|c| r.normal.z >= c) => {
            inliers_of(&r, refined);
            if refined.len() >= inliers.len() {
                std::mem::swap(inliers, refined);
                return Some(r);
            }
            Some(plane)
        }
        _ => Some(plane),
    }
}

/// Points more than `margin` below the plane (the normal points up).
fn below(points: &[PointXYZI], plane: &Plane, margin: f32) -> usize {
    points
        .iter()
        .filter(|p| {
            plane.normal.x * p.x + plane.normal.y * p.y + plane.normal.z * p.z + plane.d < -margin
        })
        .count()
}

/// What ground removal did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GroundReport {
    pub planes: Vec<Plane>,
    pub removed: usize,
}

/// Buffers of ground removal, kept from scan to scan.
#[derive(Debug, Default)]
pub struct GroundScratch {
    kept: Vec<PointXYZI>,
    is_inlier: Vec<bool>,
    plane: PlaneScratch,
    /// The planes removed by the last call.
    pub planes: Vec<Plane>,
}

impl GroundScratch {
    /// Allocates (and touches) the buffers for clouds of up to `points` points.
    pub fn with_capacity(points: usize, max_planes: u32) -> Self {
        Self {
            kept: preallocated(points, PointXYZI::default()),
            is_inlier: preallocated(points, false),
            plane: PlaneScratch {
                xs: preallocated(SUBSAMPLE, 0.0),
                ys: preallocated(SUBSAMPLE, 0.0),
                zs: preallocated(SUBSAMPLE, 0.0),
                inliers: preallocated(points, 0),
                refined: preallocated(points, 0),
            },
            planes: Vec::with_capacity(max_planes as usize),
        }
    }
}

/// Removes ground planes one after the other until too few points remain, the best
/// plane is too small to be ground, or no horizontal plane is found repeatedly.
pub fn remove_ground_into(
    points: &[PointXYZI],
    params: &GroundParams,
    out: &mut Vec<PointXYZI>,
) -> GroundReport {
    let mut scratch = GroundScratch::default();
    let removed = remove_ground_with(points, params, &mut scratch, out);
    GroundReport {
        planes: scratch.planes,
        removed,
    }
}

/// As [`remove_ground_into`], reusing `scratch`; returns the number of points
/// removed and leaves the planes in `scratch.planes`.
pub fn remove_ground_with(
    points: &[PointXYZI],
    params: &GroundParams,
    scratch: &mut GroundScratch,
    out: &mut Vec<PointXYZI>,
) -> usize {
    out.clear();
    out.extend_from_slice(points);
    scratch.planes.clear();
    let total = points.len();
    let mut rng = Rng::new(params.seed);
    let (mut rejected, mut removed) = (0, 0);
    while (scratch.planes.len() as u32) < params.max_planes
        && out.len() as f32 > params.stop_fraction * total as f32
    {
        match fit_plane_with(
            out,
            params.inlier_m,
            params.iterations,
            Some(params.max_tilt_deg.to_radians()),
            &mut rng,
            &mut scratch.plane,
        ) {
            // Ground is the lowest surface: a horizontal plane with much below it is a
            // roof, a car top or a cross-arm, and it stops the search.
            Some(plane)
                if scratch.plane.inliers.len() as f32
                    >= params.min_plane_fraction * total as f32
                    && below(out, &plane, 2.0 * params.inlier_m) as f32
                        <= params.max_below_fraction * out.len() as f32 =>
            {
                let inliers = &scratch.plane.inliers;
                scratch.is_inlier.clear();
                scratch.is_inlier.resize(out.len(), false);
                for &i in inliers {
                    scratch.is_inlier[i as usize] = true;
                }
                scratch.kept.clear();
                scratch.kept.extend(
                    out.iter()
                        .zip(&scratch.is_inlier)
                        .filter(|(_, &g)| !g)
                        .map(|(p, _)| *p),
                );
                std::mem::swap(out, &mut scratch.kept);
                removed += inliers.len();
                scratch.planes.push(plane);
                rejected = 0;
            }
            Some(_) => break,
            None => {
                rejected += 1;
                if rejected >= params.max_rejected_planes {
                    break;
                }
            }
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat_scene(seed: u64) -> Vec<PointXYZI> {
        let mut rng = Rng::new(seed);
        let mut pts: Vec<PointXYZI> = (0..20_000)
            .map(|_| {
                PointXYZI::new(
                    rng.uniform() as f32 * 40.0 - 20.0,
                    rng.uniform() as f32 * 40.0 - 20.0,
                    0.05 * rng.normal() as f32 - 1.5,
                    0.0,
                )
            })
            .collect();
        // A wall that a plain RANSAC might pick, and a pole.
        pts.extend((0..8_000).map(|i| {
            PointXYZI::new(
                10.0,
                (i % 80) as f32 * 0.1,
                (i / 80) as f32 * 0.1 - 1.5,
                0.0,
            )
        }));
        pts.extend((0..300).map(|i| PointXYZI::new(3.0, 3.0, i as f32 * 0.03 - 1.5, 0.0)));
        pts
    }

    #[test]
    fn a_flat_scene_loses_its_ground_and_keeps_its_pole() {
        let pts = flat_scene(3);
        let mut out = Vec::new();
        let report = remove_ground_into(&pts, &GroundParams::default(), &mut out);
        assert_eq!(report.planes.len(), 1, "{report:?}");
        assert!(report.planes[0].normal.z > 0.999);
        // Only the pole's foot, within the inlier distance of the ground, goes.
        let pole = out
            .iter()
            .filter(|p| p.x == 3.0 && p.y == 3.0 && p.z > -0.9)
            .count();
        let pole_above = pts
            .iter()
            .filter(|p| p.x == 3.0 && p.y == 3.0 && p.z > -0.9)
            .count();
        assert_eq!(pole, pole_above, "pole kept");
        let wall = out.iter().filter(|p| p.x == 10.0).count();
        assert!(wall > 7_000, "wall kept: {wall}");
        assert!(out.len() < 9_000);
    }

    #[test]
    fn a_reused_scratch_gives_what_a_fresh_one_gives() {
        let params = GroundParams::default();
        let mut scratch = GroundScratch::with_capacity(10_000, params.max_planes);
        let mut out = Vec::new();
        for seed in [3, 4, 5] {
            let pts = flat_scene(seed);
            let removed = remove_ground_with(&pts, &params, &mut scratch, &mut out);
            let mut fresh = Vec::new();
            let report = remove_ground_into(&pts, &params, &mut fresh);
            assert_eq!(
                (out.as_slice(), removed),
                (fresh.as_slice(), report.removed)
            );
            assert_eq!(scratch.planes, report.planes);
            assert!(removed > 15_000, "seed {seed}: {removed}");
        }
    }
}
