//! `pylonloc gen-tower`: writes pylonloc's procedural lattice tower as a PCD model.

use std::path::Path;

use pylonloc_common::io::cloud::pcd::{write_xyzi, Viewpoint};
use pylonloc_common::msg::PointXYZI;
use pylonloc_common::sim::lattice::{generate, LatticeParams};

pub fn gen_tower(out: &Path) -> Result<String, String> {
    let model = generate(&LatticeParams::default());
    let points: Vec<PointXYZI> = model
        .points
        .iter()
        .map(|p| PointXYZI::new(p.x, p.y, p.z, 0.0))
        .collect();
    let identity = Viewpoint {
        translation: [0.0; 3],
        rotation_wxyz: [1.0, 0.0, 0.0, 0.0],
    };
    write_xyzi(out, &points, points.len(), identity).map_err(|e| e.to_string())?;
    let attach: Vec<String> = model
        .attach
        .iter()
        .map(|a| format!("[{:.2}, {:.2}, {:.2}]", a.x, a.y, a.z))
        .collect();
    Ok(format!(
        "{}: {} points, {:.1} m tall; attachment points {}",
        out.display(),
        points.len(),
        model.height_m(),
        attach.join(", ")
    ))
}
