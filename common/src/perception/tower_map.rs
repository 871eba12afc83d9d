//! The surveyed towers the ICP stage localizes against: id, position, yaw and
//! model of each, from a TOML map file. A scenario file is also a valid map (its
//! `[models.*]` and `[[towers]]` tables; everything else is ignored), so a
//! simulated flight and its map cannot disagree.

use std::collections::BTreeMap;
use std::path::Path;

use super::icp::IcpTarget;
use super::model::{
    downsample_to, estimate_symmetry, mean_spacing, read_model_source, to_points, Half, ModelError,
    ModelSource,
};
use super::profile::Profile;
use super::voxel::{voxel_downsample, VoxelParams, DEFAULT_LEAF_M};
use crate::map_file::{resolve_path, TowerSpec};
use crate::msg::PointXYZI;
use crate::toml_file::TomlFileError;

#[derive(Debug, thiserror::Error)]
pub enum MapError {
    /// The map file itself: unreadable, no TOML of a map, or inconsistent.
    #[error(transparent)]
    File(#[from] TomlFileError),
    /// A model it names cannot be read or made.
    #[error("{file}: models.{model}: {error}")]
    Model {
        file: String,
        model: String,
        error: ModelError,
    },
    #[error("{file}: models.{model}: crop_min and crop_max go together")]
    HalfCrop { file: String, model: String },
    /// A stage's `map` parameter is empty.
    #[error("no tower map given")]
    NoMap,
}

#[derive(Debug, Clone, serde::Deserialize)]
struct MapFile {
    models: BTreeMap<String, ModelEntry>,
    #[serde(default)]
    towers: Vec<TowerSpec>,
    /// Surveyed power lines given in latitude/longitude.
    #[serde(default)]
    survey: Vec<SurveyEntry>,
}

/// `[[survey]]`: a pylon list in WGS84, placed in the local ENU frame of `origin`
/// (the same origin as the fcu stage's). Pylon k of the file gets id `first_id + k`
/// and the yaw of its line: the mean bearing of its two spans, as CTU's Gazebo
/// plugin places them (the model's line direction is its x axis).
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct SurveyEntry {
    file: String,
    /// Latitude, longitude (deg), altitude (m) of the local frame's origin.
    origin: [f64; 3],
    model: toml::Spanned<String>,
    #[serde(default)]
    first_id: u32,
}

/// A model as a map names it; the rendering keys of scenario files are ignored.
#[derive(Debug, Clone, serde::Deserialize)]
struct ModelEntry {
    file: String,
    crop_min: Option<[f32; 3]>,
    crop_max: Option<[f32; 3]>,
    #[serde(default)]
    origin: [f32; 3],
    /// The origin at the base centre of the file's points instead of `origin`.
    #[serde(default)]
    base_centre: bool,
    /// The half of the file a simulated flight renders: the map takes the other.
    #[serde(default)]
    render: Half,
    /// n-fold symmetry about the vertical; estimated from the model when absent.
    symmetry: Option<u32>,
}

/// A model ready for ICP.
pub struct TowerModel {
    pub name: String,
    pub points: Vec<PointXYZI>,
    pub target: IcpTarget,
    pub symmetry: u32,
    pub height_m: f32,
    /// Largest horizontal distance of a point from the vertical axis, m.
    pub radius_m: f32,
    /// Mean distance from a model point to its nearest other one, m: a perfect
    /// scan's fitness against the model grows with its square, and the fitness
    /// gate with it (`LocalizeParams::fitness_per_spacing2`).
    pub spacing_m: f64,
    /// How far the model reaches at each height: what of a cluster it can explain.
    pub profile: Profile,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapTower {
    pub id: u32,
    pub position: [f64; 3],
    pub yaw: f64,
    /// Index into `TowerMap::models`.
    pub model: usize,
}

pub struct TowerMap {
    pub models: Vec<TowerModel>,
    pub towers: Vec<MapTower>,
}

/// The extremes of a map's tower models: what the segment step takes a tower's
/// shape to be.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct TowerEnvelope {
    /// The tallest model, m.
    pub max_height_m: f32,
    /// The farthest any model reaches at each height.
    #[serde(skip)]
    pub profile: Profile,
}

impl TowerEnvelope {
    pub fn of_models<'a>(models: impl IntoIterator<Item = &'a TowerModel>) -> Self {
        models.into_iter().fold(Self::default(), |e, m| Self {
            max_height_m: e.max_height_m.max(m.height_m),
            profile: e.profile.widest(&m.profile),
        })
    }
}

/// Points kept per model at most: the nearest-neighbour grid answers in the same
/// time whatever the model's size, but estimating its symmetry does not.
pub const MAX_MODEL_POINTS: usize = 8000;

/// A model cloud sampled as the filter samples a scan: the centroids of voxels
/// of the filter's default leaf, coarser only beyond [`MAX_MODEL_POINTS`]. ICP
/// pairs each scan centroid, which lies inside a member, with the nearest model
/// point; raw survey points lie on the members' skin and a sparse model's far
/// apart along them, and either way the minimum settles a few tenths of a degree
/// off, which the lever arm to the sensor turns into decimetres (ICP started at
/// the truth on real tower 010, every survey point as the model, no conductors:
/// it drifts 0.045 m on average and 0.147 m at most from raw points, 0.030 and
/// 0.076 m from centroids).
pub fn model_points(points: &[PointXYZI]) -> Vec<PointXYZI> {
    // The voxel grid leaves non-finite points out itself.
    let sampled = voxel_downsample(
        points,
        &VoxelParams {
            leaf_m: DEFAULT_LEAF_M,
            min_points: 1,
        },
    );
    if sampled.len() > MAX_MODEL_POINTS {
        downsample_to(&sampled, MAX_MODEL_POINTS)
    } else {
        sampled
    }
}

impl TowerModel {
    /// Prepares a model cloud given in the tower frame.
    pub fn new(
        name: &str,
        points: &[PointXYZI],
        symmetry: Option<u32>,
    ) -> Result<Self, ModelError> {
        const NEEDED: usize = 10;
        let points = model_points(points);
        let too_few = || ModelError::TooFewPoints {
            found: points.len(),
            needed: NEEDED,
        };
        if points.len() < NEEDED {
            return Err(too_few());
        }
        let spacing = mean_spacing(&points);
        // The voxel grid left only finite points, so the target always builds.
        let target = IcpTarget::new(&points, 10).ok_or_else(too_few)?;
        let symmetry = match symmetry {
            Some(0) => return Err(ModelError::Symmetry(0)),
            Some(n) => n,
            None => estimate_symmetry(&points, &target).0,
        };
        Ok(Self {
            name: name.to_owned(),
            spacing_m: spacing,
            height_m: points.iter().map(|p| p.z).fold(0.0, f32::max),
            radius_m: points.iter().map(|p| p.x.hypot(p.y)).fold(0.0, f32::max),
            profile: Profile::of(&points),
            points,
            target,
            symmetry,
        })
    }

    /// Reads a model file (PCD, PLY, LAS, text or npy), crops and shifts it.
    pub fn load(
        name: &str,
        path: &Path,
        crop: Option<([f32; 3], [f32; 3])>,
        origin: [f32; 3],
        symmetry: Option<u32>,
    ) -> Result<Self, ModelError> {
        Self::from_source(
            name,
            &ModelSource {
                path,
                crop,
                origin,
                at_base: false,
                half: Half::All,
                lines: None,
            },
            symmetry,
        )
    }

    /// A model from the points `source` names (its conductors are not the tower's).
    pub fn from_source(
        name: &str,
        source: &ModelSource<'_>,
        symmetry: Option<u32>,
    ) -> Result<Self, ModelError> {
        let points = read_model_source(&ModelSource {
            lines: None,
            ..*source
        })?;
        Self::new(name, &to_points(&points.tower), symmetry).map_err(|e| ModelError::In {
            path: source.path.to_owned(),
            error: Box::new(e),
        })
    }
}

/// Pylons in the local frame, each turned along its line.
fn surveyed_towers(
    pylons: &[crate::io::cloud::pylons::Pylon],
    [lat, lon, alt]: [f64; 3],
    first_id: u32,
    model: usize,
) -> Vec<MapTower> {
    let frame = crate::geo::LocalFrame::new(lat, lon, alt);
    let at: Vec<[f64; 3]> = pylons
        .iter()
        .map(|p| frame.enu(p.lat_deg, p.lon_deg, p.alt_m))
        .collect();
    let unit = |a: &[f64; 3], b: &[f64; 3]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let n = dx.hypot(dy).max(1e-9);
        [dx / n, dy / n]
    };
    (0..at.len())
        .map(|k| {
            let spans = [
                k.checked_sub(1).map(|j| unit(&at[j], &at[k])),
                at.get(k + 1).map(|b| unit(&at[k], b)),
            ];
            let [dx, dy] = spans
                .iter()
                .flatten()
                .fold([0.0, 0.0], |s, d| [s[0] + d[0], s[1] + d[1]]);
            MapTower {
                id: first_id + k as u32,
                position: at[k],
                yaw: if dx == 0.0 && dy == 0.0 {
                    0.0
                } else {
                    dy.atan2(dx)
                },
                model,
            }
        })
        .collect()
}

impl TowerMap {
    /// The map a stage's `map` parameter names; its error says what is wrong.
    pub fn load_param(path: &Path) -> Result<Self, MapError> {
        if path.as_os_str().is_empty() {
            return Err(MapError::NoMap);
        }
        Self::load(path)
    }

    pub fn load(path: &Path) -> Result<Self, MapError> {
        let (path, _) = crate::map_file::without_data(path);
        let path = path.as_path();
        let file = path.display().to_string();
        let text = crate::toml_file::read(path)?;
        let map: MapFile = crate::toml_file::parse(&text, &file)?;
        let base = path.parent().unwrap_or(Path::new("."));
        let mut models = Vec::new();
        let mut index = BTreeMap::new();
        for (name, m) in &map.models {
            let crop = match (m.crop_min, m.crop_max) {
                (Some(lo), Some(hi)) => Some((lo, hi)),
                (None, None) => None,
                _ => {
                    return Err(MapError::HalfCrop {
                        file,
                        model: name.clone(),
                    })
                }
            };
            let path = resolve_path(&m.file, base);
            let model = TowerModel::from_source(
                name,
                &ModelSource {
                    path: &path,
                    crop,
                    origin: m.origin,
                    at_base: m.base_centre,
                    half: m.render.other(),
                    lines: None,
                },
                m.symmetry,
            )
            .map_err(|error| MapError::Model {
                file: file.clone(),
                model: name.clone(),
                error,
            })?;
            index.insert(name.clone(), models.len());
            models.push(model);
        }
        let mut towers = Vec::new();
        for t in &map.towers {
            let Some(&model) = index.get(t.model.get_ref()) else {
                let unknown = format!("towers.model: unknown model `{}`", t.model.get_ref());
                return Err(TomlFileError::at(&file, &text, t.model.span().start, unknown).into());
            };
            towers.push(MapTower {
                id: t.id,
                position: [t.x, t.y, t.z],
                yaw: t.yaw_deg.to_radians(),
                model,
            });
        }
        for survey in &map.survey {
            let Some(&model) = index.get(survey.model.get_ref()) else {
                let unknown = format!("survey.model: unknown model `{}`", survey.model.get_ref());
                return Err(
                    TomlFileError::at(&file, &text, survey.model.span().start, unknown).into(),
                );
            };
            let pylons = crate::io::cloud::pylons::read(&resolve_path(&survey.file, base))
                .map_err(|e| TomlFileError::semantic(&file, format!("survey: {e}")))?;
            towers.extend(surveyed_towers(
                &pylons,
                survey.origin,
                survey.first_id,
                model,
            ));
        }
        if towers.is_empty() {
            return Err(TomlFileError::semantic(&file, "no [[towers]] or [[survey]]").into());
        }
        Ok(Self { models, towers })
    }

    /// The envelope of the models the map's towers use.
    pub fn envelope(&self) -> TowerEnvelope {
        TowerEnvelope::of_models(
            self.models
                .iter()
                .enumerate()
                .filter(|(i, _)| self.towers.iter().any(|t| t.model == *i))
                .map(|(_, m)| m),
        )
    }

    /// The map tower nearest to `world_xy` within `gate_m`, with its distance.
    pub fn nearest(&self, world_xy: [f64; 2], gate_m: f64) -> Option<(&MapTower, f64)> {
        self.towers
            .iter()
            .map(|t| {
                let d = (t.position[0] - world_xy[0]).hypot(t.position[1] - world_xy[1]);
                (t, d)
            })
            .filter(|(_, d)| *d <= gate_m)
            .min_by(|a, b| a.1.total_cmp(&b.1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 50 m lattice column: four legs 4 m apart and a square of braces every
    /// metre, a point every 5 cm: about 1 km of members.
    fn tall_column() -> Vec<PointXYZI> {
        let mut pts = Vec::new();
        let corners = [[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]];
        for c in corners {
            pts.extend((0..1000).map(|k| PointXYZI::new(c[0], c[1], k as f32 * 0.05, 0.0)));
        }
        for level in 0..50 {
            for side in 0..4 {
                let (a, b) = (corners[side], corners[(side + 1) % 4]);
                pts.extend((0..80).map(|k| {
                    let t = k as f32 / 80.0;
                    PointXYZI::new(
                        a[0] + t * (b[0] - a[0]),
                        a[1] + t * (b[1] - a[1]),
                        level as f32,
                        0.0,
                    )
                }));
            }
        }
        pts
    }

    #[test]
    fn a_model_is_sampled_as_a_scan_is_whatever_its_size() {
        let pts = tall_column();
        let model = TowerModel::new("column", &pts, Some(4)).unwrap();
        // A thousand points, the original method's, would lie a metre apart on
        // it; the filter's voxels, a quarter of one.
        assert!(model.points.len() > 3000, "{}", model.points.len());
        assert!(model.points.len() <= MAX_MODEL_POINTS);
        assert!(
            (model.spacing_m - DEFAULT_LEAF_M as f64).abs() < 0.05,
            "spacing {} m with {} points",
            model.spacing_m,
            model.points.len()
        );
        // Denser than the cap, it is thinned to the cap.
        let dense: Vec<PointXYZI> = (0..40_000)
            .map(|k| PointXYZI::new((k % 200) as f32 * 0.3, (k / 200) as f32 * 0.3, 0.0, 0.0))
            .collect();
        let n = model_points(&dense).len();
        assert!(
            n <= MAX_MODEL_POINTS && n > MAX_MODEL_POINTS * 9 / 10,
            "{n}"
        );
    }

    #[test]
    fn a_model_that_cannot_be_made_says_with_which_values() {
        let few: Vec<PointXYZI> = (0..4)
            .map(|k| PointXYZI::new(k as f32, 0.0, 0.0, 0.0))
            .collect();
        assert!(matches!(
            TowerModel::new("few", &few, None),
            Err(ModelError::TooFewPoints {
                found: 4,
                needed: 10
            })
        ));
        assert!(matches!(
            TowerModel::new("column", &tall_column(), Some(0)),
            Err(ModelError::Symmetry(0))
        ));
        let file = std::env::temp_dir().join(format!("pyl-few-{}.xyz", std::process::id()));
        std::fs::write(&file, "0 0 0\n1 0 0\n2 0 0\n").unwrap();
        let Err(err) = TowerModel::load("few", &file, None, [0.0; 3], None) else {
            panic!("a model of three points");
        };
        std::fs::remove_file(&file).unwrap();
        assert!(
            matches!(&err, ModelError::In { path, error }
                if *path == file && matches!(**error, ModelError::TooFewPoints { found: 3, .. })),
            "{err:?}"
        );
        assert!(
            err.to_string().starts_with(&file.display().to_string()),
            "{err}"
        );
        assert!(matches!(
            TowerMap::load_param(Path::new("")),
            Err(MapError::NoMap)
        ));
    }
}
