//! Scenario files (TOML): the scene, the flight, the sensors and the seed. Errors
//! name the file, line, column and field.

use std::collections::BTreeMap;
use std::path::Path;

use toml::Spanned;

use super::flight_controller::{CompassConfig, FcuConfig};
use super::gnss::GpsConfig;
use super::lidar::LidarConfig;
use super::scene::{Distractor, Ground};
use super::trajectory::TrajectorySpec;
use crate::invalid::Invalid;
pub use crate::map_file::{data_dir, resolve_path, without_data, TowerSpec};

/// What is wrong with a scenario file.
pub use crate::toml_file::TomlFileError as ScenarioError;

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    pub seed: u64,
    /// Flight length; 0 takes the trajectory's own length.
    #[serde(default)]
    pub duration_s: f64,
    #[serde(default)]
    pub lidar: LidarConfig,
    #[serde(default)]
    pub ground: Ground,
    pub models: BTreeMap<String, ModelSpec>,
    pub towers: Vec<TowerSpec>,
    #[serde(default)]
    pub conductors: Vec<ConductorSpec>,
    #[serde(default)]
    pub distractors: Vec<Distractor>,
    pub trajectory: TrajectorySpec,
    #[serde(default)]
    pub gps: GpsConfig,
    #[serde(default)]
    pub compass: CompassConfig,
    #[serde(default)]
    pub fcu: FcuConfig,
    #[serde(default)]
    pub mount: Mount,
    /// Sensor faults during the flight.
    #[serde(default)]
    pub faults: Vec<super::faults::Fault>,
    /// The scenario flown instead when a file this one reads from
    /// `$PYLONLOC_DATA` is missing ([`without_data`]), relative to this file.
    #[serde(default)]
    pub without_data: Option<String>,
}

/// A tower model: a PCD file, or pylonloc's generator.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSpec {
    /// PCD path, relative to the scenario file; `${PYLONLOC_DATA}` expands to the data folder.
    pub file: Spanned<String>,
    /// Keep only the points inside this box (model frame), e.g. one tower of a line.
    pub crop_min: Option<[f32; 3]>,
    pub crop_max: Option<[f32; 3]>,
    /// Subtract this from every point so the base centre is the origin.
    #[serde(default)]
    pub origin: [f32; 3],
    /// Put the origin at the base centre of the file's points instead (survey
    /// files in a projected frame).
    #[serde(default)]
    pub base_centre: bool,
    /// Which half of the file's points the flight renders (`all`, `even`, `odd`);
    /// the map (the icp and segment stages) takes the other half, so the
    /// localiser's model is never the points the sensor sees.
    #[serde(default)]
    pub render: crate::perception::model::Half,
    /// The conductors the survey labelled beside the tower (same frame as
    /// `file`), rendered as spheres of `line_radius_m`; never part of the map.
    pub lines: Option<Spanned<String>>,
    #[serde(default = "default_line_radius")]
    pub line_radius_m: f32,
    pub disc_radius_m: f32,
    pub symmetry: u32,
    /// Conductor attachment points in the model frame.
    #[serde(default)]
    pub attach: Vec<[f32; 3]>,
}

/// Conductors between two towers: one per attachment point of the first tower,
/// hung to the same attachment point of the second.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConductorSpec {
    pub from: Spanned<u32>,
    pub to: Spanned<u32>,
    pub sag_m: f32,
    #[serde(default = "default_conductor_radius")]
    pub radius_m: f32,
}

fn default_line_radius() -> f32 {
    0.05
}

fn default_conductor_radius() -> f32 {
    0.015
}

/// Where the LiDAR sits on the UAV body.
#[derive(Debug, Clone, Copy, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Mount {
    pub z_m: f32,
}

impl Default for Mount {
    fn default() -> Self {
        Self { z_m: 0.09 }
    }
}

impl Scenario {
    pub fn load(path: &Path) -> Result<(Self, String), ScenarioError> {
        let text = crate::toml_file::read(path)?;
        let scenario = Self::parse(&text, &path.display().to_string())?;
        Ok((scenario, text))
    }

    pub fn parse(text: &str, file: &str) -> Result<Self, ScenarioError> {
        let scenario: Scenario = crate::toml_file::parse(text, file)?;
        scenario.validate(text, file)?;
        Ok(scenario)
    }

    fn validate(&self, text: &str, file: &str) -> Result<(), ScenarioError> {
        let semantic = |message: String| ScenarioError::semantic(file, message);
        // At the line of the value refused.
        let refused = |e: Invalid| match crate::text_position::locate_key(text, &e.key) {
            Some((line, column)) => ScenarioError::Invalid {
                file: file.to_owned(),
                line,
                column,
                message: e.to_string(),
            },
            None => semantic(e.to_string()),
        };
        self.lidar
            .validate()
            .map_err(|e| refused(e.under("lidar")))?;
        self.gps.validate().map_err(|e| refused(e.under("gps")))?;
        if self.towers.is_empty() {
            return Err(semantic("no [[towers]]".into()));
        }
        for (i, f) in self.faults.iter().enumerate() {
            f.validate()
                .map_err(|e| semantic(format!("[[faults]] #{}: {e}", i + 1)))?;
        }
        for t in &self.towers {
            if !self.models.contains_key(t.model.get_ref()) {
                let known: Vec<_> = self.models.keys().collect();
                return Err(ScenarioError::at(
                    file,
                    text,
                    t.model.span().start,
                    format!(
                        "towers.model: unknown model `{}` (models: {known:?})",
                        t.model.get_ref()
                    ),
                ));
            }
        }
        for c in &self.conductors {
            for end in [&c.from, &c.to] {
                if !self.towers.iter().any(|t| t.id == *end.get_ref()) {
                    return Err(ScenarioError::at(
                        file,
                        text,
                        end.span().start,
                        format!("conductors: no tower with id {}", end.get_ref()),
                    ));
                }
            }
        }
        for (name, m) in &self.models {
            if m.disc_radius_m.is_nan() || m.disc_radius_m <= 0.0 || m.symmetry == 0 {
                return Err(ScenarioError::at(
                    file,
                    text,
                    m.file.span().start,
                    format!("models.{name}: disc_radius_m must be > 0 and symmetry >= 1"),
                ));
            }
        }
        Ok(())
    }
}
