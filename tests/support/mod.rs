//! Test harness: runs the real `pylonloc` launcher and stage binaries, each test in
//! its own iceoryx2 domain and temporary folder, and talks to it through its CLI.
#![allow(dead_code)]

use std::process::Command;
use std::sync::OnceLock;

mod launch;
mod net;
mod pipeline;
mod processes;
mod skip;
#[allow(unused_imports)]
pub use launch::*;
#[allow(unused_imports)]
pub use net::*;
#[allow(unused_imports)]
pub use pipeline::*;
#[allow(unused_imports)]
pub use processes::*;
#[allow(unused_imports)]
pub use skip::{chromium, data, emi_data, node_modules, pymavlink_python, python_with, skip};

pub const PYLONLOC: &str = env!("CARGO_BIN_EXE_pylonloc");

/// The stage binaries live in other workspace packages; build them (same profile)
/// once per test process, so `cargo test` alone is enough.
pub fn build_stage_binaries() {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "--workspace", "--bins"])
            .current_dir(env!("CARGO_MANIFEST_DIR"));
        if !cfg!(debug_assertions) {
            cmd.arg("--release");
        }
        let status = cmd.status().expect("run cargo build");
        assert!(status.success(), "building the stage binaries failed");
    });
}

/// A unique iceoryx2 domain for one test.
pub fn domain(test: &str) -> String {
    format!("t{}-{}", std::process::id(), test)
}

/// Runs `cmd` and returns its standard output, failing with its standard error
/// when it does not succeed.
pub fn output_of(cmd: &mut Command) -> Vec<u8> {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// The JSON a successful command printed; its stderr when it failed.
pub fn stdout_json(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}
