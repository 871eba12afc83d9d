//! `pylonloc model`: make a tower model from a mesh or from scans, and describe one.

use std::path::{Path, PathBuf};

use nalgebra::Isometry3;
use pylonloc_common::io::cloud;
use pylonloc_common::io::cloud::mesh::read_triangles;
use pylonloc_common::io::cloud::pcd::{write_xyzi, Viewpoint};
use pylonloc_common::msg::PointXYZI;
use pylonloc_common::perception::bounds;
use pylonloc_common::perception::icp::IcpTarget;
use pylonloc_common::perception::model::{
    dedup_exact, estimate_symmetry, level_and_center_at, model_from_cloud, sample_mesh, to_points,
    transformed, FromScanParams,
};
use pylonloc_common::perception::tower_map::model_points;
use pylonloc_common::perception::voxel::DEFAULT_LEAF_M;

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

/// A cloud file's finite points, without exact repeats (survey exports list
/// points twice), in the frame of `origin` (`None`: its own, which becomes the
/// origin of the files read after it), only `class` if given; and its sensor pose.
fn read_points(
    path: &Path,
    class: Option<u32>,
    origin: &mut Option<[f64; 3]>,
) -> Result<(Vec<PointXYZI>, Isometry3<f64>), String> {
    let mut file = cloud::read(path).map_err(|e| e.to_string())?;
    if let Some(c) = class {
        file.retain_class(c, path).map_err(|e| e.to_string())?;
    }
    let at = *origin.get_or_insert(file.origin);
    let mut xyz = file.points_at(at);
    xyz.retain(|p| p.iter().all(|v| v.is_finite()));
    dedup_exact(&mut xyz);
    if xyz.is_empty() {
        return Err(format!(
            "{}: no finite points{}",
            path.display(),
            class.map_or(String::new(), |c| format!(" of class {c}"))
        ));
    }
    let pose = file
        .viewpoint
        .map_or(Isometry3::identity(), |vp| vp.isometry());
    Ok((to_points(&xyz), pose))
}

pub fn from_scan(
    scans: &[PathBuf],
    crop: Option<&str>,
    class: Option<u32>,
    params: &FromScanParams,
    out: &Path,
) -> Result<String, String> {
    // Merge the scans in the frame their VIEWPOINTs share (the world), which for
    // georeferenced files is the first one's local origin.
    let activity = crate::progress::Activity::start("pylonloc model from-scan");
    let mut merged = Vec::new();
    let mut origin = None;
    for scan in scans {
        activity.step(&format!("reading {}", scan.display()));
        let (points, pose) = read_points(scan, class, &mut origin)?;
        merged.extend(transformed(&points, &pose));
    }
    if let Some(c) = crop {
        let (lo, hi) = crop_arg(c)?;
        merged.retain(|p| {
            let v = [p.x, p.y, p.z];
            (0..3).all(|i| v[i] >= lo[i] && v[i] <= hi[i])
        });
    }
    activity.step(&format!(
        "the tower in {} points: clusters, conductors, levelling, symmetry",
        merged.len()
    ));
    let model = model_from_cloud(&merged, params).map_err(|e| e.to_string())?;
    write(out, &model.points)?;
    drop(activity);
    // Where the map must put the tower: the base centre in the files' own frame.
    let at = origin.unwrap_or_default();
    let base = [0, 1, 2].map(|i| model.origin[i] as f64 + at[i]);
    Ok(format!(
        "{} points of the tower cluster ({} of {} merged points{}), centred on its base{}, written to {}\norigin {:.3} {:.3} {:.3}",
        model.points.len(),
        model.cluster_points - model.conductor_points,
        merged.len(),
        if params.cut_conductors {
            format!("; {} taken as conductors", model.conductor_points)
        } else {
            String::new()
        },
        if params.level { " and levelled by its main axis" } else { "" },
        out.display(),
        base[0],
        base[1],
        base[2],
    ))
}

pub fn info(model: &Path, class: Option<u32>) -> Result<String, String> {
    let (points, _) = read_points(model, class, &mut None)?;
    let (lo, hi) = bounds(points.iter().map(PointXYZI::xyz))
        .ok_or_else(|| format!("{}: no finite points", model.display()))?;
    let symmetry_of = |points: &[PointXYZI]| {
        // As the loader samples it, so that the symmetry is the one a flight uses.
        let thinned = model_points(points);
        IcpTarget::new(&thinned, 10).map_or((1, Vec::new()), |target| {
            estimate_symmetry(&thinned, &target)
        })
    };
    // A survey export keeps its own frame, whose origin need not be on the tower:
    // the tower's symmetry is about the vertical through its base centre, where
    // `from-scan` (or a map's `base_centre = true`) puts the model's origin.
    let (on_axis, base) = level_and_center_at(&points, false);
    let (symmetry, matches) = symmetry_of(&on_axis);
    let off_axis_m = base[0].hypot(base[1]);
    let mut json = serde_json::json!({
        "file": model.display().to_string(),
        "points": points.len(),
        "min": lo,
        "max": hi,
        "extent": [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]],
        "base_centre": base,
        "symmetry": symmetry,
        "heading_ambiguity_deg": 360.0 / symmetry as f64,
        "self_matches": matches,
    });
    // Turned about an origin off the axis the model lands beside itself: a map that
    // takes the file unshifted gets another symmetry, and must be told. Within a
    // voxel of the axis it is the same model.
    let about_origin = if off_axis_m > DEFAULT_LEAF_M {
        symmetry_of(&points).0
    } else {
        symmetry
    };
    if about_origin != symmetry {
        json["symmetry_about_origin"] = about_origin.into();
        json["note"] = format!(
            "the file's origin is {off_axis_m:.2} m from the tower's axis: a map that uses it as a model sets base_centre = true (or build the model with `pylonloc model from-scan`)"
        )
        .into();
    }
    serde_json::to_string_pretty(&json).map_err(|e| e.to_string())
}
