//! Iterative closest point, constrained to the degrees of freedom a levelled UAV
//! needs: x, y, yaw (the method's), x, y, z, yaw, or all six for experiments.
//! Correspondences are nearest neighbours in 3D within a radius (an xy-only search
//! mixes the members stacked on a lattice tower). The point-to-point step is
//! closed-form (2D Kabsch for yaw, Umeyama/SVD for 6 DOF); point-to-plane is a
//! Gauss-Newton step weighted by each target point's local structure.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{
    Isometry3, Matrix3, Matrix3x6, Matrix6, Point3, Rotation3, Translation3, UnitQuaternion,
    Vector3, Vector6,
};

use super::nearest::{Lookup, NearestGrid};
use crate::invalid::{self, Invalid};
use crate::msg::PointXYZI;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Dof {
    /// x, y and yaw (z, roll and pitch stay at the initial guess).
    XyYaw,
    /// x, y, z and yaw.
    XyzYaw,
    /// Full rigid transform.
    Full,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Metric {
    PointToPoint,
    PointToPlane,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct IcpParams {
    pub dof: Dof,
    pub metric: Metric,
    pub max_iterations: u32,
    /// Correspondences farther apart than this are not used, m.
    pub max_correspondence_m: f32,
    /// Converged when one iteration moves less than this, m ...
    pub translation_epsilon_m: f64,
    /// ... and turns less than this, rad.
    pub rotation_epsilon_rad: f64,
    /// Each target point keeps only the nearest of the source points paired with
    /// it: source points the target lacks (beyond the edge of a partial model)
    /// pair with its edge points, and would pull the fit across that edge.
    pub one_pair_per_target: bool,
}

impl Default for IcpParams {
    fn default() -> Self {
        Self {
            dof: Dof::XyYaw,
            metric: Metric::PointToPoint,
            max_iterations: 50,
            max_correspondence_m: 1.0,
            translation_epsilon_m: 1e-4,
            rotation_epsilon_rad: 1e-4,
            one_pair_per_target: false,
        }
    }
}

impl IcpParams {
    pub fn validate(&self) -> Result<(), Invalid> {
        invalid::positive("max_correspondence_m", self.max_correspondence_m)?;
        invalid::at_least("max_iterations", self.max_iterations, 1)?;
        invalid::non_negative("translation_epsilon_m", self.translation_epsilon_m)?;
        invalid::non_negative("rotation_epsilon_rad", self.rotation_epsilon_rad)
    }
}

/// The cloud aligned to: a k-d tree and, per point, a weight matrix from its local
/// shape (the plane normal for surfaces, the two directions across a thin member).
pub struct IcpTarget {
    points: Vec<[f32; 3]>,
    tree: ImmutableKdTree<f32, 3>,
    /// Lookups within [`GRID_REACH_M`]; the tree answers wider radii and clouds
    /// too large for a grid.
    grid: Option<NearestGrid>,
    weights: Vec<Matrix3<f64>>,
    /// Squared half distance from each point to its nearest other point: any
    /// location that close to the point has it as its nearest target point.
    clearance2: Vec<f64>,
}

/// Share of the cross-directions kept in a weight matrix, so that no direction is
/// entirely free and the normal equations stay regular.
const WEIGHT_FLOOR: f64 = 0.05;

/// Reach of the nearest-neighbour grid, m: the default coarse radius of the tower
/// search, so every correspondence of the default pipeline is a grid lookup.
pub const GRID_REACH_M: f32 = 3.0;

impl IcpTarget {
    /// `None` for an empty cloud or one with non-finite points.
    pub fn new(points: &[PointXYZI], neighbours: usize) -> Option<Self> {
        if points.is_empty() || points.iter().any(|p| !p.is_finite()) {
            return None;
        }
        let points: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
        let tree = ImmutableKdTree::<f32, 3>::new_from_slice(&points).ok()?;
        let k = std::num::NonZero::new(neighbours.clamp(3, points.len().max(3)))?;
        let (weights, clearance2) = points
            .iter()
            .enumerate()
            .map(|(i, q)| {
                let nb = tree
                    .query(q)
                    .nearest_n::<SquaredEuclidean<f32>>(k)
                    .execute();
                let other = nb
                    .iter()
                    .filter(|n| n.item as usize != i)
                    .map(|n| n.distance as f64)
                    .fold(f64::INFINITY, f64::min);
                (
                    local_weight(nb.iter().map(|n| points[n.item as usize])),
                    // f32 distances: a hair less, so a tie is never taken as a win.
                    other / 4.0 * (1.0 - 1e-5),
                )
            })
            .unzip();
        let grid = NearestGrid::new(&points, &tree, GRID_REACH_M);
        Some(Self {
            points,
            tree,
            grid,
            weights,
            clearance2,
        })
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The target point nearest `p` and its squared distance, when within the
    /// squared radius `r2`.
    pub fn nearest(&self, p: &[f32; 3], r2: f32) -> Option<(usize, f32)> {
        let j = self.nearest_within(p, r2)?;
        let q = self.points[j];
        let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2);
        (d2 <= r2).then_some((j, d2))
    }

    /// The target points, as built.
    pub fn points(&self) -> &[[f32; 3]] {
        &self.points
    }

    /// The nearest target point of `p`, when one may be within squared radius
    /// `r2` (a farther one may be returned too).
    fn nearest_within(&self, p: &[f32; 3], r2: f32) -> Option<usize> {
        match &self.grid {
            Some(grid) if grid.covers(r2) => match grid.nearest(&self.points, p) {
                Lookup::Nearest(j, _) => Some(j),
                Lookup::Beyond => None,
            },
            _ => {
                let nn = self
                    .tree
                    .query(p)
                    .nearest_one::<SquaredEuclidean<f32>>()
                    .execute();
                Some(nn.item as usize)
            }
        }
    }
}

/// Weight of a residual at a point whose neighbourhood is `nb`: a plane constrains
/// its normal, a line (a thin member) the two directions across it.
fn local_weight(nb: impl Iterator<Item = [f32; 3]>) -> Matrix3<f64> {
    let pts: Vec<Vector3<f64>> = nb
        .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    let n = pts.len() as f64;
    let mean = pts.iter().sum::<Vector3<f64>>() / n;
    let cov = pts
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum::<Matrix3<f64>>()
        / n;
    let eig = cov.symmetric_eigen();
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let l = order.map(|i| eig.eigenvalues[i].max(0.0));
    let e = order.map(|i| eig.eigenvectors.column(i).into_owned());
    let proj = |v: &Vector3<f64>| v * v.transpose();
    if l[0] <= 0.0 {
        Matrix3::identity()
    } else if l[1] < 0.1 * l[0] {
        // Line-like: free along the member, constrained across it.
        proj(&e[1]) + proj(&e[2]) + WEIGHT_FLOOR * proj(&e[0])
    } else {
        proj(&e[2]) + WEIGHT_FLOOR * (proj(&e[0]) + proj(&e[1]))
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IcpResult {
    /// Maps source points onto the target.
    pub transform: Isometry3<f64>,
    pub iterations: u32,
    /// The last step was below both epsilons (reaching max_iterations is not).
    pub converged: bool,
    /// Mean squared distance of the inlier correspondences, m² (PCL's fitness score
    /// restricted to the correspondence radius).
    pub fitness_m2: f64,
    pub inliers: usize,
    /// Inliers over source points.
    pub inlier_fraction: f64,
    /// Information (inverse covariance up to the residual variance) of x, y, yaw of
    /// a left perturbation of `transform`, from the target's local structure.
    pub information_xy_yaw: Matrix3<f64>,
}

/// The working buffers of [`align_with`]: a caller that aligns every scan keeps
/// one, and its steady state allocates nothing.
#[derive(Debug, Default)]
pub struct IcpScratch {
    src: Vec<Vector3<f64>>,
    pairs: Vec<(Vector3<f64>, usize)>,
    last: Vec<Option<usize>>,
    /// Per target point, the squared distance and pair index of its nearest source
    /// point (`one_pair_per_target`); unclaimed between calls.
    best: Vec<(f64, usize)>,
}

/// Aligns `source` to `target` starting from `init`.
pub fn align(
    source: &[PointXYZI],
    target: &IcpTarget,
    init: &Isometry3<f64>,
    params: &IcpParams,
) -> IcpResult {
    align_with(source, target, init, params, &mut IcpScratch::default())
}

/// [`align`] in the buffers of `scratch`.
pub fn align_with(
    source: &[PointXYZI],
    target: &IcpTarget,
    init: &Isometry3<f64>,
    params: &IcpParams,
    scratch: &mut IcpScratch,
) -> IcpResult {
    let r2 = params.max_correspondence_m * params.max_correspondence_m;
    let IcpScratch {
        src,
        pairs,
        last,
        best,
    } = scratch;
    src.clear();
    src.extend(
        source
            .iter()
            .filter(|p| p.is_finite())
            .map(|p| Vector3::new(p.x as f64, p.y as f64, p.z as f64)),
    );
    last.clear();
    last.resize(src.len(), None);
    let mut transform = *init;
    let mut iterations = 0;
    let mut converged = false;
    while iterations < params.max_iterations {
        iterations += 1;
        correspondences(src, target, &transform, r2, last, pairs);
        if params.one_pair_per_target {
            keep_nearest_per_target(pairs, target, best);
        }
        let step = match (params.metric, params.dof) {
            (Metric::PointToPoint, Dof::Full) => umeyama_step(pairs, target),
            (Metric::PointToPoint, dof) => kabsch_2d_step(pairs, target, dof == Dof::XyzYaw),
            (Metric::PointToPlane, dof) => gauss_newton_step(pairs, target, dof),
        };
        let Some(step) = step else { break };
        transform = step * transform;
        if step.translation.vector.norm() < params.translation_epsilon_m
            && step.rotation.angle() < params.rotation_epsilon_rad
        {
            converged = true;
            break;
        }
    }
    correspondences(src, target, &transform, r2, last, pairs);
    if params.one_pair_per_target {
        keep_nearest_per_target(pairs, target, best);
    }
    let sq: f64 = pairs
        .iter()
        .map(|(p, j)| (p - target_point(target, *j)).norm_squared())
        .sum();
    let inliers = pairs.len();
    let (h, _) = normal_equations(pairs, target);
    let idx = free(Dof::XyYaw);
    let information = Matrix3::from_fn(|r, c| h[(idx[r], idx[c])]);
    IcpResult {
        transform,
        iterations,
        converged,
        fitness_m2: if inliers > 0 {
            sq / inliers as f64
        } else {
            f64::MAX
        },
        inliers,
        inlier_fraction: if src.is_empty() {
            0.0
        } else {
            inliers as f64 / src.len() as f64
        },
        information_xy_yaw: information,
    }
}

fn target_point(target: &IcpTarget, j: usize) -> Vector3<f64> {
    let q = target.points[j];
    Vector3::new(q[0] as f64, q[1] as f64, q[2] as f64)
}

/// Transformed source points paired with their nearest target point within the
/// radius. `last` holds each source point's previous nearest target point: while
/// the point stays within that target point's clearance (half the distance to
/// its own nearest neighbour in the target), no other target point can be
/// nearer, so it is kept without a search. Late iterations, which move little,
/// search much less; the pairs are the same as searching every time.
fn correspondences(
    src: &[Vector3<f64>],
    target: &IcpTarget,
    transform: &Isometry3<f64>,
    r2: f32,
    last: &mut [Option<usize>],
    pairs: &mut Vec<(Vector3<f64>, usize)>,
) {
    pairs.clear();
    for (s, last) in src.iter().zip(last.iter_mut()) {
        let p = (transform * Point3::from(*s)).coords;
        let kept = last.and_then(|j| {
            let d2 = (p - target_point(target, j)).norm_squared();
            (d2 < target.clearance2[j]).then_some((j, d2))
        });
        let (j, d2) = match kept {
            Some(found) => found,
            None => {
                *last = target.nearest_within(&[p.x as f32, p.y as f32, p.z as f32], r2);
                let Some(j) = *last else { continue };
                (j, (p - target_point(target, j)).norm_squared())
            }
        };
        if d2 <= r2 as f64 {
            pairs.push((p, j));
        }
    }
}

/// Drops every pair but the nearest of each target point's. `best` is left
/// unclaimed as found (every slot a pair claimed is reset), so a refinement pays
/// per pair, not per target point, each iteration.
fn keep_nearest_per_target(
    pairs: &mut Vec<(Vector3<f64>, usize)>,
    target: &IcpTarget,
    best: &mut Vec<(f64, usize)>,
) {
    const UNCLAIMED: (f64, usize) = (f64::INFINITY, usize::MAX);
    if best.len() < target.len() {
        best.resize(target.len(), UNCLAIMED);
    }
    for (i, (p, j)) in pairs.iter().enumerate() {
        let d2 = (p - target_point(target, *j)).norm_squared();
        if d2 < best[*j].0 {
            best[*j] = (d2, i);
        }
    }
    let mut i = 0;
    pairs.retain(|(_, j)| {
        let kept = best[*j].1 == i;
        i += 1;
        kept
    });
    // Each claimed slot has exactly one pair left to find it by.
    for (_, j) in pairs.iter() {
        best[*j] = UNCLAIMED;
    }
}

/// Centroids of the paired source and target points and their cross-covariance
/// H = sum (p - p_mean)(q - q_mean)^T; `None` below three pairs.
fn cross_covariance(
    pairs: &[(Vector3<f64>, usize)],
    target: &IcpTarget,
) -> Option<(Vector3<f64>, Vector3<f64>, Matrix3<f64>)> {
    if pairs.len() < 3 {
        return None;
    }
    let n = pairs.len() as f64;
    let (mut ps, mut qs) = (Vector3::zeros(), Vector3::zeros());
    for (p, j) in pairs {
        ps += p;
        qs += target_point(target, *j);
    }
    let (pm, qm) = (ps / n, qs / n);
    let mut h = Matrix3::zeros();
    for (p, j) in pairs {
        h += (p - pm) * (target_point(target, *j) - qm).transpose();
    }
    Some((pm, qm, h))
}

/// Closed-form x, y, yaw step (PCL's TransformationEstimation2D), with the mean z
/// offset too when `with_z`.
fn kabsch_2d_step(
    pairs: &[(Vector3<f64>, usize)],
    target: &IcpTarget,
    with_z: bool,
) -> Option<Isometry3<f64>> {
    let (pm, qm, h) = cross_covariance(pairs, target)?;
    let theta = (h[(0, 1)] - h[(1, 0)]).atan2(h[(0, 0)] + h[(1, 1)]);
    let (s, c) = theta.sin_cos();
    let t = Vector3::new(
        qm.x - (c * pm.x - s * pm.y),
        qm.y - (s * pm.x + c * pm.y),
        if with_z { qm.z - pm.z } else { 0.0 },
    );
    Some(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta),
    ))
}

/// Closed-form rigid step (Umeyama 1991 without scale; PCL's TransformationEstimationSVD).
fn umeyama_step(pairs: &[(Vector3<f64>, usize)], target: &IcpTarget) -> Option<Isometry3<f64>> {
    let (pm, qm, h) = cross_covariance(pairs, target)?;
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let mut r = v_t.transpose() * u.transpose();
    if r.determinant() < 0.0 {
        let mut v = v_t.transpose();
        v.column_mut(2).neg_mut();
        r = v * u.transpose();
    }
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let t = qm - rot * pm;
    Some(Isometry3::from_parts(Translation3::from(t), rot))
}

/// d(point)/d(tx, ty, tz, rx, ry, rz) of a left perturbation (translation, then a
/// small rotation about the origin).
fn jacobian(p: &Vector3<f64>) -> Matrix3x6<f64> {
    Matrix3x6::new(
        1.0, 0.0, 0.0, 0.0, p.z, -p.y, //
        0.0, 1.0, 0.0, -p.z, 0.0, p.x, //
        0.0, 0.0, 1.0, p.y, -p.x, 0.0,
    )
}

/// Indices of the free parameters among (tx, ty, tz, rx, ry, rz).
fn free(dof: Dof) -> &'static [usize] {
    match dof {
        Dof::XyYaw => &[0, 1, 5],
        Dof::XyzYaw => &[0, 1, 2, 5],
        Dof::Full => &[0, 1, 2, 3, 4, 5],
    }
}

/// The structure-weighted normal equations over all six parameters.
fn normal_equations(
    pairs: &[(Vector3<f64>, usize)],
    target: &IcpTarget,
) -> (Matrix6<f64>, Vector6<f64>) {
    let mut h = Matrix6::zeros();
    let mut g = Vector6::zeros();
    for (p, j) in pairs {
        let jac = jacobian(p);
        let jtw = jac.transpose() * target.weights[*j];
        h += jtw * jac;
        g += jtw * (p - target_point(target, *j));
    }
    (h, g)
}

/// One Gauss-Newton step of the structure-weighted point-to-plane cost.
fn gauss_newton_step(
    pairs: &[(Vector3<f64>, usize)],
    target: &IcpTarget,
    dof: Dof,
) -> Option<Isometry3<f64>> {
    let idx = free(dof);
    if pairs.len() < idx.len() {
        return None;
    }
    let (mut h, mut g) = normal_equations(pairs, target);
    // The fixed parameters' rows and columns become identity with a zero gradient:
    // the same solution as the reduced system, without a matrix on the heap.
    for i in (0..6).filter(|i| !idx.contains(i)) {
        h.row_mut(i).fill(0.0);
        h.column_mut(i).fill(0.0);
        h[(i, i)] = 1.0;
        g[i] = 0.0;
    }
    let delta = h.cholesky()?.solve(&-g);
    Some(Isometry3::from_parts(
        Translation3::new(delta[0], delta[1], delta[2]),
        UnitQuaternion::from_scaled_axis(Vector3::new(delta[3], delta[4], delta[5])),
    ))
}

/// Rotation about z by `yaw` and a translation: the pose of a levelled frame.
pub fn xy_yaw(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    )
}

/// The yaw of a (nearly levelled) transform, rad.
pub fn yaw_of(t: &Isometry3<f64>) -> f64 {
    t.rotation.euler_angles().2
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two walls and a post, sampled at random: enough structure for x, y and yaw.
    fn scene() -> Vec<PointXYZI> {
        let mut rng = crate::noise::Rng::new(3);
        let mut pts = Vec::new();
        for _ in 0..400 {
            let (a, z) = (rng.uniform() as f32 * 4.0, rng.uniform() as f32 * 2.0);
            pts.push(PointXYZI::new(a, 0.0, z, 0.0));
            pts.push(PointXYZI::new(0.0, a * 0.7, z, 0.0));
            let phi = rng.uniform() as f32 * std::f32::consts::TAU;
            pts.push(PointXYZI::new(
                2.0 + 0.2 * phi.cos(),
                1.5 + 0.2 * phi.sin(),
                z,
                0.0,
            ));
        }
        pts
    }

    /// The kept nearest points are the ones a fresh search finds, along a path of
    /// shrinking steps as an ICP run takes them.
    #[test]
    fn kept_correspondences_equal_a_fresh_search() {
        let scene = scene();
        // A sparse model of a dense scan, as a tower model is.
        let model: Vec<PointXYZI> = scene.iter().step_by(6).copied().collect();
        let target = IcpTarget::new(&model, 10).unwrap();
        let mut rng = crate::noise::Rng::new(9);
        let src: Vec<Vector3<f64>> = (0..600)
            .map(|_| {
                let p = scene[(rng.next_u64() % scene.len() as u64) as usize];
                Vector3::new(p.x as f64, p.y as f64, p.z as f64)
                    + Vector3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01
            })
            .collect();
        let mut last = vec![None; src.len()];
        let (mut kept, mut fresh) = (Vec::new(), Vec::new());
        let mut skipped = 0;
        for k in 0..30 {
            let step = 0.5f64.powi(k / 3);
            let t = xy_yaw(0.4 * step, -0.3 * step, 0.0, 0.2 * step);
            // Searches the clearance will save in this call.
            skipped += src
                .iter()
                .zip(&last)
                .filter(|(s, j)| {
                    j.is_some_and(|j| {
                        let p = (t * Point3::from(**s)).coords;
                        (p - target_point(&target, j)).norm_squared() < target.clearance2[j]
                    })
                })
                .count();
            correspondences(&src, &target, &t, 0.25, &mut last, &mut kept);
            correspondences(
                &src,
                &target,
                &t,
                0.25,
                &mut vec![None; src.len()],
                &mut fresh,
            );
            assert_eq!(kept, fresh, "iteration {k}");
        }
        // Some searches are skipped here (about 12 %: scattered points sit about
        // half a model spacing from the model); on real towers the icp stage halves
        // its time (benches/perception.rs).
        assert!(
            skipped > 600 * 30 / 20,
            "{skipped} of {} searches skipped",
            600 * 30
        );
    }

    /// A model of part of a scene, and a scan of all of it: the scan points
    /// beyond the model's edge pull a fit across that edge, unless each model point
    /// takes only its nearest scan point.
    #[test]
    fn one_pair_per_target_holds_a_partial_model_in_place() {
        let scene = scene();
        // Point to point: the pull along the wall is not hidden by the normals.
        let model: Vec<PointXYZI> = scene.iter().filter(|p| p.x > 1.0).copied().collect();
        let target = IcpTarget::new(&model, 10).unwrap();
        let truth = xy_yaw(0.05, -0.04, 0.0, 0.02);
        let source = moved(&scene, &truth.inverse());
        let error = |one_pair_per_target| {
            let params = IcpParams {
                metric: Metric::PointToPoint,
                max_correspondence_m: 0.35,
                one_pair_per_target,
                ..Default::default()
            };
            let r = align(&source, &target, &Isometry3::identity(), &params);
            (r.transform.inverse() * truth).translation.vector.norm()
        };
        let (all, one) = (error(false), error(true));
        eprintln!("partial model: {all:.4} m with every pair, {one:.4} m with one per model point");
        assert!(all > 0.01 && one < 0.1 * all, "{one} against {all}");
    }

    fn moved(points: &[PointXYZI], t: &Isometry3<f64>) -> Vec<PointXYZI> {
        points
            .iter()
            .map(|p| {
                let q = t * Point3::new(p.x as f64, p.y as f64, p.z as f64);
                PointXYZI::new(q.x as f32, q.y as f32, q.z as f32, 0.0)
            })
            .collect()
    }

    #[test]
    fn every_mode_recovers_a_small_xy_yaw_offset() {
        let target_pts = scene();
        let target = IcpTarget::new(&target_pts, 10).unwrap();
        let truth = xy_yaw(0.2, -0.15, 0.0, 0.06);
        let source = moved(&target_pts, &truth.inverse());
        for metric in [Metric::PointToPoint, Metric::PointToPlane] {
            for dof in [Dof::XyYaw, Dof::XyzYaw, Dof::Full] {
                let r = align(
                    &source,
                    &target,
                    &Isometry3::identity(),
                    &IcpParams {
                        dof,
                        metric,
                        ..Default::default()
                    },
                );
                let err = r.transform.inverse() * truth;
                assert!(
                    err.translation.vector.norm() < 1e-3 && err.rotation.angle() < 1e-3,
                    "{metric:?} {dof:?}: {err:?}"
                );
                assert!(r.converged && r.fitness_m2 < 1e-6 && r.inlier_fraction > 0.99);
            }
        }
    }

    #[test]
    fn xy_yaw_mode_keeps_z_where_it_started() {
        let target_pts = scene();
        let target = IcpTarget::new(&target_pts, 10).unwrap();
        let source = moved(&target_pts, &xy_yaw(0.1, 0.1, 0.3, 0.0));
        let r = align(
            &source,
            &target,
            &Isometry3::identity(),
            &IcpParams::default(),
        );
        assert_eq!(r.transform.translation.z, 0.0);
    }

    #[test]
    fn a_wall_alone_leaves_its_direction_unconstrained_in_the_information() {
        let wall: Vec<PointXYZI> = (0..400)
            .map(|i| PointXYZI::new((i % 40) as f32 * 0.1, 0.0, (i / 40) as f32 * 0.2, 0.0))
            .collect();
        let target = IcpTarget::new(&wall, 10).unwrap();
        let r = align(
            &wall,
            &target,
            &Isometry3::identity(),
            &IcpParams::default(),
        );
        // Across the wall (y) is constrained far better than along it (x).
        let info = r.information_xy_yaw;
        assert!(info[(1, 1)] > 10.0 * info[(0, 0)], "{info}");
    }

    #[test]
    fn no_target_from_nothing_or_nan() {
        assert!(IcpTarget::new(&[], 10).is_none());
        assert!(IcpTarget::new(&[PointXYZI::new(f32::NAN, 0.0, 0.0, 0.0)], 10).is_none());
    }
}
