//! The simulated inspection flight: scene, sensor, trajectory and the error models
//! of GPS, compass and flight controller. Plain functions and data; the `sim` stage
//! wires them to topics.

pub mod beams;
pub mod bvh;
pub mod faults;
pub mod flight_controller;
pub mod geometry;
pub mod gnss;
pub mod lattice;
pub mod lidar;
/// Deterministic randomness (moved to the crate root; kept here for the sim's paths).
pub use crate::noise;
pub mod scenario;
pub mod scene;
pub mod simulation;
pub mod tower_model;
pub mod trajectory;

use std::path::Path;

/// Loads a scenario file with `key.path=value` overrides applied (typed like the
/// value in the file) and builds the flight.
pub fn load_with_overrides(
    path: &Path,
    overrides: &[String],
) -> Result<simulation::Simulation, String> {
    let (path, why) = scenario::without_data(path);
    let path = path.as_path();
    let file = path.display().to_string();
    let mut text =
        std::fs::read_to_string(path).map_err(|e| format!("{file}: cannot read: {e}"))?;
    if !overrides.is_empty() {
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| format!("{file}: {e}"))?;
        for o in overrides {
            apply_override(&mut table, o).map_err(|e| format!("--set {o}: {e}"))?;
        }
        text = toml::to_string(&table).map_err(|e| e.to_string())?;
    }
    let scenario = scenario::Scenario::parse(&text, &file).map_err(|e| e.to_string())?;
    let mut sim =
        simulation::Simulation::new(scenario, path.parent().unwrap_or(Path::new(".")), &file)
            .map_err(|e| e.to_string())?;
    sim.default_reason = why;
    Ok(sim)
}

/// Sets `a.b.c=value` in a TOML table; the key must exist unless its table does
/// (then the value is parsed as TOML).
pub fn apply_override(table: &mut toml::Table, assignment: &str) -> Result<(), String> {
    let (path, value) = assignment.split_once('=').ok_or("expected KEY=VALUE")?;
    let keys: Vec<&str> = path.split('.').collect();
    let (last, parents) = keys.split_last().ok_or("empty key")?;
    let mut t = table;
    for k in parents {
        t = t
            .entry(k.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| format!("`{k}` is not a table"))?;
    }
    let parsed = match t.get(*last) {
        Some(toml::Value::String(_)) => toml::Value::String(value.to_owned()),
        Some(current) => {
            let v = parse_value(value).ok_or_else(|| format!("`{value}` is not a valid value"))?;
            let compatible =
                v.type_str() == current.type_str() || (current.is_float() && v.is_integer());
            if !compatible {
                return Err(format!("`{value}` is not a {}", current.type_str()));
            }
            match (current, &v) {
                (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(*i as f64),
                _ => v,
            }
        }
        None => parse_value(value).unwrap_or_else(|| toml::Value::String(value.to_owned())),
    };
    t.insert(last.to_string(), parsed);
    Ok(())
}

fn parse_value(value: &str) -> Option<toml::Value> {
    let parsed: toml::Table = toml::from_str(&format!("v = {value}")).ok()?;
    parsed.get("v").cloned()
}
