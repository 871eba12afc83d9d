//! What `pylonloc launch` shows while the pipeline runs: flight time (of the total
//! when the simulator's scenario says it), scans done, the valid-fix rate, the
//! fused error against the truth when the pipeline has one, and the end-to-end
//! latency so far. On a terminal a status line redrawn every second (indicatif),
//! with the stages' log lines printed above it; otherwise one line every 10 s.
//!
//! It reads the topics like `pylonloc echo` does (a subscriber of its own: the
//! pipeline never waits for it) and the latency from the launcher's status.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use pylonloc_common::control::{self, Request, Response, StatusReport};
use pylonloc_common::domain::Domain;
use pylonloc_common::msg::MsgKind;
use pylonloc_common::runtime::{tool_node, Payload, TopicReader};
use pylonloc_common::viz::view::View;

use crate::launch_file::LaunchFile;

/// The status line, while there is one: every other line goes above it.
static BAR: Mutex<Option<ProgressBar>> = Mutex::new(None);

/// Prints a line to stderr, above the status line if one is drawn.
pub fn eprint_line(line: &str) {
    match BAR.lock().ok().as_deref().and_then(Option::as_ref) {
        Some(bar) => bar.println(line),
        None => eprintln!("{line}"),
    }
}

/// A long command's steps (`bench`, `model`): on a terminal a spinner with the
/// current step and the time so far, other lines printed above it; otherwise a
/// line per step. The spinner goes when this is dropped.
pub struct Activity {
    prefix: &'static str,
}

impl Activity {
    pub fn start(prefix: &'static str) -> Self {
        if std::io::stderr().is_terminal() {
            let bar = ProgressBar::new_spinner();
            if let Ok(style) = ProgressStyle::with_template("{spinner} {prefix}: {msg} [{elapsed}]")
            {
                bar.set_style(style);
            }
            bar.set_prefix(prefix);
            bar.enable_steady_tick(Duration::from_millis(200));
            if let Ok(mut slot) = BAR.lock() {
                *slot = Some(bar);
            }
        }
        Self { prefix }
    }

    pub fn step(&self, what: &str) {
        match BAR.lock().ok().as_deref().and_then(Option::as_ref) {
            Some(bar) => {
                bar.println(format!("{}: {what}", self.prefix));
                bar.set_message(what.to_owned());
            }
            None => eprintln!("{}: {what}", self.prefix),
        }
    }
}

impl Drop for Activity {
    fn drop(&mut self) {
        if let Some(bar) = BAR.lock().ok().and_then(|mut b| b.take()) {
            bar.finish_and_clear();
        }
    }
}

/// The topics progress is read from, and the stage whose latency is end to end.
pub struct Sources {
    estimate: Option<String>,
    fix: Option<String>,
    truth: Option<String>,
    /// The stage that publishes the tower fix (else the estimate): its latency is
    /// from the scan's publication to the fix, the chain the scan goes through.
    last_stage: Option<String>,
    /// The simulated flight's length, s.
    total_s: Option<f64>,
}

impl Sources {
    pub fn of(launch: &LaunchFile) -> Self {
        let produced = |kind: MsgKind| {
            launch.stages.iter().find_map(|s| {
                s.outputs
                    .iter()
                    .find(|(_, t)| launch.topics.get(*t).is_some_and(|t| t.kind == kind))
                    .map(|(_, t)| (s.name.clone(), launch.topics[t].service.clone()))
            })
        };
        let (estimate, fix) = (produced(MsgKind::Estimate), produced(MsgKind::TowerFix));
        Self {
            last_stage: fix.as_ref().or(estimate.as_ref()).map(|(s, _)| s.clone()),
            estimate: estimate.map(|(_, t)| t),
            fix: fix.map(|(_, t)| t),
            truth: produced(MsgKind::GroundTruth).map(|(_, t)| t),
            total_s: simulated_duration(launch),
        }
    }
}

/// The flight length of the simulator's scenario with its `set` overrides, if the
/// launch file has a simulator (its data-less stand-in, as the sim stage flies it).
fn simulated_duration(launch: &LaunchFile) -> Option<f64> {
    use pylonloc_common::sim::{scenario_with_overrides, simulation::flight_duration_s};
    let sim = launch
        .stages
        .iter()
        .find(|s| s.executable.file_name().is_some_and(|n| n == "sim"))?;
    let path = std::path::Path::new(sim.params.get("scenario")?.as_str()?);
    let set: Vec<String> = match sim.params.get("set") {
        Some(v) => v
            .as_array()?
            .iter()
            .map(|s| s.as_str().map(str::to_owned))
            .collect::<Option<_>>()?,
        None => Vec::new(),
    };
    let (scenario, flown, _) = scenario_with_overrides(path, &set).ok()?;
    let file = flown.display().to_string();
    flight_duration_s(&scenario, flown.parent()?, &file).ok()
}

#[derive(Debug, Default)]
struct Figures {
    scans: u64,
    fused_error_sum: f64,
    fused_error_n: u64,
    e2e_ms: Option<(f64, f64)>,
}

pub struct Progress {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Progress {
    /// Starts watching the pipeline in `domain` (whose services exist by now).
    pub fn start(sources: Sources, domain: Domain) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("progress".into())
            .spawn(move || {
                if let Err(e) = watch(&sources, &domain, &flag) {
                    eprint_line(&format!("[pylonloc] no progress line: {e}"));
                }
            })
            .ok();
        Self { stop, thread }
    }

    /// Stops watching and takes the status line away.
    pub fn finish(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn watch(sources: &Sources, domain: &Domain, stop: &AtomicBool) -> Result<(), String> {
    let node = tool_node(domain, "pylonloc-progress").map_err(|e| e.to_string())?;
    let open = |service: &Option<String>, kind| {
        service
            .as_ref()
            .and_then(|s| TopicReader::open(&node, s, kind).ok())
    };
    let estimate = open(&sources.estimate, MsgKind::Estimate);
    let fix = open(&sources.fix, MsgKind::TowerFix);
    let truth = open(&sources.truth, MsgKind::GroundTruth);
    let terminal = std::io::stderr().is_terminal();
    let every = if terminal {
        Duration::from_secs(1)
    } else {
        Duration::from_secs(10)
    };
    if terminal {
        let bar = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
        bar.set_style(ProgressStyle::with_template("{spinner} {msg}").map_err(|e| e.to_string())?);
        *BAR.lock().map_err(|e| e.to_string())? = Some(bar);
    }
    let mut view = View::default();
    let mut figures = Figures::default();
    let mut last_shown = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let mut got = false;
        // Truth first, so each estimate finds the truth of its time.
        for r in [&truth, &estimate, &fix].into_iter().flatten() {
            while let Ok(Some(())) = r.receive(|h, p| match p {
                Payload::GroundTruth(t) => view.truth(h.stamp_ns, t),
                Payload::Estimate(e) => view.estimate(h.stamp_ns, e),
                Payload::TowerFix(f) => {
                    figures.scans += 1;
                    view.scan(h.stamp_ns);
                    view.fix(h.stamp_ns, f);
                }
                _ => {}
            }) {
                got = true;
            }
        }
        if got {
            if let Some(e) = view.errors() {
                figures.fused_error_sum += e.fused_m;
                figures.fused_error_n += 1;
            }
        }
        if last_shown.elapsed() >= every {
            last_shown = Instant::now();
            if let Ok(Response::Status(report)) = control::request(domain.name(), &Request::Status)
            {
                figures.e2e_ms = e2e(&report, sources.last_stage.as_deref());
            }
            let line = describe(&view, &figures, sources.total_s);
            match BAR.lock().ok().as_deref().and_then(Option::as_ref) {
                Some(bar) => {
                    bar.set_message(line);
                    bar.tick();
                }
                None => eprintln!("[pylonloc] {line}"),
            }
        }
        match &estimate {
            Some(r) if !got => {
                let _ = r.wait(Duration::from_millis(100));
            }
            None => std::thread::sleep(Duration::from_millis(100)),
            _ => {}
        }
    }
    if let Some(bar) = BAR.lock().map_err(|e| e.to_string())?.take() {
        bar.finish_and_clear();
    }
    Ok(())
}

fn e2e(report: &StatusReport, stage: Option<&str>) -> Option<(f64, f64)> {
    let s = report
        .stages
        .iter()
        .find(|s| Some(s.name.as_str()) == stage)?;
    let st = s.stats.as_ref().filter(|st| st.latency_samples > 0)?;
    Some((st.latency_p50_us / 1e3, st.latency_p99_us / 1e3))
}

/// One status line.
fn describe(view: &View, f: &Figures, total_s: Option<f64>) -> String {
    let m = view.message();
    let mut parts = vec![match total_s {
        Some(total) => format!("flight {:.0} / {total:.0} s", m.t),
        None => format!("flight {:.0} s", m.t),
    }];
    parts.push(format!("scans {}", f.scans));
    parts.push(format!("valid fixes {:.1} Hz", m.rates.fix_hz));
    if let (Some(e), true) = (m.errors, f.fused_error_n > 0) {
        parts.push(format!(
            "fused error {:.2} m (mean {:.2})",
            e.fused_m,
            f.fused_error_sum / f.fused_error_n as f64
        ));
    }
    if let Some((p50, p99)) = f.e2e_ms {
        parts.push(format!("scan to fix p50 {p50:.1} ms, p99 {p99:.1} ms"));
    }
    parts.join(" | ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use pylonloc_common::msg::{Estimate, GroundTruth};

    #[test]
    fn the_line_says_what_is_known_and_nothing_else() {
        let mut view = View::default();
        let f = Figures::default();
        assert_eq!(
            describe(&view, &f, None),
            "flight 0 s | scans 0 | valid fixes 0.0 Hz"
        );
        for k in 0..=10u64 {
            let s = 1_000_000_000 * k;
            view.truth(
                s,
                &GroundTruth {
                    x: 1.0,
                    ..GroundTruth::default()
                },
            );
            view.estimate(s, &Estimate::default());
        }
        let f = Figures {
            scans: 100,
            fused_error_sum: 2.0,
            fused_error_n: 4,
            e2e_ms: Some((6.1, 11.6)),
        };
        assert_eq!(
            describe(&view, &f, Some(120.0)),
            "flight 10 / 120 s | scans 100 | valid fixes 0.0 Hz | fused error 1.00 m (mean 0.50) | scan to fix p50 6.1 ms, p99 11.6 ms"
        );
    }
}
