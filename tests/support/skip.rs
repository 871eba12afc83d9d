//! What a test needs from outside the repository (the shared data folder, a Python
//! with some modules), and the one way a test says it cannot run here. With
//! `PYLONLOC_NO_SKIP` set (CI sets it) a skip fails the test instead: a broken
//! install step, or a data folder that moved, must not turn tests that never ran
//! into a green run.

use std::path::PathBuf;
use std::process::Command;

/// Says why the calling test cannot run on this machine; it then returns early.
/// Panics instead when `PYLONLOC_NO_SKIP` is set to anything but empty or `0`.
pub fn skip(reason: impl std::fmt::Display) {
    let forbidden = std::env::var("PYLONLOC_NO_SKIP").is_ok_and(|v| !v.is_empty() && v != "0");
    assert!(
        !forbidden,
        "{reason} (PYLONLOC_NO_SKIP is set: this test must run)"
    );
    eprintln!("skipped: {reason}");
}

/// `$PYLONLOC_DATA/<rel>` (a file or a folder), or `None` (after [`skip`]) when it
/// is absent.
pub fn data(rel: &str) -> Option<PathBuf> {
    let path = pylonloc_common::sim::scenario::data_dir().join(rel);
    if path.exists() {
        Some(path)
    } else {
        skip(format_args!(
            "{} not found (set PYLONLOC_DATA to the shared data folder)",
            path.display()
        ));
        None
    }
}

/// Whether the main job's flight can run: its scenario takes the CTU tower model
/// from the data folder.
#[allow(dead_code)]
pub fn emi_data() -> bool {
    data("ctu_aerialcore").is_some()
}

/// A Python (`PYLONLOC_PYTHON`, default `python3`) that imports every one of
/// `modules`, or `None` (after [`skip`]).
#[allow(dead_code)]
pub fn python_with(modules: &[&str]) -> Option<String> {
    let python = std::env::var("PYLONLOC_PYTHON").unwrap_or_else(|_| "python3".into());
    let ok = Command::new(&python)
        .args(["-c", &format!("import {}", modules.join(", "))])
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        Some(python)
    } else {
        skip(format_args!(
            "{python} cannot import {} (set PYLONLOC_PYTHON)",
            modules.join(", ")
        ));
        None
    }
}

/// A Python that imports pymavlink.
#[allow(dead_code)]
pub fn pymavlink_python() -> Option<String> {
    python_with(&["pymavlink"])
}

/// Node.js and a `node_modules` folder (`PYLONLOC_NODE_MODULES`, default
/// `target/node/node_modules`, where `.ci/run` installs them) holding every one of
/// `modules`: the folder, or `None` (after [`skip`]).
#[allow(dead_code)]
pub fn node_modules(modules: &[&str]) -> Option<PathBuf> {
    let dir = std::env::var_os("PYLONLOC_NODE_MODULES").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/node/node_modules"),
        PathBuf::from,
    );
    let node = Command::new("node")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    let missing: Vec<&str> = modules
        .iter()
        .copied()
        .filter(|m| !dir.join(m).join("package.json").exists())
        .collect();
    if node && missing.is_empty() {
        Some(dir)
    } else if !node {
        skip("node (Node.js) not found");
        None
    } else {
        skip(format_args!(
            "{} lacks {} (npm install them there, or set PYLONLOC_NODE_MODULES)",
            dir.display(),
            missing.join(", ")
        ));
        None
    }
}

/// A Chromium to drive headless (`PYLONLOC_CHROMIUM`, default Debian's
/// `/usr/bin/chromium`), or `None` (after [`skip`]).
#[allow(dead_code)]
pub fn chromium() -> Option<PathBuf> {
    let path = std::env::var_os("PYLONLOC_CHROMIUM")
        .map_or_else(|| PathBuf::from("/usr/bin/chromium"), PathBuf::from);
    if path.exists() {
        Some(path)
    } else {
        skip(format_args!(
            "{} not found (apt-get install chromium, or set PYLONLOC_CHROMIUM)",
            path.display()
        ));
        None
    }
}
