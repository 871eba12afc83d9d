//! One hop through the framework: a full 262,144-point OS0-128 cloud published by
//! one stage process and received by another, woken by an iceoryx2 event.
//!
//! Runs the real launcher with `synth-source -> sink`; the sink logs, per cloud, the
//! time from the source's trace stamp (taken just before `send`) to the moment its
//! `process` runs. `cargo bench --bench hop` (set HOP_SECONDS to run longer).

use std::process::Command;

fn main() {
    let root = env!("CARGO_MANIFEST_DIR");
    let status = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(["build", "--release", "--workspace", "--bins"])
        .current_dir(root)
        .status()
        .expect("cargo build");
    assert!(status.success());

    let seconds: f64 = std::env::var("HOP_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(30.0);
    let rate_hz = 20.0;
    let dir = tempfile::tempdir().expect("temp dir");
    let log = dir.path().join("hop.log");
    let launch = dir.path().join("hop.toml");
    std::fs::write(
        &launch,
        format!(
            r#"
[topics]
scan = "cloud"

[stages.source]
executable = "synth-source"
outputs = {{ out = "scan" }}
params = {{ points = 262144, rate_hz = {rate_hz} }}

[stages.sink]
executable = "sink"
inputs = {{ in = "scan" }}
params = {{ seq_log = "{}" }}
"#,
            log.display()
        ),
    )
    .unwrap();
    let out = Command::new(format!("{root}/target/release/pylonloc"))
        .arg("launch")
        .arg(&launch)
        .args(["--duration", &seconds.to_string(), "--out"])
        .arg(dir.path().join("out"))
        .env(
            "PYLONLOC_DOMAIN",
            format!("bench-hop-{}", std::process::id()),
        )
        .output()
        .expect("pylonloc launch");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let mut us: Vec<f64> = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .filter_map(|l| l.split_whitespace().nth(2)?.parse().ok())
        .collect();
    // The first clouds include connection set-up, not the steady state.
    let warmup = (rate_hz as usize).min(us.len() / 10);
    us.drain(..warmup);
    us.sort_by(f64::total_cmp);
    assert!(!us.is_empty(), "no cloud arrived");
    let q = |q: f64| us[((q * us.len() as f64).ceil() as usize).clamp(1, us.len()) - 1];
    let (p50, p99, max) = (q(0.5), q(0.99), us[us.len() - 1]);
    println!(
        "hop/262144-points (4 MiB), two processes, event wake-up: n={} median {p50:.0} us, p99 {p99:.0} us, max {max:.0} us",
        us.len()
    );
    let report = format!(
        "{{\"bench\":\"hop\",\"points\":262144,\"bytes\":{},\"samples\":{},\"p50_us\":{p50},\"p99_us\":{p99},\"max_us\":{max}}}\n",
        262_144 * 16,
        us.len()
    );
    let out_dir = std::path::Path::new(root).join("target/bench");
    std::fs::create_dir_all(&out_dir).unwrap();
    std::fs::write(out_dir.join("hop.json"), report).unwrap();
}
