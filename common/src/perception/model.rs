//! Tower models as the ICP stage uses them: a cloud in the tower frame (z up,
//! origin at the centre of the base) of about a thousand points, and its
//! rotational symmetry about the vertical axis. Also how users make one: sampling
//! a mesh, or cutting the tower out of a scan.

use nalgebra::{Isometry3, Point3, Rotation3, Vector3};

use super::icp::{align, xy_yaw, yaw_of, IcpParams, IcpTarget};
use super::pca::pca;
use super::voxel::{voxel_downsample, VoxelParams};
use crate::angle::wrap;
use crate::io::cloud::mesh::Triangle;
use crate::io::FileError;
use crate::msg::PointXYZI;
use crate::noise::Rng;

/// Why a tower model could not be read or made.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ModelError {
    /// The cloud file itself (its error names it).
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{}: no finite point (inside the crop box)", .path.display())]
    NoPoints { path: std::path::PathBuf },
    #[error("{found} finite points; a tower model needs at least {needed}")]
    TooFewPoints { found: usize, needed: usize },
    #[error("symmetry = {0}: a model is at least 1-fold symmetric")]
    Symmetry(u32),
    #[error("no cluster of at least {min_points} points left after ground removal (try --crop)")]
    NoCluster { min_points: usize },
    /// An error about the points of `path`.
    #[error("{}: {error}", .path.display())]
    In {
        path: std::path::PathBuf,
        error: Box<ModelError>,
    },
}

/// Points of a model, as PointXYZI with zero intensity.
pub fn to_points(xyz: &[[f32; 3]]) -> Vec<PointXYZI> {
    xyz.iter()
        .map(|&[x, y, z]| PointXYZI::new(x, y, z, 0.0))
        .collect()
}

/// Voxel-downsamples to about `n` points (never more), searching the leaf size.
pub fn downsample_to(points: &[PointXYZI], n: usize) -> Vec<PointXYZI> {
    let finite: Vec<PointXYZI> = points.iter().copied().filter(|p| p.is_finite()).collect();
    if finite.len() <= n || n == 0 {
        return finite;
    }
    let at = |leaf: f32| {
        voxel_downsample(
            &finite,
            &VoxelParams {
                leaf_m: leaf,
                min_points: 1,
            },
        )
    };
    // Bisect the leaf on a log scale: the count falls monotonically, near enough.
    let (mut lo, mut hi) = (1e-4f32, 100.0f32);
    let mut best = at(hi);
    for _ in 0..30 {
        let mid = (lo * hi).sqrt();
        let out = at(mid);
        if out.len() > n {
            lo = mid;
        } else {
            hi = mid;
            best = out;
        }
        if hi / lo < 1.01 {
            break;
        }
    }
    best
}

/// Area-weighted uniform samples of a triangle mesh, deterministic for a seed.
pub fn sample_mesh(triangles: &[Triangle], n: usize, seed: u64) -> Vec<PointXYZI> {
    let v = |p: [f32; 3]| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
    let mut cumulative = Vec::with_capacity(triangles.len());
    let mut total = 0.0;
    for t in triangles {
        total += 0.5 * (v(t[1]) - v(t[0])).cross(&(v(t[2]) - v(t[0]))).norm();
        cumulative.push(total);
    }
    if total <= 0.0 {
        return Vec::new();
    }
    let mut rng = Rng::new(seed);
    (0..n)
        .map(|_| {
            let target = rng.uniform() * total;
            let k = cumulative
                .partition_point(|&c| c < target)
                .min(triangles.len() - 1);
            let t = &triangles[k];
            // Uniform in the triangle: fold the unit square's upper half back.
            let (mut a, mut b) = (rng.uniform(), rng.uniform());
            if a + b > 1.0 {
                (a, b) = (1.0 - a, 1.0 - b);
            }
            let p = v(t[0]) + a * (v(t[1]) - v(t[0])) + b * (v(t[2]) - v(t[0]));
            PointXYZI::new(p.x as f32, p.y as f32, p.z as f32, 0.0)
        })
        .collect()
}

/// The centre of a tower's base: the middle of the horizontal bounds of its
/// lowest tenth (at least a metre), at its lowest point. The bounds, not the
/// mean, so that a foot scanned more densely than the others does not pull the
/// origin towards it; a tenth, so that on a slope, where one leg reaches lower
/// than the others, every foot is in it.
pub fn base_centre(points: &[[f32; 3]]) -> Option<[f32; 3]> {
    let finite = || points.iter().filter(|p| p.iter().all(|v| v.is_finite()));
    let z_min = finite().map(|p| p[2]).fold(f32::INFINITY, f32::min);
    let z_max = finite().map(|p| p[2]).fold(f32::NEG_INFINITY, f32::max);
    let band = (0.1 * (z_max - z_min)).max(1.0);
    let (lo, hi) = super::bounds(finite().filter(|p| p[2] < z_min + band).copied())?;
    Some([(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, z_min])
}

/// Which of a model file's points a user of it takes. A simulated flight around
/// a surveyed tower renders one half of the survey's points and its map holds the
/// other, so the localiser never aligns to the very points the sensor saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Half {
    #[default]
    All,
    /// The points at even places in the file (after repeats are dropped).
    Even,
    Odd,
}

impl Half {
    /// The other half (all of them for `All`).
    pub fn other(self) -> Self {
        match self {
            Half::All => Half::All,
            Half::Even => Half::Odd,
            Half::Odd => Half::Even,
        }
    }

    fn keeps(self, index: usize) -> bool {
        match self {
            Half::All => true,
            Half::Even => index.is_multiple_of(2),
            Half::Odd => !index.is_multiple_of(2),
        }
    }

    /// The points of this half, by their places in `points`.
    pub fn of<T: Copy>(self, points: &[T]) -> Vec<T> {
        points
            .iter()
            .enumerate()
            .filter(|(i, _)| self.keeps(*i))
            .map(|(_, p)| *p)
            .collect()
    }
}

/// Where a model's points come from: a cloud file in any format `io::cloud`
/// reads, cropped (file frame, after a georeferenced file's local origin), moved
/// by `origin` or onto its base centre, one half or all of it; and optionally the
/// conductors the survey labelled beside it, moved with it.
#[derive(Debug, Clone, Copy)]
pub struct ModelSource<'a> {
    pub path: &'a std::path::Path,
    pub crop: Option<([f32; 3], [f32; 3])>,
    pub origin: [f32; 3],
    /// Put the origin at the base centre ([`base_centre`], of every point of the
    /// file, whichever half is taken) instead of at `origin`.
    pub at_base: bool,
    pub half: Half,
    pub lines: Option<&'a std::path::Path>,
}

/// A model's points and its conductors' in the tower frame.
#[derive(Debug, Clone, Default)]
pub struct SourcePoints {
    pub tower: Vec<[f32; 3]>,
    pub lines: Vec<[f32; 3]>,
}

pub fn read_model_source(src: &ModelSource<'_>) -> Result<SourcePoints, ModelError> {
    let file = crate::io::cloud::read(src.path)?;
    let inside = |p: &[f32; 3]| {
        src.crop
            .is_none_or(|(lo, hi)| (0..3).all(|i| p[i] >= lo[i] && p[i] <= hi[i]))
    };
    let mut tower: Vec<[f32; 3]> = file
        .points
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()) && inside(p))
        .copied()
        .collect();
    dedup_exact(&mut tower);
    let shift = if src.at_base {
        base_centre(&tower).ok_or_else(|| ModelError::NoPoints {
            path: src.path.to_owned(),
        })?
    } else {
        src.origin
    };
    let moved = |p: &[f32; 3]| [p[0] - shift[0], p[1] - shift[1], p[2] - shift[2]];
    let tower: Vec<[f32; 3]> = src.half.of(&tower).iter().map(moved).collect();
    let lines = match src.lines {
        None => Vec::new(),
        Some(path) => {
            let lines = crate::io::cloud::read(path)?;
            let mut xyz = lines.points_at(file.origin);
            xyz.retain(|p| p.iter().all(|v| v.is_finite()));
            dedup_exact(&mut xyz);
            xyz.iter().map(moved).collect()
        }
    };
    if tower.is_empty() {
        return Err(ModelError::NoPoints {
            path: src.path.to_owned(),
        });
    }
    Ok(SourcePoints { tower, lines })
}

/// Drops points that repeat another exactly (survey exports list some twice),
/// keeping the first of each; the order of the rest is kept.
pub fn dedup_exact(points: &mut Vec<[f32; 3]>) {
    let mut seen = std::collections::HashSet::with_capacity(points.len());
    points.retain(|p| seen.insert(p.map(f32::to_bits)));
}

/// With `level`, rotates the cloud so that its main axis is vertical (for a scan
/// in a tilted sensor frame; a one-sided view of a tower has a leaning main axis,
/// so clouds already in a levelled frame are better left as they are). Then moves
/// the origin to the centre of the base ([`base_centre`]): the tower frame the ICP
/// stage expects.
pub fn level_and_center(points: &[PointXYZI], level: bool) -> Vec<PointXYZI> {
    level_and_center_at(points, level).0
}

/// [`level_and_center`], and where the new origin lies in the levelled input frame.
pub fn level_and_center_at(points: &[PointXYZI], level: bool) -> (Vec<PointXYZI>, [f32; 3]) {
    let idx: Vec<u32> = (0..points.len() as u32)
        .filter(|&i| points[i as usize].is_finite())
        .collect();
    let Some(shape) = pca(points, &idx) else {
        return (Vec::new(), [0.0; 3]);
    };
    let axis = Vector3::new(
        shape.main_axis[0] as f64,
        shape.main_axis[1] as f64,
        shape.main_axis[2] as f64,
    );
    let level = if level {
        Rotation3::rotation_between(&axis, &Vector3::z()).unwrap_or_else(Rotation3::identity)
    } else {
        Rotation3::identity()
    };
    let rotated: Vec<[f32; 3]> = idx
        .iter()
        .map(|&i| {
            let p = points[i as usize];
            let q = level * Vector3::new(p.x as f64, p.y as f64, p.z as f64);
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    let Some(o) = base_centre(&rotated) else {
        return (Vec::new(), [0.0; 3]);
    };
    let centred = rotated
        .iter()
        .map(|p| PointXYZI::new(p[0] - o[0], p[1] - o[1], p[2] - o[2], 0.0))
        .collect();
    (centred, o)
}

/// Points `model from-scan` keeps by default: as many as the densest model the
/// loader keeps (`tower_map::MAX_MODEL_POINTS`), which thins them to its spacing.
pub const FROM_SCAN_POINTS: usize = 8000;

/// How `model from-scan` cuts a tower out of a cloud.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FromScanParams {
    /// Rotate the tower's main axis to the vertical (a cloud in a tilted frame).
    pub level: bool,
    /// Points kept in the model.
    pub points: usize,
    /// Take off conductors and earth wires hanging from the tower.
    pub cut_conductors: bool,
}

/// A model cut from a scan, and what was cut.
#[derive(Debug, Clone)]
pub struct ScanModel {
    /// Tower frame: origin at the base centre, z up.
    pub points: Vec<PointXYZI>,
    /// Where the model's origin (its base centre) lies in the input's frame
    /// (levelled, with `level`): where a map must put the tower.
    pub origin: [f32; 3],
    /// Points of the tower's cluster, and of those taken as conductors.
    pub cluster_points: usize,
    pub conductor_points: usize,
}

/// The tower in `cloud` (the largest cluster left after ground removal), cut off
/// its conductors, levelled and centred on its base, thinned to the model size.
pub fn model_from_cloud(
    cloud: &[PointXYZI],
    params: &FromScanParams,
) -> Result<ScanModel, ModelError> {
    use super::ground::{remove_ground_into, GroundParams};
    let finite: Vec<PointXYZI> = cloud.iter().copied().filter(|p| p.is_finite()).collect();
    let mut no_ground = Vec::new();
    remove_ground_into(&finite, &GroundParams::default(), &mut no_ground);
    let mut tower = largest_cluster(&no_ground);
    if tower.is_empty() {
        return Err(ModelError::NoCluster {
            min_points: CLUSTER_MIN_POINTS,
        });
    }
    let cluster_points = tower.len();
    if params.cut_conductors {
        // The pieces of wire the cut leaves hanging free go with it.
        tower = largest_cluster(&super::conductor::without_conductors(&tower));
    }
    let conductor_points = cluster_points - tower.len();
    // The frame from every point of the tower, then thinned: the horizontal
    // bounds of the thinned cloud move with the voxel centroids.
    let (framed, mut origin) = level_and_center_at(&tower, params.level);
    let mut points = downsample_to(&framed, params.points);
    // Voxel centroids sit above the lowest point: the base back at z = 0.
    let dz = points.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
    if dz.is_finite() {
        points.iter_mut().for_each(|p| p.z -= dz);
        origin[2] += dz;
    }
    Ok(ScanModel {
        points,
        origin,
        cluster_points,
        conductor_points,
    })
}

/// The fewest points a cluster cut from a scan may have.
const CLUSTER_MIN_POINTS: usize = 10;

/// The points of the largest Euclidean cluster (0.8 m), empty for none.
fn largest_cluster(points: &[PointXYZI]) -> Vec<PointXYZI> {
    use super::cluster::{euclidean_clusters, ClusterParams};
    let clusters = euclidean_clusters(
        points,
        &ClusterParams {
            tolerance_m: 0.8,
            min_points: CLUSTER_MIN_POINTS,
            max_points: usize::MAX,
            ..Default::default()
        },
    );
    clusters
        .first()
        .map(|c| c.iter().map(|&i| points[i as usize]).collect())
        .unwrap_or_default()
}

/// How well the model matches itself turned by an angle about the vertical.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct SelfMatch {
    pub angle_deg: f64,
    pub inlier_fraction: f64,
    /// `None` when no point of the turned model lands near the model at all.
    pub rms_m: Option<f64>,
}

/// The n-fold rotational symmetry about the vertical (4, 2 or 1) found by aligning
/// the model with itself turned by pi/2 and pi, and the matches behind the verdict.
/// `target` is the model's own ICP target (`IcpTarget::new(model, ..)`), which the
/// caller has built anyway.
pub fn estimate_symmetry(model: &[PointXYZI], target: &IcpTarget) -> (u32, Vec<SelfMatch>) {
    // "Matches" means most points land within a few point spacings of the model.
    let spacing = mean_spacing(model);
    let params = IcpParams {
        max_correspondence_m: (3.0 * spacing) as f32,
        max_iterations: 30,
        ..Default::default()
    };
    let mut matches = Vec::new();
    let mut symmetric = |angle: f64| {
        let r = align(model, target, &xy_yaw(0.0, 0.0, 0.0, angle), &params);
        // Sliding back to identity is not a symmetry.
        let stayed = (wrap(yaw_of(&r.transform) - angle)).abs() < 0.2;
        let m = SelfMatch {
            angle_deg: angle.to_degrees(),
            inlier_fraction: if stayed { r.inlier_fraction } else { 0.0 },
            rms_m: (r.inliers > 0).then(|| r.fitness_m2.sqrt()),
        };
        matches.push(m);
        stayed && r.inlier_fraction > 0.9 && r.fitness_m2.sqrt() < 1.5 * spacing
    };
    let half = symmetric(std::f64::consts::PI);
    let quarter = symmetric(std::f64::consts::FRAC_PI_2);
    let n = match (quarter, half) {
        (true, true) => 4,
        (_, true) => 2,
        _ => 1,
    };
    (n, matches)
}

/// Mean distance from each point to its nearest other point.
pub fn mean_spacing(model: &[PointXYZI]) -> f64 {
    let pts: Vec<[f32; 3]> = model.iter().map(|p| [p.x, p.y, p.z]).collect();
    let Ok(tree) = kiddo::ImmutableKdTree::<f32, 3>::new_from_slice(&pts) else {
        return 0.1;
    };
    let two = std::num::NonZero::new(2).expect("2 > 0");
    let sum: f64 = pts
        .iter()
        .map(|p| {
            let nb = tree
                .query(p)
                .nearest_n::<kiddo::SquaredEuclidean<f32>>(two)
                .execute();
            nb.last().map_or(0.0, |n| (n.distance as f64).sqrt())
        })
        .sum();
    (sum / pts.len().max(1) as f64).max(1e-3)
}

/// Applies a rigid transform to points.
pub fn transformed(points: &[PointXYZI], t: &Isometry3<f64>) -> Vec<PointXYZI> {
    points
        .iter()
        .map(|p| {
            let q = t * Point3::new(p.x as f64, p.y as f64, p.z as f64);
            PointXYZI::new(q.x as f32, q.y as f32, q.z as f32, p.intensity)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A box frame of four legs and a cross-arm along y: 2-fold symmetric.
    fn danube_like(arms_both_ways: bool) -> Vec<PointXYZI> {
        let mut pts = Vec::new();
        for k in 0..200 {
            let z = k as f32 * 0.1;
            for (x, y) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                pts.push(PointXYZI::new(
                    x * (1.0 - z / 40.0),
                    y * (1.0 - z / 40.0),
                    z,
                    0.0,
                ));
            }
        }
        for k in 0..120 {
            let a = -6.0 + k as f32 * 0.1;
            pts.push(PointXYZI::new(0.0, a, 15.0, 0.0));
            if arms_both_ways {
                pts.push(PointXYZI::new(a, 0.0, 15.0, 0.0));
            } else if a > 0.0 {
                // A one-sided arm breaks the 2-fold symmetry.
                for z in [12.0, 12.5, 13.0] {
                    pts.push(PointXYZI::new(a, 0.0, z, 0.0));
                }
            }
        }
        pts
    }

    fn symmetry(model: &[PointXYZI]) -> u32 {
        estimate_symmetry(model, &IcpTarget::new(model, 10).unwrap()).0
    }

    #[test]
    fn symmetry_of_cross_and_single_arm_towers() {
        assert_eq!(symmetry(&danube_like(true)), 4);
        let mut two = danube_like(false);
        two.retain(|p| !(11.9..13.1).contains(&p.z));
        assert_eq!(symmetry(&two), 2);
        assert_eq!(symmetry(&danube_like(false)), 1);
    }

    #[test]
    fn downsample_to_stays_at_or_below_n_and_close_to_it() {
        let model = danube_like(true);
        let out = downsample_to(&model, 500);
        assert!(out.len() <= 500 && out.len() > 400, "{}", out.len());
    }

    #[test]
    fn mesh_samples_are_uniform_over_area() {
        // Two triangles: the big one has 3x the area of the small one.
        let tris = [
            [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            [[10.0, 0.0, 0.0], [11.0, 0.0, 0.0], [10.0, 1.0, 0.0]],
        ];
        let s = sample_mesh(&tris, 4000, 1);
        let big = s.iter().filter(|p| p.x < 5.0).count() as f64;
        assert!((big / 4000.0 - 0.75).abs() < 0.03, "{big}");
        assert!(s
            .iter()
            .all(|p| p.z == 0.0 && p.x + 3.0 * p.y <= 3.0 + 1e-5 || p.x >= 10.0));
    }

    #[test]
    fn a_leaning_offset_tower_is_levelled_onto_its_base_centre() {
        let model = danube_like(true);
        let lean = xy_yaw(5.0, -3.0, 2.0, 0.4)
            * nalgebra::UnitQuaternion::from_euler_angles(0.1, 0.05, 0.0);
        let out = level_and_center(&transformed(&model, &lean), true);
        let z_min = out.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
        let z_max = out.iter().map(|p| p.z).fold(f32::NEG_INFINITY, f32::max);
        assert!(
            z_min.abs() < 1e-3 && (z_max - 19.9).abs() < 0.3,
            "{z_min} {z_max}"
        );
        let base: Vec<_> = out.iter().filter(|p| p.z < 1.0).collect();
        let cx = base.iter().map(|p| p.x).sum::<f32>() / base.len() as f32;
        assert!(cx.abs() < 0.05, "{cx}");
    }
}
