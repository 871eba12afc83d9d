//! `pylonloc scan`: the simulated scan at one moment of a flight, as a PCD file
//! for CloudCompare or PCL (sensor frame, the true sensor pose as VIEWPOINT).

use std::path::Path;

use pylonloc_common::io::pcd::{write_xyzi, Viewpoint};
use pylonloc_common::msg::PointXYZI;
use pylonloc_common::sim::load_with_overrides;

pub fn scan(
    scenario: &Path,
    overrides: &[String],
    at_s: f64,
    out: &Path,
) -> Result<String, String> {
    let sim = load_with_overrides(scenario, overrides)?;
    if let Some(why) = &sim.default_reason {
        eprintln!("pylonloc: scenario {}: {why}", scenario.display());
    }
    if !(0.0..=sim.duration_s()).contains(&at_s) {
        return Err(format!(
            "--at {at_s}: the flight lasts {:.1} s",
            sim.duration_s()
        ));
    }
    let k = (at_s * sim.scenario.lidar.rate_hz).floor() as u64;
    let mut points = vec![PointXYZI::default(); sim.lidar.points_per_scan()];
    sim.scan_into(k, &mut points);
    let pose = sim.sensor_pose(sim.scan_time(k));
    let viewpoint = Viewpoint::from_isometry(&pose);
    match out.extension().and_then(|e| e.to_str()) {
        Some("pcd") => {
            write_xyzi(out, &points, sim.lidar.width(), viewpoint).map_err(|e| e.to_string())?
        }
        Some("png") => crate::scan_view::write_png(out, &points, &pose, &sim.towers)?,
        _ => {
            return Err(format!(
                "{}: the output must be .pcd or .png",
                out.display()
            ))
        }
    }
    let returns = points.iter().filter(|p| p.is_finite()).count();
    Ok(format!(
        "scan {k} at t = {:.2} s: {returns} returns of {} beams x columns, written to {}",
        sim.scan_time(k),
        points.len(),
        out.display()
    ))
}
