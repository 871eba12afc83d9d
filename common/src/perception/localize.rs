//! From a tower cluster to an absolute UAV fix: align the cluster (levelled sensor
//! frame) to the map tower's model, gate the fit, and turn it into a position and
//! heading in the world frame. With T the fitted transform (sensor -> tower frame,
//! rotation theta, translation t), the sensor sits at t in the tower frame, so
//! x_abs = x_tower + R(yaw_tower) t and heading = yaw_tower + theta; this is the
//! original method's x_abs = x_tower - R(heading)(x_icp + x_centroid) written for
//! the inverse transform. The symmetric headings are resolved towards the prior.

use std::f64::consts::TAU;

use nalgebra::{Isometry3, Matrix3, Point3, Vector3};

use super::explained::{explained, Explained};
use super::icp::{align_with, xy_yaw, yaw_of, IcpParams, IcpResult, IcpScratch, Metric};
use super::tower_map::{MapTower, TowerModel};
use crate::angle::wrap;
use crate::invalid::{self, Invalid};
use crate::msg::{FixStatus, PointXYZI, Pose};

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalizeParams {
    /// The final alignment (its radius is the inlier radius of the fitness).
    pub icp: IcpParams,
    /// Radius of the coarse alignment from each start, m.
    pub coarse_correspondence_m: f32,
    pub coarse_iterations: u32,
    /// Starting yaws per symmetry period when no recent fix of the tower exists.
    pub yaw_starts: u32,
    /// For a model without symmetry, whose starts go all round, the coarse
    /// alignments within this share of the most inliers are as good, and the one
    /// whose heading is nearest the prior's is taken: a model of one side of a
    /// twofold symmetric tower fits it turned by 180 deg as well, which a prior
    /// even 60 deg off tells apart. A symmetric model's starts span one period,
    /// where alignments this close are not copies of each other, and a compass
    /// 60 deg off would pick the wrong one (`scenarios/heading_hold.toml`).
    pub start_tie_share: f64,
    /// Source points used by the coarse alignment and in all (subsampled evenly).
    pub coarse_points: usize,
    pub max_points: usize,
    /// The final alignment and its gates take only the cluster points within this
    /// distance of the model's profile where the coarse alignment puts it
    /// (`profile.rs`): vegetation at the base, a tree beside the tower and
    /// conductors beyond the arms are not the model's to explain, m.
    pub profile_margin_m: f32,
    /// The gated fit is refined with correspondences only this near, m (0: not
    /// refined). Its gates keep the final radius, but the pose is the refined
    /// one: a conductor that leaves a tower's arm lies within a metre of the arm
    /// in the model, and pulls the fit a few tenths of a degree towards it,
    /// decimetres at the sensor (real towers, model without the conductors).
    /// A fit that passed on the model's side (`min_model_coverage`) refines with
    /// one pair per model point: the cluster points beyond a partial model's edge
    /// would pull it across (real towers, one-side model: worst fix 0.51 -> 0.24 m).
    pub refine_correspondence_m: f32,
    /// Fewer cluster points give no fix: a few rings of a distant tower fit anywhere.
    pub min_points: usize,
    /// Rejected above this mean squared inlier distance, m², or above
    /// `fitness_per_spacing2` times the square of the model's point spacing when
    /// that is more: a perfect scan of a tower scores about 0.4 of it against a
    /// model thinned by voxels (measured on the real towers), and a large tower's
    /// model is sparser than a small one's.
    pub max_fitness_m2: f64,
    pub fitness_per_spacing2: f64,
    /// Rejected below this share of cluster points near the model.
    pub min_inlier_fraction: f64,
    /// A fit those two gates turn down still passes when it explains this share
    /// of the model's points in the cluster's height span (`explained.rs`) ...
    pub min_model_coverage: f64,
    /// ... at a mean squared distance within this share of the fitness gate: a
    /// model of one side of a tower, or one without the conductors a scan holds,
    /// is not to blame for the points it lacks (0.66-0.90 of the points of a
    /// one-side model of the real towers explained, at 0.003-0.039 m² on most
    /// views: 107 of 112 pass at 0.5 of the 0.08 m² gate, 111 at 0.75; a pole
    /// model on a tree stand of TS40K 0.31-0.83, at 0.108-0.273 m²).
    pub model_fitness_share: f64,
    /// Rejected when the fix is farther than this from the prior position, m.
    pub max_jump_m: f64,
    /// Rejected when the fit leaves a horizontal direction this uncertain (1 sigma,
    /// m): a few rings of a distant tower slide along it. A pole's position-only
    /// fix is known to about a metre; `launch.toml` asks 0.5 m of an OS0-128's
    /// fixes in flight, where a tall tower seen from 30 m gives fixes whose
    /// heading, times that lever arm, puts them a metre off.
    pub max_sigma_m: f64,
    /// A fix whose heading is known no better than this (1 sigma, deg) gives its
    /// position only, the heading marked unknown: a pole's few cross-arm points
    /// turn it by degrees (3 deg on TS40K's poles; 0.9-1.9 on the real lattice
    /// towers).
    pub max_heading_sigma_deg: f64,
    /// Residual standard deviation never taken below this, m (model error).
    pub residual_floor_m: f64,
    /// Neighbouring points are not independent: inflates the covariance.
    pub covariance_scale: f64,
    /// Aligned points beyond this many are not more independent evidence (the
    /// errors of a scanned tower are the model's and the scan's, shared by
    /// neighbours): the covariance is that of this many.
    pub independent_points: usize,
}

impl Default for LocalizeParams {
    fn default() -> Self {
        Self {
            // As launch.toml says why.
            icp: IcpParams {
                metric: Metric::PointToPlane,
                ..IcpParams::default()
            },
            coarse_correspondence_m: 3.0,
            coarse_iterations: 15,
            yaw_starts: 4,
            start_tie_share: 0.25,
            coarse_points: 200,
            max_points: 3000,
            profile_margin_m: 1.0,
            refine_correspondence_m: 0.35,
            min_points: 80,
            max_fitness_m2: 0.08,
            fitness_per_spacing2: 0.65,
            min_inlier_fraction: 0.6,
            min_model_coverage: 0.6,
            model_fitness_share: 0.75,
            max_jump_m: 25.0,
            max_sigma_m: 1.5,
            max_heading_sigma_deg: 2.5,
            residual_floor_m: 0.05,
            covariance_scale: 20.0,
            independent_points: 1500,
        }
    }
}

impl LocalizeParams {
    pub fn validate(&self) -> Result<(), Invalid> {
        self.icp.validate().map_err(|e| e.under("icp"))?;
        invalid::at_least("yaw_starts", self.yaw_starts, 1)?;
        invalid::within("start_tie_share", self.start_tie_share, 0.0..=1.0)?;
        invalid::within("min_model_coverage", self.min_model_coverage, 0.0..=1.0)?;
        invalid::non_negative("model_fitness_share", self.model_fitness_share)?;
        invalid::at_least("coarse_points", self.coarse_points, 3)?;
        invalid::at_least("max_points", self.max_points, 3)?;
        invalid::positive("coarse_correspondence_m", self.coarse_correspondence_m)?;
        invalid::non_negative("refine_correspondence_m", self.refine_correspondence_m)?;
        invalid::non_negative("profile_margin_m", self.profile_margin_m)
    }
}

/// Where the tower was last seen, to start the next alignment there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// Fix minus prior: position (world) and heading offsets.
    pub offset: [f64; 3],
    pub heading_offset: f64,
}

/// Why a fit gave no fix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejection {
    TooFewPoints,
    Fitness,
    Inliers,
    Jump,
    Unconstrained,
}

impl From<Rejection> for FixStatus {
    fn from(why: Rejection) -> Self {
        match why {
            Rejection::TooFewPoints => FixStatus::TooFewPoints,
            Rejection::Fitness => FixStatus::Fitness,
            Rejection::Inliers => FixStatus::Inliers,
            Rejection::Jump => FixStatus::Jump,
            Rejection::Unconstrained => FixStatus::Unconstrained,
        }
    }
}

impl Rejection {
    pub fn as_str(self) -> &'static str {
        match self {
            Rejection::TooFewPoints => "too few points",
            Rejection::Fitness => "fitness above threshold",
            Rejection::Inliers => "too few inliers",
            Rejection::Jump => "too far from the prior",
            Rejection::Unconstrained => "position poorly constrained",
        }
    }
}

/// A tower fix in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Fix {
    pub position: [f64; 3],
    pub heading: f64,
    /// Row-major covariance of (x, y, heading).
    pub covariance: [f64; 9],
    /// Spacing of the symmetric heading candidates, rad; 0 when the heading is
    /// unknown (a position-only fix: `heading` is the fit's, not to be used).
    pub heading_ambiguity: f64,
}

impl Fix {
    pub fn heading_known(&self) -> bool {
        self.heading_ambiguity > 0.0
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    pub icp: Option<IcpResult>,
    /// How much of the model the fit explains, when the cluster-side gates
    /// turned it down.
    pub explained: Option<Explained>,
    pub result: Result<Fix, Rejection>,
    /// Alignments run (starts plus the final one).
    pub alignments: u32,
}

/// Evenly spaced subset of at most `n` points, into `out`.
fn subsample_into(points: &[PointXYZI], n: usize, out: &mut Vec<PointXYZI>) {
    let step = points.len().div_ceil(n.max(1)).max(1);
    out.clear();
    out.extend(points.iter().step_by(step).copied());
}

/// The working buffers of [`localize`], kept by its caller across scans.
#[derive(Debug, Default)]
pub struct LocalizeScratch {
    source: Vec<PointXYZI>,
    coarse: Vec<PointXYZI>,
    inside: Vec<PointXYZI>,
    starts: Vec<Isometry3<f64>>,
    /// Each start's coarse alignment and its inliers at the final radius.
    fits: Vec<(Isometry3<f64>, usize)>,
    icp: IcpScratch,
    nearest: Vec<f32>,
}

/// Aligns `cluster` (levelled sensor frame, prior pose `prior`) to `tower`.
pub fn localize(
    cluster: &[PointXYZI],
    prior: &Pose,
    tower: &MapTower,
    model: &TowerModel,
    track: Option<&Track>,
    params: &LocalizeParams,
    scratch: &mut LocalizeScratch,
) -> Outcome {
    let LocalizeScratch {
        source,
        coarse,
        inside,
        starts,
        fits,
        icp,
        nearest,
    } = scratch;
    if cluster.len() < params.min_points.max(10) {
        return Outcome {
            icp: None,
            explained: None,
            result: Err(Rejection::TooFewPoints),
            alignments: 0,
        };
    }
    subsample_into(cluster, params.max_points, source);
    let [tx, ty, tz] = tower.position;
    let psi = tower.yaw;
    // The sensor's height in the tower frame: 3-DOF keeps it.
    let z0 = prior.z - tz;
    let start = |x_world: f64, y_world: f64, heading: f64| {
        let (s, c) = (-psi).sin_cos();
        let (dx, dy) = (x_world - tx, y_world - ty);
        xy_yaw(c * dx - s * dy, s * dx + c * dy, z0, heading - psi)
    };
    starts.clear();
    if let Some(t) = track {
        starts.push(start(
            prior.x + t.offset[0],
            prior.y + t.offset[1],
            prior.yaw + t.heading_offset,
        ));
    } else {
        // From the cluster centroid: yaws over one symmetry period.
        let n = source.len() as f64;
        let cx = source.iter().map(|p| p.x as f64).sum::<f64>() / n;
        let cy = source.iter().map(|p| p.y as f64).sum::<f64>() / n;
        let period = TAU / model.symmetry as f64;
        for k in 0..params.yaw_starts {
            let theta = prior.yaw - psi + k as f64 * period / params.yaw_starts as f64;
            let (s, c) = theta.sin_cos();
            starts.push(xy_yaw(-(c * cx - s * cy), -(s * cx + c * cy), z0, theta));
        }
    }
    subsample_into(source, params.coarse_points, coarse);
    let coarse_params = IcpParams {
        max_correspondence_m: params.coarse_correspondence_m,
        max_iterations: params.coarse_iterations,
        ..params.icp
    };
    let score_params = IcpParams {
        max_iterations: 1,
        ..params.icp
    };
    let mut alignments = 0;
    fits.clear();
    fits.extend(starts.iter().map(|init| {
        alignments += 1;
        let r = align_with(coarse, &model.target, init, &coarse_params, icp);
        // Judge every start at the final radius: the coarse one is forgiving.
        let s = align_with(coarse, &model.target, &r.transform, &score_params, icp);
        (r.transform, s.inliers)
    }));
    let best = if model.symmetry == 1 {
        let most = fits.iter().map(|(_, n)| *n).max().unwrap_or(0) as f64;
        let off_prior = |t: &Isometry3<f64>| wrap(prior.yaw - (psi + yaw_of(t))).abs();
        fits.iter()
            .filter(|(_, n)| *n as f64 >= most * (1.0 - params.start_tie_share))
            .min_by(|a, b| off_prior(&a.0).total_cmp(&off_prior(&b.0)))
    } else {
        fits.iter().max_by_key(|(_, n)| *n)
    }
    .map(|(t, _)| *t)
    .unwrap_or_else(Isometry3::identity);
    // Of the symmetric alignments, start the final one from the one whose heading
    // is nearest the prior's: a real tower's symmetry axis is not exactly at its
    // base centre, so turning the position afterwards would put it off by twice
    // that distance, while the final alignment from there settles on the offset.
    let period = TAU / model.symmetry as f64;
    let k = (wrap(prior.yaw - (psi + yaw_of(&best))) / period).round();
    let best = if k == 0.0 {
        best
    } else {
        xy_yaw(0.0, 0.0, 0.0, k * period) * best
    };
    inside.clear();
    inside.extend(source.iter().copied().filter(|p| {
        let q = best * Point3::new(p.x as f64, p.y as f64, p.z as f64);
        model
            .profile
            .contains([q.x, q.y, q.z], params.profile_margin_m)
    }));
    if inside.len() < params.min_points.max(10) {
        return Outcome {
            icp: None,
            explained: None,
            result: Err(Rejection::TooFewPoints),
            alignments,
        };
    }
    alignments += 1;
    let mut r = align_with(inside, &model.target, &best, &params.icp, icp);
    // A fit the cluster-side gates refuse may still explain the model.
    let (gates, from_model) = match fit_gates(&r, model, params) {
        Ok(()) => (Ok(()), None),
        Err(why) => {
            let radius = params.icp.max_correspondence_m;
            let e = explained(cluster, &r.transform, &model.target, radius, nearest);
            let passes = e.coverage >= params.min_model_coverage
                && e.fitness_m2 <= params.model_fitness_share * max_fitness(model, params);
            (if passes { Ok(()) } else { Err(why) }, Some(e))
        }
    };
    // Only a fit that passes refines: a tree or a bad view costs no alignment more.
    let result = gates.and_then(|()| {
        if params.refine_correspondence_m > 0.0 {
            alignments += 1;
            let near = IcpParams {
                max_correspondence_m: params.refine_correspondence_m,
                one_pair_per_target: from_model.is_some(),
                ..params.icp
            };
            r.transform = align_with(inside, &model.target, &r.transform, &near, icp).transform;
        }
        judge(&r, prior, tower, model, params)
    });
    Outcome {
        icp: Some(r),
        explained: from_model,
        result,
        alignments,
    }
}

/// The gates on how well the fit explains the model, at the final radius.
fn fit_gates(r: &IcpResult, model: &TowerModel, params: &LocalizeParams) -> Result<(), Rejection> {
    if r.fitness_m2 > max_fitness(model, params) {
        return Err(Rejection::Fitness);
    }
    if r.inlier_fraction < params.min_inlier_fraction {
        return Err(Rejection::Inliers);
    }
    Ok(())
}

/// The fitness gate for `model`, m².
fn max_fitness(model: &TowerModel, params: &LocalizeParams) -> f64 {
    params
        .max_fitness_m2
        .max(params.fitness_per_spacing2 * model.spacing_m.powi(2))
}

/// The fix a fit that passed [`fit_gates`] gives, or why the pose itself fails.
fn judge(
    r: &IcpResult,
    prior: &Pose,
    tower: &MapTower,
    model: &TowerModel,
    params: &LocalizeParams,
) -> Result<Fix, Rejection> {
    let psi = tower.yaw;
    let theta = yaw_of(&r.transform);
    let t = r.transform.translation.vector;
    // Of the headings the symmetry allows, the one nearest the prior (compass).
    let period = TAU / model.symmetry as f64;
    let k = (wrap(prior.yaw - (psi + theta)) / period).round();
    let alpha = k * period;
    let heading = wrap(psi + theta + alpha);
    let (s, c) = (psi + alpha).sin_cos();
    let position = [
        tower.position[0] + c * t.x - s * t.y,
        tower.position[1] + s * t.x + c * t.y,
        tower.position[2] + t.z,
    ];
    if (position[0] - prior.x).hypot(position[1] - prior.y) > params.max_jump_m {
        return Err(Rejection::Jump);
    }
    // Covariance of the left perturbation (tower frame), then of (t, theta), then
    // rotated into the world.
    let sigma2 = r.fitness_m2.max(params.residual_floor_m.powi(2));
    let info = r.information_xy_yaw + Matrix3::identity() * 1e-9;
    let cov_delta =
        info.try_inverse().unwrap_or(Matrix3::identity() * 1e6) * sigma2 * params.covariance_scale;
    let cov_delta =
        cov_delta * (r.inliers as f64 / params.independent_points.max(1) as f64).max(1.0);
    let a = Matrix3::new(1.0, 0.0, -t.y, 0.0, 1.0, t.x, 0.0, 0.0, 1.0);
    let rot = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    let j = rot * a;
    let cov = j * cov_delta * j.transpose();
    let worst = cov.fixed_view::<2, 2>(0, 0).symmetric_eigenvalues().max();
    if worst.is_nan() || worst.sqrt() > params.max_sigma_m {
        return Err(Rejection::Unconstrained);
    }
    let mut covariance = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            covariance[r * 3 + c] = cov[(r, c)];
        }
    }
    let heading_known = cov[(2, 2)].sqrt() <= params.max_heading_sigma_deg.to_radians();
    Ok(Fix {
        position,
        heading,
        covariance,
        heading_ambiguity: if heading_known { period } else { 0.0 },
    })
}

impl Track {
    /// The prior moved by this track's offsets: where the fix would put it.
    pub fn corrected(&self, prior: &Pose) -> Pose {
        Pose {
            x: prior.x + self.offset[0],
            y: prior.y + self.offset[1],
            z: prior.z + self.offset[2],
            yaw: prior.yaw + self.heading_offset,
            ..*prior
        }
    }

    pub fn from_fix(fix: &Fix, prior: &Pose) -> Self {
        Self {
            offset: [
                fix.position[0] - prior.x,
                fix.position[1] - prior.y,
                fix.position[2] - prior.z,
            ],
            heading_offset: wrap(fix.heading - prior.yaw),
        }
    }
}

/// The centroid of points, for reports.
pub fn centroid(points: &[PointXYZI]) -> Vector3<f64> {
    let n = points.len().max(1) as f64;
    points
        .iter()
        .map(|p| Vector3::new(p.x as f64, p.y as f64, p.z as f64))
        .sum::<Vector3<f64>>()
        / n
}
