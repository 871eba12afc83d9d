//! A point cloud from whatever file a user has: PCD (ascii, binary,
//! binary_compressed), PLY (ascii, binary), LAS (ASPRS 1.0-1.4, as CloudCompare
//! exports it; the `las` crate) or plain x y z text.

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
        "las" => Ok(CloudFile {
            points: read_las(path)?,
            viewpoint: None,
        }),
        "xyz" | "txt" | "asc" => Ok(CloudFile {
            points: read_xyz_text(path)?,
            viewpoint: None,
        }),
        other => Err(FileError::new(
            path,
            format!("unknown point-cloud format `.{other}` (expected .pcd, .ply, .las or .xyz)"),
        )),
    }
}

/// LAS points in the file's own coordinates (scale and offset applied). A tower
/// model is small and local, so f32 keeps millimetres; a georeferenced file (UTM
/// offsets of 10^5-10^6 m) would lose them and is refused with the reason.
fn read_las(path: &Path) -> Result<Vec<[f32; 3]>, FileError> {
    let mut reader = las::Reader::from_path(path).map_err(|e| FileError::new(path, e))?;
    let bounds = reader.header().bounds();
    let far = [bounds.min.x, bounds.min.y, bounds.max.x, bounds.max.y]
        .iter()
        .map(|v| v.abs())
        .fold(0.0, f64::max);
    if far > 100_000.0 {
        return Err(FileError::new(
            path,
            format!(
                "points up to {far:.0} m from the origin (georeferenced?): move the model's origin to its base first"
            ),
        ));
    }
    // The count is the header's word: a damaged one must not reserve gigabytes.
    let mut points = Vec::with_capacity(reader.header().number_of_points().min(1 << 22) as usize);
    for (i, point) in reader.points().enumerate() {
        let p = point.map_err(|e| FileError::new(path, format!("point {i}: {e}")))?;
        points.push([p.x as f32, p.y as f32, p.z as f32]);
    }
    Ok(points)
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
