//! The simulated inspection flight: scene, sensor, trajectory and the error models
//! of GPS, compass and flight controller. Plain functions and data; the `sim` stage
//! wires them to topics through `publisher.rs`.

pub mod beams;
pub mod bvh;
pub mod faults;
pub mod feed;
pub mod flight_controller;
pub mod geometry;
pub mod gnss;
pub mod lattice;
pub mod lidar;
pub mod publisher;
mod render_ahead;
/// Deterministic randomness (moved to the crate root; kept here for the sim's paths).
pub use crate::noise;
pub mod scenario;
pub mod scene;
pub mod simulation;
pub mod tower_model;
pub mod trajectory;

use std::path::Path;

/// A scenario file with `key.path=value` overrides applied (typed like the value in
/// the file): the scenario, the file flown (the repository's stand-in when a data
/// file is missing) and why it was swapped, if it was.
pub fn scenario_with_overrides(
    path: &Path,
    overrides: &[String],
) -> Result<(scenario::Scenario, std::path::PathBuf, Option<String>), String> {
    let (path, why) = scenario::without_data(path);
    let file = path.display().to_string();
    let mut text =
        std::fs::read_to_string(&path).map_err(|e| format!("{file}: cannot read: {e}"))?;
    if !overrides.is_empty() {
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| format!("{file}: {e}"))?;
        for o in overrides {
            apply_override(&mut table, o).map_err(|e| format!("--set {o}: {e}"))?;
        }
        text = toml::to_string(&table).map_err(|e| e.to_string())?;
    }
    let scenario = scenario::Scenario::parse(&text, &file).map_err(|e| e.to_string())?;
    Ok((scenario, path, why))
}

/// Loads a scenario file with overrides (`scenario_with_overrides`) and builds the
/// flight.
pub fn load_with_overrides(
    path: &Path,
    overrides: &[String],
) -> Result<simulation::Simulation, String> {
    let (scenario, path, why) = scenario_with_overrides(path, overrides)?;
    let file = path.display().to_string();
    let mut sim =
        simulation::Simulation::new(scenario, path.parent().unwrap_or(Path::new(".")), &file)
            .map_err(|e| e.to_string())?;
    sim.default_reason = why;
    Ok(sim)
}

/// Sets `a.b.c=value` in a scenario's table (a missing key is added; the
/// scenario parser refuses what it does not know).
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), String> {
    crate::overrides::apply(table, assignment, crate::overrides::Missing::Insert)
        .map_err(|e| e.to_string())
}
