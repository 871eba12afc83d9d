//! The bench report: `bench.json` for scripts, `bench.md` for people, and the
//! plots `transport.png` and `stages.png`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::style::RGBColor;
use pylonloc_common::eval::plot::{self, Series};

use super::Bench;

const IPC: RGBColor = RGBColor(30, 90, 200);
const SPIN: RGBColor = RGBColor(40, 160, 60);
const BARE: RGBColor = RGBColor(120, 120, 120);
const SOCKET: RGBColor = RGBColor(230, 120, 20);
const STAGE_COLORS: [RGBColor; 4] = [
    RGBColor(30, 90, 200),
    RGBColor(40, 160, 60),
    RGBColor(200, 30, 30),
    RGBColor(130, 60, 160),
];

pub fn write(bench: &Bench, out: &Path) -> Result<Vec<PathBuf>, String> {
    let io = |p: &Path, e: std::io::Error| format!("{}: {e}", p.display());
    let json = out.join("bench.json");
    let text = serde_json::to_string_pretty(bench).map_err(|e| e.to_string())?;
    std::fs::write(&json, text + "\n").map_err(|e| io(&json, e))?;
    let md = out.join("bench.md");
    std::fs::write(&md, markdown(bench)).map_err(|e| io(&md, e))?;
    let mut files = vec![json, md];
    match plots(bench, out) {
        Ok(mut pngs) => files.append(&mut pngs),
        // The figures are in the JSON and Markdown; only the pictures are missing.
        Err(e) => eprintln!("pylonloc bench: no plots: {e}"),
    }
    Ok(files)
}

fn plots(bench: &Bench, out: &Path) -> Result<Vec<PathBuf>, String> {
    let t = &bench.transport;
    let line = |f: fn(&super::transport::TransportRow) -> f64| -> Vec<(f64, f64)> {
        t.iter().map(|r| (r.bytes as f64, f(r))).collect()
    };
    let (ipc, spin, bare, socket) = (
        line(|r| r.iceoryx2_p50_us),
        line(|r| r.spin_p50_us),
        line(|r| r.bare_iceoryx2_p50_us),
        line(|r| r.socket_p50_us),
    );
    let transport = out.join("transport.png");
    plot::log_log(
        &transport,
        "One hop between two processes: median latency",
        "message, bytes",
        "publish -> receive, us",
        &[
            Series {
                label: "pylonloc (iceoryx2, event wake-up)",
                color: IPC,
                points: &ipc,
            },
            Series {
                label: "pylonloc, spinning receiver",
                color: SPIN,
                points: &spin,
            },
            Series {
                label: "bare iceoryx2 pair, event wake-up",
                color: BARE,
                points: &bare,
            },
            Series {
                label: "Unix domain socket (copies)",
                color: SOCKET,
                points: &socket,
            },
        ],
    )
    .map_err(|e| e.to_string())?;
    let lines: Vec<(String, Vec<(f64, f64)>)> = bench
        .stages
        .iter()
        .filter(|(_, rows)| rows.len() > 1)
        .map(|(name, rows)| {
            (
                format!("{name} (median)"),
                rows.iter().map(|r| (r.points as f64, r.p50_ms)).collect(),
            )
        })
        .collect();
    let series: Vec<Series<'_>> = lines
        .iter()
        .zip(STAGE_COLORS.iter().cycle())
        .map(|((label, points), &color)| Series {
            label,
            color,
            points,
        })
        .collect();
    let stages = out.join("stages.png");
    plot::log_log(
        &stages,
        "Processing time per scan, one thread",
        "points per scan",
        "ms",
        &series,
    )
    .map_err(|e| e.to_string())?;
    Ok(vec![transport, stages])
}

fn verdict(ok: bool) -> &'static str {
    if ok {
        "met"
    } else {
        "not met"
    }
}

pub fn markdown(b: &Bench) -> String {
    let mut md = String::new();
    let s = &b.settings;
    let _ = writeln!(
        md,
        "# pylonloc bench{}\n",
        if s.quick { " (quick)" } else { "" }
    );
    let _ = writeln!(
        md,
        "## Transport: one hop between two processes\n\n{} messages per size at {} Hz (the receiver is asleep when each arrives); latency from the stamp just before publication to the receiver holding the message, CLOCK_MONOTONIC. The spinning receiver polls instead of sleeping (`spin_us` in launch.toml).\n",
        s.transport_samples, s.rate_hz
    );
    table_head(&mut md, "| bytes | pylonloc p50 / p99 / max us | spinning p50 / p99 us | bare iceoryx2 p50 / p99 us | Unix socket p50 / p99 / max us | socket / pylonloc |");
    for r in &b.transport {
        let _ = writeln!(
            md,
            "| {} | {:.1} / {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} / {:.1} | {:.1}x |",
            r.bytes,
            r.iceoryx2_p50_us,
            r.iceoryx2_p99_us,
            r.iceoryx2_max_us,
            r.spin_p50_us,
            r.spin_p99_us,
            r.bare_iceoryx2_p50_us,
            r.bare_iceoryx2_p99_us,
            r.socket_p50_us,
            r.socket_p99_us,
            r.socket_max_us,
            r.socket_over_iceoryx2
        );
    }
    let at = |bytes: usize| b.transport.iter().find(|r| r.bytes == bytes);
    if let (Some(first), Some(last)) = (b.transport.first(), b.transport.last()) {
        let flat = last.iceoryx2_p50_us / first.iceoryx2_p50_us;
        let overhead = b
            .transport
            .iter()
            .map(|r| r.iceoryx2_p50_us - r.bare_iceoryx2_p50_us)
            .sum::<f64>()
            / b.transport.len() as f64;
        let _ = writeln!(
            md,
            "\n- Flat across sizes: {} B is {flat:.2}x the {} B median (goal <= 1.5x: {}).",
            last.bytes,
            first.bytes,
            verdict(flat <= 1.5)
        );
        let _ = writeln!(
            md,
            "- What the runtime adds to a bare iceoryx2 pair: {overhead:+.1} us on average over the sizes."
        );
    }
    if let Some(r) = at(4 << 20) {
        let _ = writeln!(
            md,
            "- 4 MiB: median {:.1} us (goal <= 40 us: {}); socket {:.1}x slower (goal >= 15x: {}); spinning {:.1} us, {:.0}x faster than the socket.",
            r.iceoryx2_p50_us,
            verdict(r.iceoryx2_p50_us <= 40.0),
            r.socket_over_iceoryx2,
            verdict(r.socket_over_iceoryx2 >= 15.0),
            r.spin_p50_us,
            r.socket_p50_us / r.spin_p50_us.max(1e-9)
        );
    }
    if let Some(r) = at(16 << 20) {
        let _ = writeln!(
            md,
            "- 16 MiB: socket {:.1}x slower (goal >= 100x: {}); {:.0}x slower than the spinning receiver.",
            r.socket_over_iceoryx2,
            verdict(r.socket_over_iceoryx2 >= 100.0),
            r.socket_p50_us / r.spin_p50_us.max(1e-9)
        );
    }

    let l = &b.wake_limit;
    let _ = writeln!(
        md,
        "\n### Pinned (launch.toml `cpus`)\n\nThe same hops with sender and receiver on one core, and on two fixed cores; the bare pair on the same one core. The machine's own wake-up limit, the smallest message through the bare pair: {:.1} / {:.1} us unpinned, {:.1} / {:.1} us pinned to one core (p50 / p99).\n",
        l.p50_us, l.p99_us, l.pinned_p50_us, l.pinned_p99_us
    );
    table_head(&mut md, "| bytes | pylonloc one core p50 / p99 us | two cores p50 / p99 us | bare one core p50 / p99 us | one core / limit | one core / bare | socket / one core |");
    for r in &b.transport {
        let _ = writeln!(
            md,
            "| {} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.2}x | {:.2}x | {:.1}x |",
            r.bytes,
            r.pinned_p50_us,
            r.pinned_p99_us,
            r.pinned_two_p50_us,
            r.pinned_two_p99_us,
            r.bare_pinned_p50_us,
            r.bare_pinned_p99_us,
            r.pinned_p50_us / l.pinned_p50_us.max(1e-9),
            r.pinned_p50_us / r.bare_pinned_p50_us.max(1e-9),
            r.socket_p50_us / r.pinned_p50_us.max(1e-9),
        );
    }
    if let (Some(first), Some(last), Some(r4)) =
        (b.transport.first(), b.transport.last(), at(4 << 20))
    {
        let flat = last.pinned_p50_us / first.pinned_p50_us.max(1e-9);
        let _ = writeln!(
            md,
            "\n- Pinned, 4 MiB: {:.2}x the pinned wake-up limit (goal <= 1.2x: {}), {:.2}x the bare pair pinned alike (goal <= 1.1x: {}), {:.1}x faster than the socket (goal >= 15x: {}); {} B is {flat:.2}x the {} B median (goal <= 1.5x: {}).",
            r4.pinned_p50_us / l.pinned_p50_us.max(1e-9),
            verdict(r4.pinned_p50_us <= 1.2 * l.pinned_p50_us),
            r4.pinned_p50_us / r4.bare_pinned_p50_us.max(1e-9),
            verdict(r4.pinned_p50_us <= 1.1 * r4.bare_pinned_p50_us),
            r4.socket_p50_us / r4.pinned_p50_us.max(1e-9),
            verdict(r4.socket_p50_us >= 15.0 * r4.pinned_p50_us),
            last.bytes,
            first.bytes,
            verdict(flat <= 1.5)
        );
        if let Some(r16) = at(16 << 20) {
            let _ = writeln!(
                md,
                "- Pinned, 16 MiB: {:.1}x faster than the socket (goal >= 50x: {}).",
                r16.socket_p50_us / r16.pinned_p50_us.max(1e-9),
                verdict(r16.socket_p50_us >= 50.0 * r16.pinned_p50_us)
            );
        }
        let _ = writeln!(
            md,
            "- Spinning, 4 MiB: {:.2}x the 1 KiB spinning hop (goal <= 2x: {}).",
            r4.spin_p50_us / first.spin_p50_us.max(1e-9),
            verdict(r4.spin_p50_us <= 2.0 * first.spin_p50_us)
        );
    }

    if !b.wake_up.is_empty() {
        let _ = writeln!(
            md,
            "\n### Wake-up against the message rate\n\nThe same hop at higher rates: the receiver sleeps less between messages. On a VM an idle vCPU is parked by the host after a short polling window, and waking it costs about 100 us whatever carries the message.\n"
        );
        table_head(
            &mut md,
            "| rate Hz | bytes | pylonloc p50 / p99 us | bare iceoryx2 p50 / p99 us |",
        );
        for w in &b.wake_up {
            let _ = writeln!(
                md,
                "| {} | {} | {:.1} / {:.1} | {:.1} / {:.1} |",
                w.rate_hz,
                w.bytes,
                w.iceoryx2_p50_us,
                w.iceoryx2_p99_us,
                w.bare_iceoryx2_p50_us,
                w.bare_iceoryx2_p99_us
            );
        }
    }
    let _ = writeln!(
        md,
        "\n## Stages: processing time per scan\n\nfilter, segment and icp on {} simulated OS0-128 scans of `{}` thinned to each point count (524,288: two consecutive scans merged), one thread; fuse per message from the end-to-end run's own statistics.\n",
        s.stage_scans,
        s.scenario.display()
    );
    table_head(
        &mut md,
        "| stage | points | p50 ms | p99 ms | heap allocations per scan (median) |",
    );
    for (name, rows) in &b.stages {
        for r in rows {
            let allocs = r.allocs_per_scan.map_or("-".to_owned(), |a| a.to_string());
            let _ = writeln!(
                md,
                "| {name} | {} | {:.3} | {:.3} | {allocs} |",
                r.points, r.p50_ms, r.p99_ms
            );
        }
    }
    for (name, rows) in b.stages.iter().filter(|(_, r)| r.len() > 1) {
        if let (Some(a), Some(z)) = (rows.first(), rows.last()) {
            let _ = writeln!(
                md,
                "- {name}: {:.1}x the points cost {:.1}x the time.",
                z.points as f64 / a.points as f64,
                z.p50_ms / a.p50_ms.max(1e-9)
            );
        }
    }

    let e = &b.e2e;
    let _ = writeln!(
        md,
        "\n## End to end: {:.1} s of flight in lockstep, {} scans\n\nFrom a scan's publication to the estimate for it (trace headers): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms (goals p50 <= 10 ms: {}, p99 <= 20 ms: {}).\n",
        e.flight_s,
        e.scans,
        e.p50_ms,
        e.p99_ms,
        e.max_ms,
        verdict(e.p50_ms <= 10.0),
        verdict(e.p99_ms <= 20.0)
    );
    let p = &b.e2e_pinned;
    let _ = writeln!(
        md,
        "The same flight with {} on CPU {} (launch.toml `cpus`): p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; p99 pinned / unpinned {:.2} (goal <= 1: {}).\n",
        p.stages.join(", "),
        p.cpu,
        p.p50_ms,
        p.p99_ms,
        p.max_ms,
        p.p99_ms / e.p99_ms.max(1e-9),
        verdict(p.p99_ms <= e.p99_ms)
    );
    table_head(&mut md, "| stage | in stage p50 / p99 ms | per message p50 / p99 ms | received | CPU s | CPU % | RSS MiB | peak | after warm-up | growth | private MiB | private growth |");
    let ms = |v: Option<f64>| v.map_or("-".into(), |v| format!("{v:.2}"));
    for st in &e.stages {
        let _ = writeln!(
            md,
            "| {} | {} / {} | {:.3} / {:.3} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:+.1} % | {:.1} | {:+.1} % |",
            st.stage,
            ms(st.p50_ms),
            ms(st.p99_ms),
            st.process_p50_ms,
            st.process_p99_ms,
            st.received,
            st.cpu_s,
            st.cpu_percent,
            st.rss_mb,
            st.peak_rss_mb,
            st.warm_rss_mb,
            st.rss_growth_percent,
            st.private_mb,
            st.private_growth_percent
        );
    }
    let _ = writeln!(
        md,
        "\nGrowth is since the stage had handled 100 messages. In one flight it includes the flight's high-water mark: buffers sized by the largest scan or cluster so far, and pool pages first touched by a larger message (the part of RSS that is not private). The leak test is the soak over 10,000 scans and more (`cargo bench --bench soak`)."
    );
    let _ = writeln!(
        md,
        "\nShared memory: {:.1} MiB reserved (worst case of every topic), {:.1} MiB touched at most during the run.",
        e.shm_budget_mb, e.shm_used_mb
    );
    let _ = writeln!(
        md,
        "\n## Bridge: the link off the UAV\n\nThe main job in real time with a `bridge` stage, and a zenoh subscriber in the bench process on loopback for {:.1} s. Latency: from the producing stage's publication on iceoryx2 to the sample here (CLOCK_MONOTONIC, one machine).\n",
        b.bridge.connected_s
    );
    table_head(
        &mut md,
        "| topic | messages | Hz | bytes / message | kB/s | latency p50 / p99 / max ms |",
    );
    for t in &b.bridge.topics {
        let latency = match (t.latency_p50_ms, t.latency_p99_ms, t.latency_max_ms) {
            (Some(a), Some(b), Some(c)) => format!("{a:.3} / {b:.3} / {c:.3}"),
            _ => "-".into(),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {:.1} | {:.0} | {:.1} | {latency} |",
            t.topic, t.messages, t.hz, t.bytes_per_message, t.kbytes_per_s
        );
    }
    if let [live, stalled, ..] = b.bridge.uav.as_slice() {
        let _ = writeln!(
            md,
            "\nThe UAV's own latency (capture to estimate, real time), the same flight with the link live and with its one subscriber stalled (SIGSTOP: its TCP window fills, then its lease expires):\n\n| link | scans | e2e p50 / p99 / max ms |\n|---|---|---|"
        );
        for u in [live, stalled] {
            let _ = writeln!(
                md,
                "| {} | {} | {:.2} / {:.2} / {:.2} |",
                u.link, u.scans, u.e2e_p50_ms, u.e2e_p99_ms, u.e2e_max_ms
            );
        }
        let _ = writeln!(
            md,
            "\nStalled / live: p50 {:.2}x, p99 {:.2}x.",
            stalled.e2e_p50_ms / live.e2e_p50_ms,
            stalled.e2e_p99_ms / live.e2e_p99_ms
        );
    }
    if let Some(pcl) = &b.pcl {
        let _ = writeln!(
            md,
            "\n## PCL side by side\n\n`benches/pcl_side_by_side.sh`: PCL 1.13 and pylonloc on the same simulated scans, one core each, in alternating rounds (medians over the rounds).\n\n| step | PCL p50 ms | pylonloc p50 ms | PCL / pylonloc |\n|---|---|---|---|"
        );
        for step in pcl["steps"].as_array().into_iter().flatten() {
            let f = |key: &str| step[key].as_f64().unwrap_or(f64::NAN);
            let _ = writeln!(
                md,
                "| {} | {:.2} | {:.2} | {:.1}x |",
                step["step"].as_str().unwrap_or("?"),
                f("pcl_p50_ms"),
                f("pylonloc_p50_ms"),
                f("pcl_over_pylonloc")
            );
        }
    }
    md
}

/// A markdown table's header row and the separator under it, one column per `|`.
fn table_head(md: &mut String, header: &str) {
    let columns = header.matches('|').count().saturating_sub(1);
    let _ = writeln!(md, "{header}\n|{}", "---|".repeat(columns));
}
