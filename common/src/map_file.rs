//! What a scenario file and a tower map have in common, below both the simulator
//! and the on-board perception: where the files they name are (`${PYLONLOC_DATA}`
//! or beside the file), the repository's default when the data folder lacks one,
//! and a tower placed in the world.

use std::path::{Path, PathBuf};

use toml::Spanned;

/// A surveyed tower: its id, position (world frame, m), yaw and the model it is.
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TowerSpec {
    pub id: u32,
    pub x: f64,
    pub y: f64,
    #[serde(default)]
    pub z: f64,
    #[serde(default)]
    pub yaw_deg: f64,
    pub model: Spanned<String>,
}

/// `$PYLONLOC_DATA`, defaulting to `../shared/data`.
pub fn data_dir() -> PathBuf {
    std::env::var_os("PYLONLOC_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("../shared/data"))
}

/// A path written in a scenario or map file: `${PYLONLOC_DATA}/` expanded to the
/// data folder, else relative to the file's folder `base`.
pub fn resolve_path(raw: &str, base: &Path) -> PathBuf {
    match raw.strip_prefix("${PYLONLOC_DATA}/") {
        Some(rest) => data_dir().join(rest),
        None if Path::new(raw).is_absolute() => PathBuf::from(raw),
        None => base.join(raw),
    }
}

/// The file to read for the scenario or map `path`: itself, or the one its
/// `without_data` names when a model file (or its `lines`) that it takes from
/// `$PYLONLOC_DATA` is missing, with the reason in one line. Third-party data may
/// not live in the repository, so a scenario that needs it names a default made
/// of what the repository holds; a map that names the scenario follows it the
/// same way, so flight and map cannot disagree.
pub fn without_data(path: &Path) -> (PathBuf, Option<String>) {
    let Ok(text) = std::fs::read_to_string(path) else {
        return (path.to_owned(), None);
    };
    let Ok(table) = text.parse::<toml::Table>() else {
        return (path.to_owned(), None);
    };
    let Some(default) = table.get("without_data").and_then(|v| v.as_str()) else {
        return (path.to_owned(), None);
    };
    let base = path.parent().unwrap_or(Path::new("."));
    let models = table.get("models").and_then(|m| m.as_table());
    let missing = models
        .into_iter()
        .flat_map(|m| m.values())
        .filter_map(|m| m.as_table())
        .flat_map(|m| ["file", "lines"].map(|k| m.get(k).and_then(|v| v.as_str())))
        .flatten()
        .filter(|raw| raw.starts_with("${PYLONLOC_DATA}/"))
        .map(|raw| resolve_path(raw, base))
        .find(|p| !p.is_file());
    match missing {
        Some(m) => {
            let fallback = base.join(default);
            let why = format!(
                "{} not found (PYLONLOC_DATA={}): flying the repository's own default {}",
                m.display(),
                data_dir().display(),
                fallback.display()
            );
            (fallback, Some(why))
        }
        None => (path.to_owned(), None),
    }
}
