//! A point cloud from whatever file a user has: PCD (ascii, binary,
//! binary_compressed), PLY (ascii, binary) or plain x y z text.

use std::path::Path;

use super::pcd::Viewpoint;
use super::{extension, FileError};

#[derive(Debug, Clone, Default)]
pub struct CloudFile {
    /// x, y, z of every point, NaN ones included.
    pub points: Vec<[f32; 3]>,
    /// The sensor pose stored with the cloud (PCD VIEWPOINT), if not the identity.
    pub viewpoint: Option<Viewpoint>,
}

pub fn read(path: &Path) -> Result<CloudFile, FileError> {
    match extension(path).as_str() {
        "pcd" => {
            let (points, viewpoint) = super::pcd::read_xyz_with_viewpoint(path)?;
            Ok(CloudFile { points, viewpoint })
        }
        "ply" => Ok(CloudFile {
            points: super::ply::read(path)?.vertices,
            viewpoint: None,
        }),
        "xyz" | "txt" | "asc" => Ok(CloudFile {
            points: read_xyz_text(path)?,
            viewpoint: None,
        }),
        other => Err(FileError::new(
            path,
            format!("unknown point-cloud format `.{other}` (expected .pcd, .ply or .xyz)"),
        )),
    }
}

/// CloudCompare's ASCII export: x y z first on each line, then anything.
fn read_xyz_text(path: &Path) -> Result<Vec<[f32; 3]>, FileError> {
    let text = std::fs::read_to_string(path).map_err(|e| FileError::new(path, e))?;
    let mut points = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("//") {
            continue;
        }
        let mut values = line
            .split(|c: char| c == ',' || c == ';' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map(str::parse::<f32>);
        match (values.next(), values.next(), values.next()) {
            (Some(Ok(x)), Some(Ok(y)), Some(Ok(z))) => points.push([x, y, z]),
            _ => {
                return Err(FileError::new(
                    path,
                    format!("line {}: expected x y z numbers", n + 1),
                ))
            }
        }
    }
    Ok(points)
}
