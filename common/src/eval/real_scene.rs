//! Scenes made of real survey data, for the tests and the real-towers table: a
//! real tower with the conductors the survey labelled beside it (`real_towers/`),
//! or a labelled power-line crop (`ts40k_samples/`), placed in a world frame whose
//! origin is the tower's base centre, and seen from a chosen sensor pose as a
//! levelled cloud with the prior pose a GPS and compass would give.
//!
//! A survey is the union of many passes, so a scene is not ray-cast: the sensor's
//! view is its vertical field of view and range, which is what cuts a tall tower
//! seen from nearby to the part a single scan holds.

use std::path::Path;

use crate::angle::wrap;
use crate::io::cloud;
use crate::io::FileError;
use crate::msg::{PointXYZI, Pose};
use crate::perception::model::{base_centre, dedup_exact, Half};
use crate::perception::perceive::{perceive, PerceiveParams, PerceiveReport};
use crate::perception::profile::slice_reach;
use crate::perception::tower_localizer::TowerLocalizer;
use crate::perception::tower_map::{MapTower, TowerMap, TowerModel};

/// A real tower: its points and its conductors' in the tower frame (origin at the
/// base centre, z up, axes as surveyed).
#[derive(Debug, Clone)]
pub struct RealTower {
    pub name: String,
    pub tower: Vec<[f32; 3]>,
    pub lines: Vec<[f32; 3]>,
    /// Where the tower frame's origin lies in the survey's own coordinates.
    pub origin: [f64; 3],
}

impl RealTower {
    /// A point of the survey's coordinates in the tower frame.
    pub fn in_tower_frame(&self, survey: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|i| survey[i] - self.origin[i])
    }
}

impl RealTower {
    pub fn height_m(&self) -> f32 {
        self.tower.iter().map(|p| p[2]).fold(0.0, f32::max)
    }

    /// Where the tower reaches out from its body: the heights (m above the base,
    /// whole metres, lowest to highest) of its cross-arms and heads, as runs of
    /// 1 m slices that reach at least 1.6 times, and 1.5 m beyond, the narrowest
    /// slice below them. The survey names no types; this is what tells a
    /// cat-head (one tall run, the head) from a double circuit (three arm levels
    /// and the earth-wire peak) in the table.
    pub fn arm_levels(&self) -> Vec<(u32, u32)> {
        let mut levels: Vec<(u32, u32)> = Vec::new();
        let mut waist = f32::INFINITY;
        for (k, r) in slice_reach(self.tower.iter().copied())
            .into_iter()
            .enumerate()
        {
            let k = k as u32;
            if !(r >= 1.6 * waist && r - waist >= 1.5) {
                waist = waist.min(r);
            } else if let Some(level) = levels.last_mut().filter(|l| l.1 + 1 == k) {
                level.1 = k;
            } else {
                levels.push((k, k));
            }
        }
        levels
    }
}

/// `NNNTower.txt` and `NNNLine.txt` of `dir`: both read in the tower file's local
/// frame, duplicates dropped (the survey lists every tower point twice), moved to
/// the tower's base centre.
pub fn load_real_tower(dir: &Path, name: &str) -> Result<RealTower, FileError> {
    let tower_file = cloud::read(&dir.join(format!("{name}Tower.txt")))?;
    let lines_file = cloud::read(&dir.join(format!("{name}Line.txt")))?;
    let mut tower = tower_file.points.clone();
    dedup_exact(&mut tower);
    let mut lines = lines_file.points_at(tower_file.origin);
    dedup_exact(&mut lines);
    let o = base_centre(&tower)
        .ok_or_else(|| FileError::new(&dir.join(format!("{name}Tower.txt")), "no finite points"))?;
    let shift = |v: &mut Vec<[f32; 3]>| {
        for p in v.iter_mut() {
            *p = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
        }
    };
    shift(&mut tower);
    shift(&mut lines);
    Ok(RealTower {
        name: name.to_owned(),
        tower,
        lines,
        origin: [0, 1, 2].map(|i| tower_file.origin[i] + o[i] as f64),
    })
}

/// The names of the real towers in `dir` (`001`, `002`, ...), sorted.
pub fn real_tower_names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let n = e.file_name().to_string_lossy().into_owned();
            n.strip_suffix("Tower.txt").map(str::to_owned)
        })
        .collect();
    names.sort();
    names
}

/// The TS40K crops (`sample_NNN.npy`) of `dir`, sorted.
pub fn ts40k_files(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "npy"))
        .collect();
    files.sort();
    files
}

/// Where the sensor is and what the prior says.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// The tower's yaw in the world (the map's), deg.
    pub tower_yaw_deg: f64,
    /// The sensor's true position (world, m) and heading (deg).
    pub sensor: [f64; 3],
    pub heading_deg: f64,
    /// The prior's error: horizontal position (m) and heading (deg).
    pub prior_shift: [f64; 2],
    pub prior_heading_error_deg: f64,
    /// Half the vertical field of view (OS0: 45 deg) and the range, m.
    pub half_fov_deg: f64,
    pub range_m: f64,
}

/// A scene as the sensor sees it.
#[derive(Debug, Clone)]
pub struct Scene {
    /// Levelled sensor frame.
    pub points: Vec<PointXYZI>,
    pub truth: Pose,
    pub prior: Pose,
}

/// `world_of_tower` points (tower frame) placed with the view's tower yaw, cut to
/// the sensor's field of view and range, in the levelled sensor frame.
pub fn scene(points: &[[f32; 3]], view: &View) -> Scene {
    let (sp, cp) = view.tower_yaw_deg.to_radians().sin_cos();
    let h = view.heading_deg.to_radians();
    let (sh, ch) = h.sin_cos();
    let [sx, sy, sz] = view.sensor;
    let tan_fov = view.half_fov_deg.to_radians().tan();
    let out = points
        .iter()
        .filter_map(|p| {
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            let (wx, wy) = (cp * x - sp * y, sp * x + cp * y);
            let (dx, dy, dz) = (wx - sx, wy - sy, z - sz);
            let horizontal = dx.hypot(dy);
            let seen = dz.abs() <= tan_fov * horizontal
                && (horizontal * horizontal + dz * dz).sqrt() <= view.range_m;
            seen.then(|| {
                PointXYZI::new(
                    (ch * dx + sh * dy) as f32,
                    (-sh * dx + ch * dy) as f32,
                    dz as f32,
                    0.0,
                )
            })
        })
        .collect();
    let truth = Pose {
        x: sx,
        y: sy,
        z: sz,
        yaw: h,
        ..Default::default()
    };
    let prior = Pose {
        x: sx + view.prior_shift[0],
        y: sy + view.prior_shift[1],
        yaw: h + view.prior_heading_error_deg.to_radians(),
        ..truth
    };
    Scene {
        points: out,
        truth,
        prior,
    }
}

/// Room a UAV keeps from anything it could hit, m: a view whose sensor would sit
/// inside a crown, under a canopy or below the terrain of a crop is one no flight
/// can have.
pub const CLEARANCE_M: f64 = 3.0;

impl View {
    /// Whether the sensor keeps `clearance_m` from every point (tower frame,
    /// placed with the view's tower yaw): none within that distance, and none
    /// above it within that distance horizontally (a canopy, the ground of a slope).
    pub fn is_clear_of(&self, points: &[[f32; 3]], clearance_m: f64) -> bool {
        // The sensor in the tower frame, rather than every point in the world.
        let (sp, cp) = self.tower_yaw_deg.to_radians().sin_cos();
        let [wx, wy, sz] = self.sensor;
        let (sx, sy) = (cp * wx + sp * wy, -sp * wx + cp * wy);
        points.iter().all(|p| {
            let (dx, dy, dz) = (p[0] as f64 - sx, p[1] as f64 - sy, p[2] as f64 - sz);
            let horizontal = dx.hypot(dy);
            horizontal > clearance_m || (dz < 0.0 && horizontal.hypot(dz) > clearance_m)
        })
    }

    /// This view, or the nearest one on its circle about the tower (turned in
    /// steps of 10 deg either way, its heading turned alike) whose sensor is clear
    /// of `points`; `None` when none is.
    pub fn cleared(&self, points: &[[f32; 3]], clearance_m: f64) -> Option<View> {
        let [x, y, z] = self.sensor;
        // 0, 10, -10, ... 170, -170, 180 deg: each place on the circle once.
        std::iter::once(0)
            .chain((1..18).flat_map(|k| [k, -k]))
            .chain([18])
            .map(|k| {
                let turn = (10.0 * k as f64).to_radians();
                let (s, c) = turn.sin_cos();
                View {
                    sensor: [c * x - s * y, s * x + c * y, z],
                    heading_deg: self.heading_deg + turn.to_degrees(),
                    ..*self
                }
            })
            .find(|v| v.is_clear_of(points, clearance_m))
    }
}

/// Every other point of a cloud (the order a survey wrote them in).
pub fn every_other(points: &[[f32; 3]]) -> Vec<[f32; 3]> {
    Half::Even.of(points)
}

/// The points on one side of the tower's vertical plane through its axis, facing
/// `azimuth_deg` (tower frame): a model scanned from one side only.
pub fn one_side(points: &[[f32; 3]], azimuth_deg: f64) -> Vec<[f32; 3]> {
    let (s, c) = azimuth_deg.to_radians().sin_cos();
    points
        .iter()
        .filter(|p| c * p[0] as f64 + s * p[1] as f64 >= 0.0)
        .copied()
        .collect()
}

/// A labelled crop of TS40K: every point, its class, and the support's points
/// (class 15), in a frame whose origin is the support's base centre.
#[derive(Debug, Clone)]
pub struct LabelledCrop {
    pub points: Vec<[f32; 3]>,
    pub classes: Vec<u32>,
}

/// TS40K's class of power-line supports.
pub const TS40K_SUPPORT: u32 = 15;
/// TS40K's class of conductors.
pub const TS40K_CONDUCTOR: u32 = 16;

pub fn load_ts40k(path: &Path) -> Result<LabelledCrop, FileError> {
    let file = cloud::read(path)?;
    let classes = file
        .classes
        .clone()
        .ok_or_else(|| FileError::new(path, "no class column"))?;
    let support: Vec<[f32; 3]> = file
        .points
        .iter()
        .zip(&classes)
        .filter(|(_, &c)| c == TS40K_SUPPORT)
        .map(|(p, _)| *p)
        .collect();
    let o = base_centre(&support)
        .ok_or_else(|| FileError::new(path, "no support (class 15) points"))?;
    Ok(LabelledCrop {
        points: file
            .points
            .iter()
            .map(|p| [p[0] - o[0], p[1] - o[1], p[2] - o[2]])
            .collect(),
        classes,
    })
}

impl LabelledCrop {
    pub fn of_class(&self, class: u32) -> Vec<[f32; 3]> {
        self.points
            .iter()
            .zip(&self.classes)
            .filter(|(_, &c)| c == class)
            .map(|(p, _)| *p)
            .collect()
    }
}

/// The views every real tower is tried from: the tower turned by each of
/// `yaws_deg`, from a sensor low and near (a tall tower's top out of view) and one
/// high and farther (its base out of view), the prior off by up to 3 m and a
/// disturbed compass's 8 deg.
pub fn standard_views(height_m: f64) -> Vec<View> {
    let mut views = Vec::new();
    for yaw in [0.0, 25.0, 45.0, 80.0] {
        for (k, (distance, azimuth, height, heading)) in [
            (20.0, 200f64, 10.0, 0.0),
            (32.0, 60f64, 0.75 * height_m, 30.0),
        ]
        .into_iter()
        .enumerate()
        {
            let (s, c) = azimuth.to_radians().sin_cos();
            views.push(View {
                tower_yaw_deg: yaw,
                sensor: [distance * c, distance * s, height],
                heading_deg: heading,
                prior_shift: if k == 0 { [1.2, -0.8] } else { [-2.1, 2.1] },
                prior_heading_error_deg: 8.0,
                half_fov_deg: 45.0,
                range_m: 75.0,
            });
        }
    }
    views
}

/// `views` of a tower standing among `points` (tower frame), each moved on its
/// circle until its sensor is clear of them ([`View::cleared`]); a view with no
/// clear place is left out.
pub fn clear_views(points: &[[f32; 3]], views: impl IntoIterator<Item = View>) -> Vec<View> {
    views
        .into_iter()
        .filter_map(|v| v.cleared(points, CLEARANCE_M))
        .collect()
}

/// What the pipeline made of one scene.
#[derive(Debug, Clone)]
pub struct ViewOutcome {
    pub view: View,
    pub report: PerceiveReport,
    /// Candidates segment accepted.
    pub accepted: usize,
    /// Horizontal error of the fix, m, and heading error modulo the fix's
    /// ambiguity, deg (`None` for a position-only fix).
    pub position_error_m: Option<f64>,
    pub heading_error_deg: Option<f64>,
}

impl ViewOutcome {
    /// Whether an accepted candidate stands within `radius_m` (horizontally) of
    /// `at`, a place in the levelled sensor frame ([`seen_centre`]).
    pub fn accepted_near(&self, at: [f32; 2], radius_m: f32) -> bool {
        self.report
            .candidates
            .iter()
            .any(|c| c.accepted && (c.centroid[0] - at[0]).hypot(c.centroid[1] - at[1]) < radius_m)
    }
}

/// The horizontal centroid of `points` (tower frame) as the sensor sees them from
/// `view`: where a candidate on them should stand.
pub fn seen_centre(points: &[[f32; 3]], view: &View) -> [f32; 2] {
    let seen = scene(points, view).points;
    let n = seen.len().max(1) as f32;
    seen.iter()
        .fold([0.0, 0.0], |[x, y], p| [x + p.x / n, y + p.y / n])
}

/// A map of one tower with `model`; [`run_view`] places it.
pub fn single_tower_map(model: TowerModel) -> TowerMap {
    TowerMap {
        models: vec![model],
        towers: vec![MapTower {
            id: 1,
            position: [0.0; 3],
            yaw: 0.0,
            model: 0,
        }],
    }
}

/// Runs the pipeline on `points` (tower frame) seen from `view`, against the one
/// tower of `map` placed with the view's yaw where the model's origin lies:
/// `model_at` in the tower frame (a model cut from a scan is centred on its own
/// points' base, which a map surveys). A fresh localiser each time: nothing is
/// tracked from one view to the next.
pub fn run_view(
    points: &[[f32; 3]],
    view: &View,
    map: &mut TowerMap,
    model_at: [f64; 3],
    params: &PerceiveParams,
) -> ViewOutcome {
    let sc = scene(points, view);
    let (s, c) = view.tower_yaw_deg.to_radians().sin_cos();
    for t in &mut map.towers {
        t.position = [
            c * model_at[0] - s * model_at[1],
            s * model_at[0] + c * model_at[1],
            model_at[2],
        ];
        t.yaw = view.tower_yaw_deg.to_radians();
    }
    let taken = std::mem::replace(
        map,
        TowerMap {
            models: Vec::new(),
            towers: Vec::new(),
        },
    );
    let mut localizer = TowerLocalizer::new(taken, params.icp);
    let report = perceive(&sc.points, &sc.prior, &mut localizer, params);
    *map = localizer.map;
    let accepted = report.candidates.iter().filter(|c| c.accepted).count();
    let position_error_m = report
        .fix
        .map(|f| (f.position[0] - sc.truth.x).hypot(f.position[1] - sc.truth.y));
    let heading_error_deg = report.fix.and_then(|f| {
        let period = f.heading_ambiguity;
        (period > 0.0).then(|| {
            let e = wrap(f.heading - sc.truth.yaw);
            let k = (e / period).round();
            (e - k * period).abs().to_degrees()
        })
    });
    ViewOutcome {
        view: *view,
        report,
        accepted,
        position_error_m,
        heading_error_deg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scene_puts_the_truth_where_the_sensor_is_and_keeps_what_it_sees() {
        // The tower turned by 90 deg, the sensor 10 m east of it facing north.
        let view = View {
            tower_yaw_deg: 90.0,
            sensor: [10.0, 0.0, 5.0],
            heading_deg: 90.0,
            prior_shift: [1.0, 0.0],
            prior_heading_error_deg: 0.0,
            half_fov_deg: 45.0,
            range_m: 100.0,
        };
        let s = scene(&[[-10.0, 0.0, 5.0], [0.0, 0.0, 50.0]], &view);
        // The first is at world (0, -10): 10 m west and 10 m south of the sensor;
        // facing north, that is 10 m behind and 10 m left. The second is out of view.
        assert_eq!(s.points.len(), 1);
        let p = s.points[0];
        assert!(
            (p.x + 10.0).abs() < 1e-4 && (p.y - 10.0).abs() < 1e-4,
            "{p:?}"
        );
        assert_eq!(s.prior.x, 11.0);
        assert_eq!(s.truth.yaw, 90f64.to_radians());
    }

    #[test]
    fn a_view_inside_a_crown_moves_on_its_circle_and_one_below_ground_too() {
        let view = View {
            tower_yaw_deg: 0.0,
            sensor: [20.0, 0.0, 10.0],
            heading_deg: 180.0,
            prior_shift: [0.0; 2],
            prior_heading_error_deg: 0.0,
            half_fov_deg: 45.0,
            range_m: 75.0,
        };
        // Ground 10 m below the sensor does not stand in its way.
        let ground: Vec<[f32; 3]> = (-30..30).map(|x| [x as f32, 0.0, 0.0]).collect();
        assert_eq!(view.cleared(&ground, CLEARANCE_M), Some(view));
        // A crown around the sensor: the view turns by the smallest step clear of
        // it (10 deg moves the sensor 3.5 m), its heading with it.
        let crown = [[20.5, 0.5, 9.0], [19.5, -0.5, 11.0]];
        let moved = view.cleared(&crown, CLEARANCE_M).unwrap();
        assert!(moved.is_clear_of(&crown, CLEARANCE_M));
        let turned = moved.heading_deg - view.heading_deg;
        assert_eq!(turned.abs().round(), 10.0, "{moved:?}");
        let r = moved.sensor[0].hypot(moved.sensor[1]);
        assert!(
            (r - 20.0).abs() < 1e-9 && moved.sensor[2] == 10.0,
            "{moved:?}"
        );
        // Terrain rising above the sensor (a slope) is in its way as well.
        assert!(!view.is_clear_of(&[[22.0, 0.0, 10.5]], CLEARANCE_M));
        // Nowhere on the circle is clear of a ring of points: no view.
        let ring: Vec<[f32; 3]> = (0..360)
            .map(|d| {
                let (s, c) = (d as f32).to_radians().sin_cos();
                [20.0 * c, 20.0 * s, 10.0]
            })
            .collect();
        assert_eq!(view.cleared(&ring, CLEARANCE_M), None);
    }

    #[test]
    fn a_tower_reaches_out_at_its_arms_and_its_head() {
        // A 3 m wide body narrowing to 1 m, arms of 5 m at 9-10 m, a 4 m head
        // from 15 m to the top at 17 m.
        let mut tower = Vec::new();
        for k in 0..=17 {
            let z = k as f32 + 0.5;
            let r = match k {
                9 | 10 => 5.0,
                15.. => 4.0,
                _ => 3.0 - 2.0 * (k as f32 / 14.0).min(1.0),
            };
            tower.extend([[r, 0.0, z], [0.0, -1.0, z]]);
        }
        let t = RealTower {
            name: "t".into(),
            tower,
            lines: Vec::new(),
            origin: [0.0; 3],
        };
        assert_eq!(t.arm_levels(), vec![(9, 10), (15, 17)]);
    }
}
