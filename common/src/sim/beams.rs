//! The beam geometry of the Ouster OS0-128: elevation and azimuth offset per beam,
//! the beam-origin offset and the lidar-to-sensor transform, as the sensor reports
//! them in its metadata (ouster-sdk conventions).

use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion};

#[derive(Debug, Clone)]
pub struct BeamTable {
    pub altitudes_deg: Vec<f32>,
    pub azimuths_deg: Vec<f32>,
    pub beam_origin_m: f32,
    pub lidar_to_sensor: Isometry3<f32>,
    /// Where the table came from (file, or the nominal fallback).
    pub source: String,
}

#[derive(Debug, thiserror::Error)]
pub enum BeamTableError {
    #[error("{file}: {reason}")]
    Invalid { file: String, reason: String },
}

#[derive(serde::Deserialize)]
struct Json {
    beam_altitude_angles_deg: Vec<f32>,
    beam_azimuth_angles_deg: Vec<f32>,
    lidar_origin_to_beam_origin_mm: f32,
    lidar_to_sensor_transform: Vec<f32>,
}

impl BeamTable {
    /// Reads the sensor's beam intrinsics JSON (`beam_altitude_angles_deg`,
    /// `beam_azimuth_angles_deg`, `lidar_origin_to_beam_origin_mm`,
    /// `lidar_to_sensor_transform` as a row-major 4x4 with mm translation).
    pub fn from_json(path: &Path) -> Result<Self, BeamTableError> {
        let file = path.display().to_string();
        let err = |reason: String| BeamTableError::Invalid {
            file: file.clone(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let j: Json = serde_json::from_str(&text)
            .map_err(|e| err(format!("line {}, column {}: {e}", e.line(), e.column())))?;
        if j.beam_altitude_angles_deg.is_empty()
            || j.beam_altitude_angles_deg.len() != j.beam_azimuth_angles_deg.len()
        {
            return Err(err(format!(
                "beam_altitude_angles_deg ({}) and beam_azimuth_angles_deg ({}) must be non-empty and of equal length",
                j.beam_altitude_angles_deg.len(),
                j.beam_azimuth_angles_deg.len()
            )));
        }
        if j.lidar_to_sensor_transform.len() != 16 {
            return Err(err(format!(
                "lidar_to_sensor_transform has {} values, not 16",
                j.lidar_to_sensor_transform.len()
            )));
        }
        let m = &j.lidar_to_sensor_transform;
        let rot = Matrix3::new(m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]);
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&rot));
        let translation = Translation3::new(m[3], m[7], m[11]);
        Ok(Self {
            altitudes_deg: j.beam_altitude_angles_deg,
            azimuths_deg: j.beam_azimuth_angles_deg,
            beam_origin_m: j.lidar_origin_to_beam_origin_mm / 1000.0,
            lidar_to_sensor: Isometry3::from_parts(
                Translation3::new(
                    translation.x / 1000.0,
                    translation.y / 1000.0,
                    translation.z / 1000.0,
                ),
                rotation,
            ),
            source: file,
        })
    }

    /// A nominal OS0-128 (uniform 90 deg span, no azimuth stagger), for machines
    /// without the real calibration file.
    pub fn nominal() -> Self {
        let n = 128;
        Self {
            altitudes_deg: (0..n)
                .map(|i| 45.0 - 90.0 * i as f32 / (n - 1) as f32)
                .collect(),
            azimuths_deg: vec![0.0; n],
            beam_origin_m: 0.027,
            lidar_to_sensor: Isometry3::from_parts(
                Translation3::new(0.0, 0.0, 0.038),
                UnitQuaternion::from_euler_angles(0.0, 0.0, core::f32::consts::PI),
            ),
            source: "nominal OS0-128 table (no calibration file)".into(),
        }
    }

    /// The real table from `$PYLONLOC_DATA/ouster/os0_128_beam_intrinsics.json` when
    /// present, else the nominal one.
    pub fn os0_128(data_dir: &Path) -> Result<Self, BeamTableError> {
        let path = data_dir.join("ouster/os0_128_beam_intrinsics.json");
        if path.is_file() {
            Self::from_json(&path)
        } else {
            Ok(Self::nominal())
        }
    }

    pub fn beams(&self) -> usize {
        self.altitudes_deg.len()
    }
}
