//! A tower's shape as a point cloud in its own frame (z up, base centre at the
//! origin), with what the simulator and the ICP stage need to know about it.

use super::geometry::V3;

#[derive(Debug, Clone)]
pub struct TowerModel {
    pub name: String,
    pub points: Vec<V3>,
    /// Radius of the disc each model point is rendered as, m.
    pub disc_radius_m: f32,
    /// Conductor points surveyed with the tower, rendered as spheres of
    /// `line_radius_m` (tower frame).
    pub lines: Vec<V3>,
    pub line_radius_m: f32,
    /// Conductor attachment points (cross-arm tips) in the tower frame.
    pub attach: Vec<V3>,
    /// n-fold symmetry about the vertical axis (2 for a Danube tower): the ICP
    /// heading is ambiguous by multiples of 2 pi / n.
    pub symmetry: u32,
}

impl TowerModel {
    pub fn height_m(&self) -> f32 {
        self.points.iter().map(|p| p.z).fold(0.0, f32::max)
    }
}
