//! `pylonloc launch`: checks a launch file, sizes its shared memory, runs its
//! stages under the supervisor and writes the run's report.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use pylonloc_common::control;
use pylonloc_common::domain::Domain;
use pylonloc_common::runtime::stats_topic_name;

use crate::launch_file::LaunchFile;
use crate::supervisor::{log, Supervisor};
use crate::{preflight, progress, report, shm};

pub fn run(
    file: &std::path::Path,
    set: &[String],
    out: Option<PathBuf>,
    duration: Option<f64>,
) -> Result<ExitCode, String> {
    let mut launch = LaunchFile::load(file).map_err(|e| e.to_string())?;
    for arg in set {
        launch.apply_override(arg).map_err(|e| e.to_string())?;
    }
    launch.drop_disabled();
    let domain = Domain::from_env_or(&launch.pipeline.domain).map_err(|e| e.to_string())?;
    preflight::check_stages(&launch)?;
    for warning in launch.check_placements().map_err(|e| e.to_string())? {
        log(&format!("warning: {warning}"));
    }
    for s in launch.stages.iter().filter(|s| !s.placement.is_empty()) {
        log(&format!("stage `{}` placed: {}", s.name, s.placement));
    }
    let stats: Vec<String> = launch
        .stages
        .iter()
        .map(|s| stats_topic_name(&launch.pipeline.namespace, &s.name))
        .collect();
    let budget = shm::budget(&launch, &stats);
    let needed: u64 = budget.iter().map(|b| b.bytes).sum();
    for b in budget
        .iter()
        .filter(|b| b.kind != pylonloc_common::msg::MsgKind::StageStats)
    {
        log(&format!(
            "topic {} ({}): up to {:.1} MiB of shared memory",
            b.service,
            b.kind,
            shm::mib(b.bytes)
        ));
    }
    match shm::shm_free_bytes() {
        Some(free) if free < needed => {
            return Err(format!(
                "/dev/shm has {:.1} MiB free but the pipeline needs up to {:.1} MiB; enlarge it (e.g. `mount -o remount,size=...` or docker --shm-size)",
                shm::mib(free),
                shm::mib(needed)
            ))
        }
        Some(free) => log(&format!("shared memory: {:.1} MiB worst case, {:.1} MiB free in /dev/shm", shm::mib(needed), shm::mib(free))),
        None => log(&format!("shared memory: {:.1} MiB worst case (/dev/shm not readable)", shm::mib(needed))),
    }
    let out_dir = out.unwrap_or_else(report::default_out_dir);
    std::fs::create_dir_all(&out_dir).map_err(|e| format!("{}: {e}", out_dir.display()))?;
    log(&format!(
        "domain `{}`, results in {}",
        domain.name(),
        out_dir.display()
    ));
    // The run's results carry the launch file they came from, overrides listed.
    let mut used = launch.text.clone();
    for arg in set {
        used.push_str(&format!("# --set {arg}\n"));
    }
    std::fs::write(out_dir.join("launch.toml"), used)
        .map_err(|e| format!("{}: {e}", out_dir.display()))?;

    let duration =
        duration.or((launch.pipeline.duration_s > 0.0).then_some(launch.pipeline.duration_s));
    let sources = progress::Sources::of(&launch);
    let supervisor = Supervisor::new(launch, domain.clone(), &budget, out_dir.clone())?;
    let socket =
        control::serve(domain.name(), supervisor.control_sender()).map_err(|e| e.to_string())?;
    let stop = supervisor.stop_sender();
    ctrlc::set_handler(stop).map_err(|e| format!("signal handler: {e}"))?;

    let progress = progress::Progress::start(sources, domain.clone());
    let outcome = supervisor.run(duration.map(Duration::from_secs_f64));
    progress.finish();
    let _ = std::fs::remove_file(&socket);
    pylonloc_common::runtime::remove_stale_resources(&domain);

    report::write(&out_dir, &outcome.status, &budget)
        .map_err(|e| format!("{}: {e}", out_dir.display()))?;
    println!("{}", report::markdown(&outcome.status));
    if let Some(table) = report::accuracy(&out_dir) {
        println!("{table}");
        let _ = std::fs::OpenOptions::new()
            .append(true)
            .open(out_dir.join("report.md"))
            .and_then(|mut f| std::io::Write::write_all(&mut f, table.as_bytes()));
    }
    log(&format!("results in {}", out_dir.display()));
    if outcome.failed.is_empty() {
        Ok(ExitCode::SUCCESS)
    } else {
        log(&format!("failed for good: {}", outcome.failed.join(", ")));
        Ok(ExitCode::FAILURE)
    }
}
