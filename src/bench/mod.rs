//! `pylonloc bench`: the latency benchmarks users run during experiments. Three
//! parts, each measured with real processes or the stages' own library calls:
//! transport (one hop per message size, iceoryx2 against a Unix socket), stages
//! (processing time per scan over the number of points) and end to end (a
//! real-time flight through the whole pipeline). Writes `bench.json`, `bench.md`
//! and PNG plots; `benches/pipeline.rs` runs the same command.

mod bridge;
mod e2e;
mod report;
mod stages;
mod transport;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use pylonloc_common::runtime::Percentiles;

pub use transport::peer;

/// What one bench run measures, and how long.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Settings {
    pub quick: bool,
    /// The pipeline of the end-to-end part (its sim, filter, segment, icp and fuse).
    pub launch: PathBuf,
    /// Scenario of the stage scans and tower map of the icp step.
    pub scenario: PathBuf,
    pub transport_bytes: Vec<usize>,
    pub transport_samples: usize,
    /// Messages per second in the transport part.
    pub rate_hz: f64,
    /// The wake-up part: one size at these rates.
    pub wake_bytes: usize,
    pub wake_rates_hz: Vec<f64>,
    pub stage_points: Vec<usize>,
    pub stage_scans: u64,
    /// Wall-clock limit of the end-to-end run; 0: until the flight ends.
    pub e2e_seconds: f64,
    /// Prefix of the iceoryx2 domains the bench uses (one per pipeline it starts).
    pub domain_prefix: String,
}

impl Settings {
    pub fn new(quick: bool, launch: PathBuf, scenario: PathBuf) -> Self {
        let kib = 1024;
        let mib = 1024 * kib;
        let prefix = format!("bench{}", std::process::id());
        if quick {
            Self {
                quick,
                launch,
                scenario,
                transport_bytes: vec![kib, 64 * kib],
                transport_samples: 20,
                rate_hz: 50.0,
                wake_bytes: 64 * kib,
                wake_rates_hz: vec![500.0],
                stage_points: vec![32_768, 65_536],
                stage_scans: 2,
                e2e_seconds: 6.0,
                domain_prefix: prefix,
            }
        } else {
            Self {
                quick,
                launch,
                scenario,
                transport_bytes: vec![kib, 16 * kib, 256 * kib, mib, 4 * mib, 16 * mib],
                transport_samples: 300,
                // The sensor's order of magnitude: each message finds the receiver asleep.
                rate_hz: 20.0,
                wake_bytes: 4 * mib,
                wake_rates_hz: vec![10.0, 100.0, 1000.0],
                stage_points: vec![32_768, 131_072, 262_144, 524_288],
                stage_scans: 20,
                // The whole flight (120 s of the EMI scenario).
                e2e_seconds: 0.0,
                domain_prefix: prefix,
            }
        }
    }

    /// A domain of its own for each pipeline the bench starts.
    fn domain_name(&self, part: &str) -> String {
        let mut name = format!("{}{part}", self.domain_prefix);
        name.truncate(40);
        name
    }
}

/// The whole report.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Bench {
    pub settings: Settings,
    pub transport: Vec<transport::TransportRow>,
    pub wake_up: Vec<transport::WakeRow>,
    pub wake_limit: transport::WakeLimit,
    pub stages: stages::Stages,
    pub e2e: e2e::E2e,
    /// The same flight with its chain on one core.
    pub e2e_pinned: e2e::Pinned,
    /// `rss_mb` per stage process of the end-to-end run (peak).
    pub rss_mb: std::collections::BTreeMap<String, f64>,
    /// The bridge stage: rate, bandwidth and added latency per topic on the wire.
    pub bridge: bridge::BridgeBench,
    /// `benches/pcl_side_by_side.sh`'s result, when PCL is installed.
    pub pcl: Option<serde_json::Value>,
}

pub fn run(settings: Settings, out: &Path) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let activity = crate::progress::Activity::start("pylonloc bench");
    ACTIVITY.with(|a| *a.borrow_mut() = Some(activity));
    let result = run_all(settings, out);
    ACTIVITY.with(|a| a.borrow_mut().take());
    result
}

thread_local! {
    /// The bench's spinner, for `progress` deep in the measurements.
    static ACTIVITY: std::cell::RefCell<Option<crate::progress::Activity>> = const { std::cell::RefCell::new(None) };
}

fn run_all(settings: Settings, out: &Path) -> Result<(), String> {
    let work = out.join("work");
    std::fs::create_dir_all(&work).map_err(|e| format!("{}: {e}", work.display()))?;
    let transport = transport::run(&settings, &work)?;
    let wake_up = transport::wake_up(&settings, &work)?;
    let wake_limit = transport::wake_limit(&settings)?;
    let (mut stages, scan_points) = stages::run(&settings)?;
    let e2e = e2e::run(&settings, &work)?;
    let e2e_pinned = e2e::pinned(&settings, &work)?;
    let bridge = bridge::run(&settings, &work)?;
    if let Some(fuse) = e2e.stages.iter().find(|s| s.stage == "fuse") {
        stages.insert(
            "fuse".into(),
            vec![stages::StageRow {
                points: scan_points,
                scans: fuse.received as usize,
                p50_ms: fuse.process_p50_ms,
                p99_ms: fuse.process_p99_ms,
                allocs_per_scan: None,
            }],
        );
    }
    let rss_mb = e2e
        .stages
        .iter()
        .map(|s| (s.stage.clone(), s.peak_rss_mb))
        .collect();
    let bench = Bench {
        pcl: pcl_side_by_side(&settings, &work),
        settings,
        transport,
        wake_up,
        wake_limit,
        stages,
        e2e,
        e2e_pinned,
        rss_mb,
        bridge,
    };
    let files = report::write(&bench, out)?;
    println!("{}", report::markdown(&bench));
    for f in files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

/// The PCL comparison script's JSON, if PCL is there to compare with (full runs only:
/// it builds the PCL programs).
fn pcl_side_by_side(settings: &Settings, work: &Path) -> Option<serde_json::Value> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/pcl_side_by_side.sh");
    let has_pcl = Command::new("pkg-config")
        .args([
            "--exists",
            "pcl_common-1.14",
            "pcl_common-1.13",
            "pcl_common-1.12",
        ])
        .status()
        .is_ok_and(|s| s.success())
        || Path::new("/usr/include/pcl-1.14").exists()
        || Path::new("/usr/include/pcl-1.13").exists();
    if settings.quick || !has_pcl || !script.is_file() {
        return None;
    }
    progress("PCL side by side");
    let json = work.join("pcl.json");
    let ok = Command::new("bash")
        .arg(&script)
        .arg("10")
        .env("PCL_SIDE_BY_SIDE_JSON", &json)
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    ok.then(|| std::fs::read_to_string(&json).ok())
        .flatten()
        .and_then(|t| serde_json::from_str(&t).ok())
}

/// Count, median, p99 and max of samples in any unit (µs, ms, counts), by the
/// runtime's own percentiles (nearest rank within 0.1 %).
#[derive(Debug, Clone, Copy)]
struct Quantiles {
    n: usize,
    p50: f64,
    p99: f64,
    max: f64,
}

impl Quantiles {
    fn of(values: impl IntoIterator<Item = f64>) -> Self {
        // Percentiles takes nanoseconds and answers in microseconds: a unit in, the same unit out.
        let mut p = Percentiles::default();
        for v in values {
            p.record_ns((v * 1e3).round().max(0.0) as u64);
        }
        let [p50, p99] = p.quantiles_us([0.5, 0.99]);
        Self {
            n: p.len(),
            p50,
            p99,
            max: p.max_us(),
        }
    }
}

fn progress(what: &str) {
    ACTIVITY.with(|a| match a.borrow().as_ref() {
        Some(activity) => activity.step(what),
        None => eprintln!("pylonloc bench: {what}"),
    });
}

/// Runs `pylonloc launch` on `file` in `domain` for `seconds`.
fn launch(
    file: &Path,
    out: &Path,
    domain: &str,
    seconds: f64,
    sets: &[&str],
) -> Result<(), String> {
    launch_watching(file, out, domain, seconds, sets, || {
        Duration::from_millis(200)
    })
}

/// Like `launch`, calling `watch` while the pipeline runs (it returns when to call
/// again).
fn launch_watching(
    file: &Path,
    out: &Path,
    domain: &str,
    seconds: f64,
    sets: &[&str],
    mut watch: impl FnMut() -> Duration,
) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut command = Command::new(exe);
    command.arg("launch").arg(file).arg("--out").arg(out);
    if seconds > 0.0 {
        command.args(["--duration", &seconds.to_string()]);
    }
    command
        .env(pylonloc_common::domain::DOMAIN_ENV, domain)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    for set in sets {
        command.args(["--set", set]);
    }
    let mut child = command
        .spawn()
        .map_err(|e| format!("pylonloc launch {}: {e}", file.display()))?;
    let started = Instant::now();
    // Drain stderr in the background so a chatty pipeline cannot block on a full pipe.
    let stderr = child.stderr.take();
    let errors = std::thread::spawn(move || {
        let mut text = String::new();
        if let Some(mut s) = stderr {
            let _ = std::io::Read::read_to_string(&mut s, &mut text);
        }
        text
    });
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) => std::thread::sleep(watch()),
            Err(e) => return Err(format!("pylonloc launch {}: {e}", file.display())),
        }
        let limit = if seconds > 0.0 {
            seconds + 120.0
        } else {
            1800.0
        };
        if started.elapsed() > Duration::from_secs_f64(limit) {
            let _ = child.kill();
            return Err(format!(
                "pylonloc launch {} still running after {limit} s",
                file.display()
            ));
        }
    };
    let errors = errors.join().unwrap_or_default();
    if !status.success() {
        let tail: Vec<&str> = errors.lines().rev().take(15).collect();
        return Err(format!(
            "pylonloc launch {} failed ({status}):\n{}",
            file.display(),
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        ));
    }
    Ok(())
}
