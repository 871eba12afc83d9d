//! `pylonloc scan`: the simulated scan at one moment of a flight, as a PCD file
//! for CloudCompare or PCL (sensor frame, the true sensor pose as VIEWPOINT),
//! with `<file>.json` beside it saying which flight it came from, so `pylonloc
//! perceive` finds the scenario's map by itself.

use std::path::Path;

use pylonloc_common::io::cloud::pcd::{write_xyzi, Viewpoint};
use pylonloc_common::msg::PointXYZI;
use pylonloc_common::sim::load_with_overrides;

/// Where a scan written by `pylonloc scan` came from (`<file>.json`).
#[derive(Debug, serde::Serialize, serde::Deserialize)]
pub struct Origin {
    pub scenario: std::path::PathBuf,
    pub set: Vec<String>,
    pub scan: u64,
    pub t_s: f64,
}

/// `scan.pcd` -> `scan.pcd.json`.
pub fn origin_file(scan: &Path) -> std::path::PathBuf {
    let mut name = scan.as_os_str().to_owned();
    name.push(".json");
    name.into()
}

/// The flight a scan came from, if `pylonloc scan` wrote it.
pub fn origin_of(scan: &Path) -> Option<Origin> {
    serde_json::from_str(&std::fs::read_to_string(origin_file(scan)).ok()?).ok()
}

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
            write_xyzi(out, &points, sim.lidar.width(), viewpoint).map_err(|e| e.to_string())?;
            let origin = Origin {
                scenario: std::fs::canonicalize(scenario).map_err(|e| e.to_string())?,
                set: overrides.to_vec(),
                scan: k,
                t_s: sim.scan_time(k),
            };
            let json = serde_json::to_string_pretty(&origin).map_err(|e| e.to_string())?;
            let side = origin_file(out);
            std::fs::write(&side, json).map_err(|e| format!("{}: {e}", side.display()))?;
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
