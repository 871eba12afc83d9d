//! Triangle meshes (STL, OBJ, PLY) for sampling tower models from CAD or
//! photogrammetry, through stl_io, tobj and ply-rs-bw.

use std::path::Path;

use crate::io::{extension, FileError};

pub type Triangle = [[f32; 3]; 3];

/// Every triangle of the mesh (polygons fanned into triangles).
pub fn read_triangles(path: &Path) -> Result<Vec<Triangle>, FileError> {
    let err = |reason: String| FileError::new(path, reason);
    let (vertices, polygons): (Vec<[f32; 3]>, Vec<Vec<u32>>) = match extension(path).as_str() {
        "stl" => {
            let mut file = std::fs::File::open(path).map_err(|e| err(e.to_string()))?;
            let mesh = stl_io::read_stl(&mut file)
                .map_err(|e| err(format!("not a valid STL file: {e}")))?;
            let vertices = mesh.vertices.iter().map(|v| v.0).collect();
            let faces = mesh
                .faces
                .iter()
                .map(|f| f.vertices.iter().map(|&i| i as u32).collect())
                .collect();
            (vertices, faces)
        }
        "obj" => {
            let (models, _) = tobj::load_obj(
                path,
                &tobj::LoadOptions {
                    triangulate: true,
                    ..Default::default()
                },
            )
            .map_err(|e| err(format!("not a valid OBJ file: {e}")))?;
            let mut vertices = Vec::new();
            let mut faces = Vec::new();
            for m in &models {
                let base = vertices.len() as u32;
                vertices.extend(m.mesh.positions.chunks_exact(3).map(|p| [p[0], p[1], p[2]]));
                faces.extend(
                    m.mesh
                        .indices
                        .chunks_exact(3)
                        .map(|t| t.iter().map(|&i| base + i).collect()),
                );
            }
            (vertices, faces)
        }
        "ply" => {
            let ply = super::ply::read(path)?;
            (ply.vertices, ply.faces)
        }
        other => {
            return Err(err(format!(
                "unknown mesh format `.{other}` (expected .stl, .obj or .ply)"
            )))
        }
    };
    let mut triangles = Vec::new();
    for poly in &polygons {
        let v = |k: usize| vertices.get(poly[k] as usize).copied();
        for k in 1..poly.len().saturating_sub(1) {
            match (v(0), v(k), v(k + 1)) {
                (Some(a), Some(b), Some(c)) => triangles.push([a, b, c]),
                _ => return Err(err("face refers to a vertex that does not exist".into())),
            }
        }
    }
    if triangles.is_empty() {
        return Err(err(
            "no triangles (is it a point cloud? use `model from-scan`)".into(),
        ));
    }
    Ok(triangles)
}
