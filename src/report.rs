//! The end-of-run latency report: `report.json` for scripts, `report.md` for people.

use std::fmt::Write as _;
use std::path::Path;

use crate::control::StatusReport;
use crate::shm::{mib, TopicBudget};

pub fn markdown(status: &StatusReport) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# pylonloc run: domain `{}`, {:.1} s\n",
        status.domain, status.uptime_s
    );
    let _ = writeln!(
        md,
        "| stage | state | restarts | swaps | received | published | gaps | duplicates | errors | in/out Hz | process p50/p99 ms | latency p50/p99/max ms |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|");
    for s in &status.stages {
        let t = &s.totals;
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
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {rate} | {process} | {latency} |",
            s.name,
            s.state,
            s.restarts,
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

#[cfg(test)]
mod tests {
    #[test]
    fn civil_dates() {
        assert_eq!(super::civil_from_days(0), (1970, 1, 1));
        assert_eq!(super::civil_from_days(20_800), (2026, 12, 13));
    }
}
