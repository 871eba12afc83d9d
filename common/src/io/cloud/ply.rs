//! PLY files (ascii and binary, as CloudCompare and most scanners export them)
//! through the ply-rs-bw crate: vertex positions and, for meshes, faces.

use std::path::Path;

use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};

use crate::io::FileError;

/// Vertices and polygons (vertex indices) of a PLY file; `faces` is empty for a point cloud.
#[derive(Debug, Clone, Default)]
pub struct PlyData {
    pub vertices: Vec<[f32; 3]>,
    pub faces: Vec<Vec<u32>>,
}

fn scalar(p: &Property) -> Option<f64> {
    Some(match *p {
        Property::Char(v) => v as f64,
        Property::UChar(v) => v as f64,
        Property::Short(v) => v as f64,
        Property::UShort(v) => v as f64,
        Property::Int(v) => v as f64,
        Property::UInt(v) => v as f64,
        Property::Float(v) => v as f64,
        Property::Double(v) => v,
        _ => return None,
    })
}

fn index_list(p: &Property) -> Option<Vec<u32>> {
    let cast = |v: Vec<i64>| v.into_iter().map(|i| u32::try_from(i).ok()).collect();
    match p {
        Property::ListChar(v) => cast(v.iter().map(|&i| i as i64).collect()),
        Property::ListUChar(v) => cast(v.iter().map(|&i| i as i64).collect()),
        Property::ListShort(v) => cast(v.iter().map(|&i| i as i64).collect()),
        Property::ListUShort(v) => cast(v.iter().map(|&i| i as i64).collect()),
        Property::ListInt(v) => cast(v.iter().map(|&i| i as i64).collect()),
        Property::ListUInt(v) => cast(v.iter().map(|&i| i as i64).collect()),
        _ => None,
    }
}

pub fn read(path: &Path) -> Result<PlyData, FileError> {
    let err = |reason: String| FileError::new(path, reason);
    let mut file = std::fs::File::open(path).map_err(|e| err(e.to_string()))?;
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut file)
        .map_err(|e| err(format!("not a valid PLY file: {e}")))?;
    let vertex = ply
        .payload
        .get("vertex")
        .ok_or_else(|| err("no `vertex` element".into()))?;
    let mut vertices = Vec::with_capacity(vertex.len());
    for (n, v) in vertex.iter().enumerate() {
        let coord = |k: &str| {
            v.get(k)
                .and_then(scalar)
                .ok_or_else(|| err(format!("vertex {n}: no numeric `{k}` property")))
        };
        vertices.push([coord("x")? as f32, coord("y")? as f32, coord("z")? as f32]);
    }
    let mut faces = Vec::new();
    if let Some(face) = ply.payload.get("face") {
        for (n, f) in face.iter().enumerate() {
            let list = f
                .get("vertex_indices")
                .or_else(|| f.get("vertex_index"))
                .and_then(index_list)
                .ok_or_else(|| err(format!("face {n}: no `vertex_indices` list")))?;
            if let Some(&bad) = list.iter().find(|&&i| i as usize >= vertices.len()) {
                return Err(err(format!(
                    "face {n}: vertex index {bad} out of range ({} vertices)",
                    vertices.len()
                )));
            }
            faces.push(list);
        }
    }
    Ok(PlyData { vertices, faces })
}
