//! The end-of-run latency report: `report.json` for scripts, `report.md` for people.

use std::fmt::Write as _;
use std::path::Path;

use crate::shm::{mib, TopicBudget};
use pylonloc_common::control::StatusReport;

pub fn markdown(status: &StatusReport) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# pylonloc run: domain `{}`, {:.1} s\n",
        status.domain, status.uptime_s
    );
    let _ = writeln!(
        md,
        "| stage | state | restarts | hangs | swaps | received | published | gaps | duplicates | errors | in/out Hz | process p50/p99 ms | latency p50/p99/max ms | cpu s | rss / peak MiB |"
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for s in &status.stages {
        let t = &s.totals;
        let usage = s.stats.as_ref().map_or(" - | - ".to_owned(), |st| {
            format!(
                "{:.1} | {:.0} / {:.0}",
                st.cpu_s,
                st.rss_kb as f64 / 1024.0,
                st.peak_rss_kb as f64 / 1024.0
            )
        });
        let (rate, process, latency) = match &s.stats {
            Some(st) => (
                format!("{:.1} / {:.1}", st.input_hz, st.output_hz),
                format!(
                    "{:.3} / {:.3}",
                    st.process_p50_us / 1e3,
                    st.process_p99_us / 1e3
                ),
                if st.latency_samples > 0 {
                    format!(
                        "{:.3} / {:.3} / {:.3}",
                        st.latency_p50_us / 1e3,
                        st.latency_p99_us / 1e3,
                        st.latency_max_us / 1e3
                    )
                } else {
                    "-".into()
                },
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {rate} | {process} | {latency} | {usage} |",
            s.name,
            s.state,
            s.restarts,
            s.hangs,
            s.swaps,
            t.received,
            t.published,
            t.gaps,
            t.duplicates,
            t.errors
        );
    }
    let _ = writeln!(
        md,
        "\nLatency is measured from the source's publication to the end of each stage's processing (trace headers, CLOCK_MONOTONIC); process is the time inside the stage."
    );
    md
}

pub fn write(dir: &Path, status: &StatusReport, budget: &[TopicBudget]) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    let json = serde_json::json!({
        "status": status,
        "shm": budget.iter().map(|b| serde_json::json!({
            "service": b.service, "kind": b.kind, "bytes": b.bytes, "mib": mib(b.bytes),
        })).collect::<Vec<_>>(),
    });
    std::fs::write(
        dir.join("report.json"),
        serde_json::to_string_pretty(&json)?,
    )?;
    std::fs::write(dir.join("report.md"), markdown(status))
}

/// `results/20261213-223124`: UTC, sortable.
pub fn default_out_dir() -> std::path::PathBuf {
    let secs = pylonloc_common::clock::realtime_ns() / 1_000_000_000;
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let (y, m, d) = civil_from_days(days as i64);
    std::path::PathBuf::from("results").join(format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    ))
}

/// Howard Hinnant's days-to-civil conversion (proleptic Gregorian calendar).
fn civil_from_days(z: i64) -> (i64, u32, u32) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let m = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    (yoe + era * 400 + i64::from(m <= 2), m, d)
}

/// The accuracy table of a run, from the eval stage's `summary.json` (if it ran).
pub fn accuracy(out_dir: &std::path::Path) -> Option<String> {
    let text = std::fs::read_to_string(out_dir.join("summary.json")).ok()?;
    let s: serde_json::Value = serde_json::from_str(&text).ok()?;
    let f = |k: &str| s[k].as_f64().unwrap_or(f64::NAN);
    let mut md = String::new();
    let _ = writeln!(
        md,
        "## Accuracy (ground truth, {:.0} s of flight)\n",
        f("duration_s")
    );
    let _ = writeln!(md, "| | fused | GPS-only | ratio |\n|---|---|---|---|");
    // One fused-vs-GPS-only row: values with `digits` decimals and `unit`.
    let mut row = |label: &str, fused: f64, gps: f64, digits: usize, unit: &str| {
        let _ = writeln!(
            md,
            "| {label} | {fused:.digits$} {unit} | {gps:.digits$} {unit} | {:.3} |",
            fused / gps
        );
    };
    row(
        "horizontal ATE RMSE",
        f("ate_fused_m"),
        f("ate_gps_m"),
        3,
        "m",
    );
    row(
        "heading RMSE (GPS-only: the compass)",
        f("heading_rmse_fused_deg"),
        f("heading_rmse_compass_deg"),
        2,
        "deg",
    );
    row(
        "largest heading error",
        errors_max(&s, "fused"),
        errors_max(&s, "gps_only"),
        2,
        "deg",
    );
    let errors = &s["errors"];
    for (k, length) in errors["relative_lengths_m"]
        .as_array()
        .into_iter()
        .flatten()
        .enumerate()
    {
        let rel = |e: &str| {
            errors[e]["relative"][k]["trans_m"]["rmse"]
                .as_f64()
                .unwrap_or(f64::NAN)
        };
        row(
            &format!("relative error over {length} m (rpg)"),
            rel("fused"),
            rel("gps_only"),
            3,
            "m",
        );
    }
    let _ = writeln!(
        md,
        "\nrpg's relative error compares motion in the body frame at each sub-trajectory's \
         start, so it grows with the heading error times the length."
    );
    let _ = writeln!(
        md,
        "\nTower fixes: {:.2} Hz used, {} rejected by the gate; GPS fixes rejected: {}, \
         compass readings rejected as jumps: {}, persistent offsets taken as the new bias: \
         GPS {}, compass {}. \
         Valid fixes against ground truth: {:.3} m horizontal, {:.2} deg heading (RMSE). \
         From a second after the first fix the fused heading stays within {:.2} deg; the longest pause \
         between valid fixes is {:.1} s.",
        f("fix_rate_hz"),
        s["fixes_rejected"],
        s["gps_rejected"],
        s["compass_rejected"],
        s["gps_reacquired"],
        s["compass_reacquired"],
        f("fix_error_m"),
        f("fix_heading_error_deg"),
        f("heading_max_once_localised_deg"),
        f("longest_fix_gap_s"),
    );
    let nees = |k: &str, field: &str| s[k][field].as_f64().unwrap_or(f64::NAN);
    let _ = writeln!(
        md,
        "\nCovariance consistency (horizontal NEES; a consistent filter has mean 2 and 95 % \
         of samples below 5.99): fused mean {:.2}, {:.1} % below; GPS-only mean {:.2}, {:.1} % below.",
        nees("consistency_fused", "mean_nees"),
        100.0 * nees("consistency_fused", "within_95"),
        nees("consistency_gps", "mean_nees"),
        100.0 * nees("consistency_gps", "within_95"),
    );
    let _ = writeln!(md, "\n| latency | p50 ms | p99 ms |\n|---|---|---|");
    let _ = writeln!(
        md,
        "| scan published -> estimate published | {:.2} | {:.2} |",
        f("latency_e2e_p50_ms"),
        f("latency_e2e_p99_ms")
    );
    if let Some(obj) = s.as_object() {
        for (k, v) in obj {
            if let Some(stage) = k
                .strip_prefix("latency_")
                .and_then(|r| r.strip_suffix("_p50_ms"))
                .filter(|st| *st != "e2e")
            {
                let p99 = obj
                    .get(&format!("latency_{stage}_p99_ms"))
                    .and_then(|v| v.as_f64())
                    .unwrap_or(f64::NAN);
                let _ = writeln!(
                    md,
                    "| {stage} (in stage) | {:.2} | {p99:.2} |",
                    v.as_f64().unwrap_or(f64::NAN)
                );
            }
        }
    }
    let _ = writeln!(
        md,
        "\nFiles: summary.json, stamped_groundtruth.txt, stamped_traj_estimate.txt, stamped_gps_only.txt, stamped_fixes.txt (TUM) in {}",
        out_dir.display()
    );
    let plots: Vec<&str> = s["plots"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|p| p.as_str())
        .collect();
    let _ = if plots.is_empty() {
        writeln!(md, "Plots: none (see the eval stage's log)")
    } else {
        writeln!(md, "Plots: {}", plots.join(", "))
    };
    Some(md)
}

/// The largest heading error of one estimate in a summary, deg.
fn errors_max(s: &serde_json::Value, estimate: &str) -> f64 {
    s["errors"][estimate]["heading_deg"]["max"]
        .as_f64()
        .unwrap_or(f64::NAN)
}

#[cfg(test)]
mod tests {
    #[test]
    fn civil_dates() {
        assert_eq!(super::civil_from_days(0), (1970, 1, 1));
        assert_eq!(super::civil_from_days(20_800), (2026, 12, 13));
    }
}
