//! `pylonloc model`: make a tower model from a mesh or from scans, and describe one.

use std::path::{Path, PathBuf};

use nalgebra::Isometry3;
use pylonloc_common::io::cloud_file;
use pylonloc_common::io::mesh::read_triangles;
use pylonloc_common::io::pcd::{write_xyzi, Viewpoint};
use pylonloc_common::msg::PointXYZI;
use pylonloc_common::perception::bounds;
use pylonloc_common::perception::cluster::{euclidean_clusters, ClusterParams};
use pylonloc_common::perception::ground::{remove_ground_into, GroundParams};
use pylonloc_common::perception::icp::IcpTarget;
use pylonloc_common::perception::model::{
    downsample_to, estimate_symmetry, level_and_center, sample_mesh, to_points, transformed,
};

const IDENTITY: Viewpoint = Viewpoint {
    translation: [0.0; 3],
    rotation_wxyz: [1.0, 0.0, 0.0, 0.0],
};

fn write(out: &Path, points: &[PointXYZI]) -> Result<(), String> {
    if points.is_empty() {
        return Err("no points left for the model".into());
    }
    write_xyzi(out, points, points.len(), IDENTITY).map_err(|e| e.to_string())
}

pub fn from_mesh(mesh: &Path, n: usize, seed: u64, out: &Path) -> Result<String, String> {
    let triangles = read_triangles(mesh).map_err(|e| e.to_string())?;
    let points = sample_mesh(&triangles, n, seed);
    write(out, &points)?;
    Ok(format!(
        "{} points sampled from {} triangles of {}, written to {}",
        points.len(),
        triangles.len(),
        mesh.display(),
        out.display()
    ))
}

/// `x0,y0,z0,x1,y1,z1`.
fn crop_arg(s: &str) -> Result<([f32; 3], [f32; 3]), String> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("--crop {s}: expected x0,y0,z0,x1,y1,z1"))?;
    match v.as_slice() {
        [a, b, c, d, e, f] => Ok(([*a, *b, *c], [*d, *e, *f])),
        _ => Err(format!("--crop {s}: expected x0,y0,z0,x1,y1,z1")),
    }
}

pub fn from_scan(
    scans: &[PathBuf],
    crop: Option<&str>,
    level: bool,
    n: usize,
    out: &Path,
) -> Result<String, String> {
    // Merge the scans in the frame their VIEWPOINTs share (the world).
    let mut merged = Vec::new();
    for scan in scans {
        let file = cloud_file::read(scan).map_err(|e| e.to_string())?;
        let pose = file
            .viewpoint
            .map_or(Isometry3::identity(), |vp| vp.isometry());
        let finite: Vec<PointXYZI> = to_points(&file.points)
            .into_iter()
            .filter(|p| p.is_finite())
            .collect();
        merged.extend(transformed(&finite, &pose));
    }
    if let Some(c) = crop {
        let (lo, hi) = crop_arg(c)?;
        merged.retain(|p| {
            let v = [p.x, p.y, p.z];
            (0..3).all(|i| v[i] >= lo[i] && v[i] <= hi[i])
        });
    }
    let mut no_ground = Vec::new();
    remove_ground_into(&merged, &GroundParams::default(), &mut no_ground);
    let clusters = euclidean_clusters(
        &no_ground,
        &ClusterParams {
            tolerance_m: 0.8,
            min_points: 10,
            max_points: usize::MAX,
            ..Default::default()
        },
    );
    let tower: Vec<PointXYZI> = clusters
        .first()
        .ok_or("no cluster left after ground removal (try --crop)")?
        .iter()
        .map(|&i| no_ground[i as usize])
        .collect();
    // Level after thinning, so that the base really is at z = 0.
    let model = level_and_center(&downsample_to(&tower, n), level);
    write(out, &model)?;
    Ok(format!(
        "{} points of the tower cluster ({} of {} merged points), centred on its base{}, written to {}",
        model.len(),
        tower.len(),
        merged.len(),
        if level { " and levelled by its main axis" } else { "" },
        out.display()
    ))
}

pub fn info(model: &Path) -> Result<String, String> {
    let file = cloud_file::read(model).map_err(|e| e.to_string())?;
    let points: Vec<PointXYZI> = to_points(&file.points)
        .into_iter()
        .filter(|p| p.is_finite())
        .collect();
    let (lo, hi) = bounds(points.iter().map(PointXYZI::xyz))
        .ok_or_else(|| format!("{}: no finite points", model.display()))?;
    let thinned = downsample_to(
        &points,
        pylonloc_common::perception::tower_map::MODEL_POINTS,
    );
    let (symmetry, matches) = IcpTarget::new(&thinned, 10).map_or((1, Vec::new()), |target| {
        estimate_symmetry(&thinned, &target)
    });
    let json = serde_json::json!({
        "file": model.display().to_string(),
        "points": points.len(),
        "min": lo,
        "max": hi,
        "extent": [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]],
        "symmetry": symmetry,
        "heading_ambiguity_deg": 360.0 / symmetry as f64,
        "self_matches": matches,
    });
    serde_json::to_string_pretty(&json).map_err(|e| e.to_string())
}
