//! The whole pipeline on a simulated flight in lockstep (the next scan once the
//! estimate for this one is out, so the simulator's ray casting never competes with
//! the pipeline for the two cores, as no LiDAR driver would): latency
//! from a scan's publication to the estimate, per stage from the trace headers
//! (the eval stage's summary), and what every stage process costs (CPU, resident
//! memory, from the stages' own final reports) and the domain's shared memory.

use std::path::Path;
use std::time::Duration;

use pylonloc_common::domain::Domain;
use serde_json::Value;

use super::Settings;

#[derive(Debug, Clone, serde::Serialize)]
pub struct E2e {
    /// Flight time run, s.
    pub flight_s: f64,
    pub scans: u64,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
    pub stages: Vec<StageCost>,
    /// What the launcher's preflight reserves for every topic, worst case.
    pub shm_budget_mb: f64,
    /// The largest the domain's files in /dev/shm were while the pipeline ran.
    pub shm_used_mb: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct StageCost {
    pub stage: String,
    /// Inside the stage per scan, from the trace headers of the estimates.
    pub p50_ms: Option<f64>,
    pub p99_ms: Option<f64>,
    /// Per message handled, from the stage's own statistics.
    pub process_p50_ms: f64,
    pub process_p99_ms: f64,
    pub received: u64,
    pub cpu_s: f64,
    /// Of one core, over the run.
    pub cpu_percent: f64,
    pub rss_mb: f64,
    pub peak_rss_mb: f64,
    /// Resident memory after warm-up (100 messages) and its growth since then.
    pub warm_rss_mb: f64,
    pub rss_growth_percent: f64,
    /// Its private part (heap, stacks) at the end and its growth since warm-up:
    /// the rest grows when a larger message first touches more of a pool's pages.
    pub private_mb: f64,
    pub private_growth_percent: f64,
}

/// Growth from `from` to `to`, percent (0 when nothing was measured).
fn growth_percent(from: f64, to: f64) -> f64 {
    if from > 0.0 {
        100.0 * (to - from) / from
    } else {
        0.0
    }
}

/// The stages between a scan and its estimate, pinned together by [`pinned`].
const CHAIN: [&str; 4] = ["filter", "segment", "icp", "fuse"];

/// The same flight with the chain's stages of the launch file on one core (the
/// machine's last), for its latency beside the unpinned run's.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Pinned {
    pub cpu: usize,
    pub stages: Vec<String>,
    pub p50_ms: f64,
    pub p99_ms: f64,
    pub max_ms: f64,
}

pub fn pinned(settings: &Settings, work: &Path) -> Result<Pinned, String> {
    let file = crate::launch_file::LaunchFile::load(&settings.launch).map_err(|e| e.to_string())?;
    let cpu = *crate::sched::CpuSet::available()
        .cpus()
        .last()
        .unwrap_or(&0);
    let stages: Vec<String> = file
        .stages
        .iter()
        .filter(|s| CHAIN.contains(&s.name.as_str()))
        .map(|s| s.name.clone())
        .collect();
    let sets: Vec<String> = stages.iter().map(|s| format!("{s}.cpus={cpu}")).collect();
    let e2e = flight(settings, work, "e2e-pinned", &sets)?;
    Ok(Pinned {
        cpu,
        stages,
        p50_ms: e2e.p50_ms,
        p99_ms: e2e.p99_ms,
        max_ms: e2e.max_ms,
    })
}

pub fn run(settings: &Settings, work: &Path) -> Result<E2e, String> {
    flight(settings, work, "e2e", &[])
}

fn flight(settings: &Settings, work: &Path, part: &str, sets: &[String]) -> Result<E2e, String> {
    super::progress(&format!(
        "end to end: {} through {}{}",
        if settings.e2e_seconds > 0.0 {
            format!("{} s", settings.e2e_seconds)
        } else {
            "the whole flight".into()
        },
        settings.launch.display(),
        if sets.is_empty() {
            String::new()
        } else {
            format!(", {}", sets.join(" "))
        }
    ));
    let out = work.join(part);
    let domain_name = settings.domain_name(part);
    let domain = Domain::new(&domain_name).map_err(|e| e.to_string())?;
    let mut shm_peak = 0u64;
    super::launch_watching(
        &settings.launch,
        &out,
        &domain_name,
        settings.e2e_seconds,
        &["sim.pacing=lockstep", "sim.render_ahead=false"]
            .into_iter()
            .chain(sets.iter().map(String::as_str))
            .collect::<Vec<_>>(),
        || {
            shm_peak = shm_peak.max(shm_bytes(&domain));
            Duration::from_millis(250)
        },
    )?;
    let summary = read_json(&out.join("summary.json"))?;
    let report = read_json(&out.join("report.json"))?;
    let number = |v: &Value, key: &str| v.get(key).and_then(Value::as_f64);
    let uptime_s = report["status"]["uptime_s"].as_f64().unwrap_or(0.0);
    let mut stages = Vec::new();
    for s in report["status"]["stages"].as_array().into_iter().flatten() {
        let name = s["name"].as_str().unwrap_or("?").to_owned();
        let stats = &s["stats"];
        let kb = |key: &str| number(stats, key).unwrap_or(0.0);
        let (warm, now) = (kb("warm_rss_kb"), kb("rss_kb"));
        let cpu_s = kb("cpu_s");
        stages.push(StageCost {
            p50_ms: number(&summary, &format!("latency_{name}_p50_ms")),
            p99_ms: number(&summary, &format!("latency_{name}_p99_ms")),
            process_p50_ms: kb("process_p50_us") / 1e3,
            process_p99_ms: kb("process_p99_us") / 1e3,
            received: s["totals"]["received"].as_u64().unwrap_or(0),
            cpu_s,
            cpu_percent: 100.0 * cpu_s / uptime_s.max(1e-9),
            rss_mb: now / 1024.0,
            peak_rss_mb: kb("peak_rss_kb") / 1024.0,
            warm_rss_mb: warm / 1024.0,
            rss_growth_percent: growth_percent(warm, now),
            private_mb: kb("private_kb") / 1024.0,
            private_growth_percent: growth_percent(kb("warm_private_kb"), kb("private_kb")),
            stage: name,
        });
    }
    let shm_budget: f64 = report["shm"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|t| t["bytes"].as_f64())
        .sum();
    let field =
        |key: &str| number(&summary, key).ok_or_else(|| format!("{}: no `{key}`", out.display()));
    Ok(E2e {
        flight_s: field("duration_s")?,
        scans: field("latency_e2e_samples")? as u64,
        p50_ms: field("latency_e2e_p50_ms")?,
        p99_ms: field("latency_e2e_p99_ms")?,
        max_ms: field("latency_e2e_max_ms")?,
        stages,
        shm_budget_mb: shm_budget / (1024.0 * 1024.0),
        shm_used_mb: shm_peak as f64 / (1024.0 * 1024.0),
    })
}

pub(super) fn read_json(path: &Path) -> Result<Value, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// Memory the domain's shared-memory files hold now (allocated blocks, not their
/// nominal size: iceoryx2 maps whole pools that are touched only as used).
fn shm_bytes(domain: &Domain) -> u64 {
    use std::os::unix::fs::MetadataExt;
    domain
        .shm_files()
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.blocks() * 512)
        .sum()
}
