//! A tower's shape as a point cloud in its own frame (z up, base centre at the
//! origin), with what the simulator and the ICP stage need to know about it.

use std::path::Path;

use super::geometry::V3;

#[derive(Debug, Clone)]
pub struct TowerModel {
    pub name: String,
    pub points: Vec<V3>,
    /// Radius of the disc each model point is rendered as, m.
    pub disc_radius_m: f32,
    /// Conductor attachment points (cross-arm tips) in the tower frame.
    pub attach: Vec<V3>,
    /// n-fold symmetry about the vertical axis (2 for a Danube tower): the ICP
    /// heading is ambiguous by multiples of 2 pi / n.
    pub symmetry: u32,
}

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{file}: {reason}")]
    Read { file: String, reason: String },
}

impl TowerModel {
    pub fn height_m(&self) -> f32 {
        self.points.iter().map(|p| p.z).fold(0.0, f32::max)
    }

    /// Reads x, y, z of a PCD file (ascii, binary or binary_compressed; padding
    /// fields allowed), keeping the points inside `crop` (min, max) if given.
    pub fn points_from_pcd(
        path: &Path,
        crop: Option<([f32; 3], [f32; 3])>,
    ) -> Result<Vec<V3>, ModelError> {
        let file = path.display().to_string();
        let err = |reason: String| ModelError::Read {
            file: file.clone(),
            reason,
        };
        let cloud = crate::io::pcd::read_xyz(path).map_err(|e| err(e.to_string()))?;
        let inside =
            |p: &V3| crop.is_none_or(|(lo, hi)| (0..3).all(|i| p[i] >= lo[i] && p[i] <= hi[i]));
        let points: Vec<V3> = cloud
            .into_iter()
            .map(|p| V3::new(p[0], p[1], p[2]))
            .filter(|p| p.iter().all(|c| c.is_finite()) && inside(p))
            .collect();
        if points.is_empty() {
            return Err(err("no finite point (inside the crop box)".into()));
        }
        Ok(points)
    }
}
