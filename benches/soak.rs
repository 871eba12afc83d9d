//! `cargo bench --bench soak`: the main job's pipeline in real time at 10 Hz with
//! full 262,144-point scans for 30 minutes (`PYLONLOC_SOAK_MINUTES`), sampling every
//! stage's statistics through `pylonloc status` every 5 s. Report in
//! `target/soak/`: `report.md` (sequence gaps, RSS growth after warm-up, latency
//! p99 at the start and the end, /dev/shm use), `samples.csv`, `rss.png`,
//! `latency.png`.

use std::fmt::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use pylonloc_common::eval::plot::{self, Panel, Series};

const SAMPLE: Duration = Duration::from_secs(5);
/// RSS is compared from here on: allocators and caches settle in the first minute.
const WARM_UP_S: f64 = 60.0;

struct StageSample {
    name: String,
    rss_mib: f64,
    /// Private memory (`RssAnon`): what a leak grows. The rest of the resident
    /// size is mostly pages of the preallocated iceoryx2 pools, resident once touched.
    heap_mib: f64,
    p99_ms: f64,
    gaps: u64,
    /// A source's late clock periods; caught up unless gaps show downstream.
    late_ticks: u64,
    published: u64,
}

struct Sample {
    t: f64,
    stages: Vec<StageSample>,
    shm_mib: f64,
}

type Track = (String, Vec<(f64, f64)>);

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let minutes: f64 = std::env::var("PYLONLOC_SOAK_MINUTES")
        .ok()
        .and_then(|m| m.parse().ok())
        .unwrap_or(30.0);
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let built = Command::new(cargo)
        .args(["build", "--release", "--workspace", "--bins"])
        .current_dir(root)
        .status()
        .expect("cargo build");
    assert!(built.success(), "building the stages failed");

    let out = root.join("target/soak");
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).unwrap();
    let domain = format!("soak{}", std::process::id());
    let pylonloc = root.join("target/release/pylonloc");
    let flight_s = minutes * 60.0 + 10.0;
    // One long orbit leg, so the flight lasts the whole soak.
    let set = format!(
        "sim.set=[\"duration_s={flight_s}\", \"trajectory.legs=[{{ radius_m = 15.0, height_m = 18.0, duration_s = {flight_s} }}]\"]"
    );
    let mut launcher = Command::new(&pylonloc)
        .args([
            "launch",
            "launch.toml",
            "--set",
            "sim.pacing=realtime",
            "--set",
        ])
        .arg(&set)
        .arg("--out")
        .arg(out.join("run"))
        .env("PYLONLOC_DOMAIN", &domain)
        .current_dir(root)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(out.join("launch.log")).unwrap())
        .spawn()
        .expect("pylonloc launch");
    eprintln!(
        "soak: {minutes} min in domain `{domain}`, log in {}",
        out.join("launch.log").display()
    );

    let start = Instant::now();
    let mut samples = Vec::new();
    while launcher.try_wait().unwrap().is_none() {
        std::thread::sleep(SAMPLE);
        let status = Command::new(&pylonloc)
            .args(["status", "--json", "--domain", &domain])
            .output()
            .expect("pylonloc status");
        let Ok(v) = serde_json::from_slice::<serde_json::Value>(&status.stdout) else {
            continue;
        };
        let stages = v["stages"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| {
                let st = &s["stats"];
                StageSample {
                    name: s["name"].as_str().unwrap().to_owned(),
                    rss_mib: st["rss_kb"].as_f64().unwrap_or(0.0) / 1024.0,
                    heap_mib: s["pid"].as_u64().map_or(0.0, rss_anon_mib),
                    p99_ms: st["latency_p99_us"].as_f64().unwrap_or(0.0) / 1e3,
                    gaps: s["totals"]["gaps"].as_u64().unwrap_or(0),
                    late_ticks: s["totals"]["late_ticks"].as_u64().unwrap_or(0),
                    published: s["totals"]["published"].as_u64().unwrap_or(0),
                }
            })
            .collect();
        samples.push(Sample {
            t: start.elapsed().as_secs_f64(),
            stages,
            shm_mib: shm_used_mib(&domain),
        });
    }
    let exit = launcher.wait().unwrap();
    report(&out, minutes, &samples, exit.success());
}

/// `RssAnon` of a process, MiB (0 when it has gone).
fn rss_anon_mib(pid: u64) -> f64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("RssAnon:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        })
        .map_or(0.0, |kb| kb / 1024.0)
}

/// Bytes of this domain's files in /dev/shm.
fn shm_used_mib(domain: &str) -> f64 {
    let prefix = format!("pyl_{domain}_");
    std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .filter_map(|e| e.metadata().ok())
        .map(|m| m.len() as f64 / (1024.0 * 1024.0))
        .sum()
}

fn verdict(met: bool) -> &'static str {
    if met {
        "met"
    } else {
        "NOT met"
    }
}

fn report(out: &Path, minutes: f64, samples: &[Sample], ok: bool) {
    let mut csv = String::from(
        "t_s,stage,rss_mib,heap_mib,latency_p99_ms,gaps,late_ticks,published,shm_mib\n",
    );
    for s in samples {
        for x in &s.stages {
            let _ = writeln!(
                csv,
                "{:.1},{},{:.2},{:.2},{:.3},{},{},{},{:.1}",
                s.t,
                x.name,
                x.rss_mib,
                x.heap_mib,
                x.p99_ms,
                x.gaps,
                x.late_ticks,
                x.published,
                s.shm_mib
            );
        }
    }
    std::fs::write(out.join("samples.csv"), csv).unwrap();
    let names: Vec<String> = samples
        .last()
        .map(|s| s.stages.iter().map(|x| x.name.clone()).collect())
        .unwrap_or_default();
    let warm_up = WARM_UP_S.min(0.2 * minutes * 60.0);
    // From the end of the warm-up to the last sample with every stage alive: once
    // the flight ends, stages exit one by one and their last figures are the stop's.
    let warm: Vec<&Sample> = samples
        .iter()
        .filter(|s| s.t >= warm_up)
        .take_while(|s| s.stages.iter().all(|x| x.heap_mib > 0.0))
        .collect();
    let mut md = format!(
        "# Soak: {minutes} min real time, 10 Hz, 262,144-point scans ({} samples, the run {})\n\n\
         Heap is the process's private resident memory (`RssAnon`), where a leak shows; \
         RSS also counts the pages of the shared-memory pools a stage has touched, which \
         grows (in whole samples) when a burst first uses more of the preallocated pool.\n\n\
         Gaps are sequence numbers missing on a stage's inputs after warm-up; late ticks \
         are a source's clock periods it woke up late for (it publishes their samples \
         late, so only gaps downstream would show a loss).\n\n\
         | stage | published | gaps after warm-up | late ticks | heap after warm-up / at the end MiB | heap growth | RSS after warm-up / at the end MiB | RSS growth | latency p99 first / last ms |\n\
         |---|---|---|---|---|---|---|---|---|\n",
        samples.len(),
        if ok { "ended cleanly" } else { "FAILED" }
    );
    let (mut worst_heap, mut worst_rss, mut gaps) = (f64::NEG_INFINITY, f64::NEG_INFINITY, 0);
    let mut rss: Vec<Track> = Vec::new();
    let mut latency: Vec<Track> = Vec::new();
    for (i, name) in names.iter().enumerate() {
        let track = |f: fn(&StageSample) -> f64| -> Vec<(f64, f64)> {
            samples
                .iter()
                .filter_map(|s| s.stages.get(i).map(|x| (s.t, f(x))))
                .collect()
        };
        rss.push((name.clone(), track(|x| x.heap_mib)));
        latency.push((name.clone(), track(|x| x.p99_ms)));
        let first = warm.first().and_then(|s| s.stages.get(i));
        if let (Some(a), Some(b)) = (first, warm.last().and_then(|s| s.stages.get(i))) {
            let growth = |a: f64, b: f64| 100.0 * (b - a) / a.max(1e-9);
            let (heap, rss) = (growth(a.heap_mib, b.heap_mib), growth(a.rss_mib, b.rss_mib));
            worst_heap = worst_heap.max(heap);
            worst_rss = worst_rss.max(rss);
            gaps += b.gaps - a.gaps;
            let _ = writeln!(
                md,
                "| {name} | {} | {} | {} | {:.1} / {:.1} | {heap:+.1} % | {:.1} / {:.1} | {rss:+.1} % | {:.2} / {:.2} |",
                b.published,
                b.gaps - a.gaps,
                b.late_ticks - a.late_ticks,
                a.heap_mib,
                b.heap_mib,
                a.rss_mib,
                b.rss_mib,
                a.p99_ms,
                b.p99_ms
            );
        }
    }
    if let (Some(a), Some(b)) = (warm.first(), warm.last()) {
        let _ = writeln!(
            md,
            "\n/dev/shm of the domain: {:.1} MiB after warm-up, {:.1} MiB at the end.",
            a.shm_mib, b.shm_mib
        );
        let _ = writeln!(
            md,
            "\nGoals: sequence gaps after warm-up {gaps} (goal 0): {}; largest RSS growth \
             {worst_rss:+.1} % (goal < 5 %): {}; largest heap growth {worst_heap:+.1} % \
             (the stricter leak check, goal < 5 %): {}; /dev/shm growth {:+.1} MiB (goal 0): {}.",
            verdict(gaps == 0),
            verdict(worst_rss < 5.0),
            verdict(worst_heap < 5.0),
            b.shm_mib - a.shm_mib,
            verdict(b.shm_mib <= a.shm_mib)
        );
    }
    let _ = writeln!(
        md,
        "\nPlots: rss.png, latency.png; every sample in samples.csv."
    );
    let colors = [
        plot::FUSED,
        plot::GPS,
        plot::FIX,
        plot::TOWER,
        plot::TRUTH,
        plot::VIOLET,
    ];
    for (file, title, label, tracks) in [
        (
            "rss.png",
            "Private memory (RssAnon) per stage",
            "heap, MiB",
            &rss,
        ),
        (
            "latency.png",
            "Latency p99 per stage (capture to done)",
            "p99, ms",
            &latency,
        ),
    ] {
        let series: Vec<Series<'_>> = tracks
            .iter()
            .enumerate()
            .map(|(i, (name, points))| Series {
                label: name,
                color: colors[i % colors.len()],
                points,
            })
            .collect();
        let panels = [Panel {
            y_label: label,
            series,
        }];
        if let Err(e) = plot::time_series(&out.join(file), title, &panels) {
            eprintln!("{file}: {e}");
        }
    }
    std::fs::write(out.join("report.md"), &md).unwrap();
    print!("{md}");
    assert!(
        ok,
        "the soak run failed; see {}",
        out.join("launch.log").display()
    );
}
