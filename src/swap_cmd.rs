//! `pylonloc swap`: asks the running launcher to replace one stage's process,
//! make before break.

use std::path::PathBuf;
use std::process::ExitCode;

use pylonloc_common::control::{self, Request, Response};

use crate::DomainArg;

pub fn run(
    domain: &DomainArg,
    stage: String,
    exec: Option<PathBuf>,
    set: Vec<String>,
) -> Result<ExitCode, String> {
    let domain = domain.resolve()?;
    let exec = exec
        .map(|p| std::fs::canonicalize(&p).map_err(|e| format!("--exec {}: {e}", p.display())))
        .transpose()?
        .map(|p| p.display().to_string());
    match control::request(domain.name(), &Request::Swap { stage, exec, set })? {
        Response::Swapped(r) => {
            println!(
                "swapped `{}`: pid {} -> {} ({:.0} ms side by side)",
                r.stage, r.old_pid, r.new_pid, r.overlap_ms
            );
            Ok(ExitCode::SUCCESS)
        }
        Response::Error(e) => Err(e),
        Response::Status(_) => Err("unexpected reply".into()),
    }
}
