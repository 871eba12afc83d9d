//! `pylonloc status`: the running pipeline's stages, one line each (or JSON).

use std::process::ExitCode;

use pylonloc_common::control::{self, Request, Response};

use crate::{remote_cmd, DomainArg};

pub fn run(
    domain: &DomainArg,
    remote: &remote_cmd::RemoteArg,
    json: bool,
) -> Result<ExitCode, String> {
    let report = match &remote.remote {
        Some(endpoint) => remote_cmd::status(remote, endpoint)?,
        None => match control::request(domain.resolve()?.name(), &Request::Status)? {
            Response::Status(report) => report,
            Response::Error(e) => return Err(e),
            Response::Swapped(_) => return Err("unexpected reply".into()),
        },
    };
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?
        );
        return Ok(ExitCode::SUCCESS);
    }
    println!(
        "{:<14} {:>8} {:<10} {:>8} {:>8} {:>8} {:>10} {:>8} {:>8} {:>12} {:>12}  placement",
        "stage",
        "pid",
        "state",
        "restarts",
        "in Hz",
        "out Hz",
        "received",
        "gaps",
        "dups",
        "lat p50 ms",
        "lat p99 ms"
    );
    for s in &report.stages {
        let st = s.stats.unwrap_or_default();
        println!(
            "{:<14} {:>8} {:<10} {:>8} {:>8.1} {:>8.1} {:>10} {:>8} {:>8} {:>12.3} {:>12.3}  {}",
            s.name,
            s.pid.map_or("-".into(), |p| p.to_string()),
            s.state,
            s.restarts,
            st.input_hz,
            st.output_hz,
            s.totals.received,
            s.totals.gaps,
            s.totals.duplicates,
            st.latency_p50_us / 1e3,
            st.latency_p99_us / 1e3,
            if s.placement.is_empty() {
                "-"
            } else {
                &s.placement
            }
        );
    }
    Ok(ExitCode::SUCCESS)
}
