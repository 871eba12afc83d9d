//! Launch files for tests: the main job's, the runtime's test chain, and one that
//! must be refused before anything starts.

use std::path::Path;
use std::process::Command;

use super::*;

/// The main job's launch file (`launch.toml`), runnable from a test's folder, with
/// `replace` applied as (from, to) pairs.
pub fn main_launch_file(replace: &[(&str, &str)]) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut toml = std::fs::read_to_string(root.join("launch.toml"))
        .unwrap()
        .replace(
            "\"scenarios/emi.toml\"",
            &format!("{:?}", root.join("scenarios/emi.toml")),
        );
    for (from, to) in replace {
        assert!(toml.contains(from), "launch.toml has no `{from}`");
        toml = toml.replace(from, to);
    }
    toml
}

/// A `record` stage writing the simulated flight's topics to `{dir}/flight.mcap`,
/// passing fuse's `scan_done` on as `recorded`.
pub const RECORD_STAGE: &str = r#"
[stages.record]
executable = "record"
inputs = { scan = "scan", gps = "gps", fcu = "fcu", estimate = "estimate", gps_only = "gps_only", clusters = "clusters", fix = "fix", scan_done = "scan_done" }
outputs = { recorded = "recorded" }
[stages.record.params]
file = "{dir}/flight.mcap"
"#;

/// `main_launch_file` replacements that pace the lockstep simulator by the
/// recorder's `recorded` (with `RECORD_STAGE`): a recorder starved of CPU under the
/// suite's load then slows the flight instead of losing messages from its full
/// input buffers, so the file holds every one.
pub const PACED_BY_RECORDER: [(&str, &str); 2] = [
    (
        "scan_done = \"estimate\"",
        "scan_done = \"estimate\"\nrecorded = \"estimate\"",
    ),
    (
        "inputs = { done = \"scan_done\" }",
        "inputs = { done = \"recorded\" }",
    ),
];

/// source -> relay -> sink, full-size clouds at `rate_hz`.
pub fn chain(rate_hz: f64, extra_source_params: &str) -> String {
    format!(
        r#"
[pipeline]
namespace = "uav1"
stop_timeout_ms = 3000

[topics]
scan = "cloud"
relayed = "cloud"

[stages.source]
executable = "synth-source"
outputs = {{ out = "scan" }}
[stages.source.params]
points = 262144
rate_hz = {rate_hz}
{extra_source_params}

[stages.relay]
executable = "relay"
inputs = {{ in = "scan" }}
outputs = {{ out = "relayed" }}
restart = {{ policy = "on-failure", max_restarts = 5, backoff_ms = 100 }}
[stages.relay.params]
tag = "v1"

[stages.sink]
executable = "sink"
inputs = {{ in = "relayed" }}
[stages.sink.params]
seq_log = "{{dir}}/seq.log"
"#
    )
}

/// Launches `toml` (as `broken.toml` in a new temporary folder, `{dir}` replaced by
/// that folder) for 2 s with `args`, in its own domain.
pub fn launch_file(
    test: &str,
    toml: &str,
    args: &[&str],
) -> (std::process::Output, String, tempfile::TempDir) {
    build_stage_binaries();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("broken.toml");
    std::fs::write(
        &file,
        toml.replace("{dir}", &dir.path().display().to_string()),
    )
    .unwrap();
    let domain = domain(test);
    let out = Command::new(PYLONLOC)
        .arg("launch")
        .arg(&file)
        .args(["--duration", "2", "--out"])
        .arg(dir.path().join("out"))
        .args(args)
        .env("PYLONLOC_DOMAIN", &domain)
        .output()
        .unwrap();
    (out, domain, dir)
}

/// Launches `toml` as [`launch_file`] does and expects a refusal that names the
/// line of the first line containing `needle` and every one of `expect`, with no
/// stage started and no shared memory created.
pub fn assert_launch_refused(test: &str, toml: &str, needle: &str, expect: &[&str]) {
    let (out, domain, _dir) = launch_file(test, toml, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "`{needle}` was accepted: {err}");
    let line = toml
        .lines()
        .position(|l| l.contains(needle))
        .unwrap_or_else(|| panic!("`{needle}` is not in the launch file"))
        + 1;
    assert!(err.contains(&format!("broken.toml:{line}:")), "{err}");
    for e in expect {
        assert!(err.contains(e), "expected `{e}` in: {err}");
    }
    assert!(!err.contains("started `"), "a stage was started: {err}");
    assert!(stale_files(&domain).is_empty(), "shared memory was created");
}
