//! The eval stage (the only one that reads ground truth): the estimate, the
//! GPS-only baseline and the truth to TUM files, and the accuracy and latency
//! figures of the run into `summary.json` in the results folder
//! (`eval/results.rs`).

use std::path::PathBuf;
use std::process::ExitCode;

use pylonloc_common::eval::results::{RunResults, Trajectory};
use pylonloc_common::msg::MsgKind;
use pylonloc_common::runtime::{
    results_dir, run_main, stage_names, Input, Outputs, Payload, PortSpec, Stage, StageError,
};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// Where the files go; empty: the run's results folder.
    out: PathBuf,
}

struct Eval {
    results: RunResults,
}

impl Stage for Eval {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[
        PortSpec::new("estimate", MsgKind::Estimate),
        PortSpec::new("gps_only", MsgKind::Estimate),
        PortSpec::new("truth", MsgKind::GroundTruth),
        PortSpec::new("scan_done", MsgKind::Estimate),
        PortSpec::new("fix", MsgKind::TowerFix),
    ];
    const OUTPUTS: &'static [PortSpec] = &[];

    fn new(params: Params) -> Result<Self, StageError> {
        let out = if params.out.as_os_str().is_empty() {
            results_dir().unwrap_or_else(|| PathBuf::from("."))
        } else {
            params.out
        };
        Ok(Self {
            results: RunResults::new(out, stage_names()),
        })
    }

    fn warn_when_silent(&self, port: usize) -> bool {
        // Lockstep markers and tower fixes may rightly be absent (no icp stage).
        port < 3
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let h = input.header;
        let r = &mut self.results;
        match (input.port, input.payload) {
            (0, Payload::Estimate(e)) => r.estimate(Trajectory::Fused, h, e),
            (1, Payload::Estimate(e)) => r.estimate(Trajectory::GpsOnly, h, e),
            (2, Payload::GroundTruth(g)) => r.truth(h, g),
            (3, Payload::Estimate(_)) => r.scan_done(h),
            (4, Payload::TowerFix(f)) => r.fix(h, f),
            _ => return Err(StageError::BadInput("unexpected message kind".into())),
        }
        .map_err(|e| StageError::BadInput(format!("writing into {}: {e}", r.out().display())))
    }

    fn stop(&mut self) {
        if let Err(e) = self.results.write() {
            tracing::error!(
                "cannot write results into {}: {e}",
                self.results.out().display()
            );
        }
    }
}

fn main() -> ExitCode {
    run_main::<Eval>("eval")
}
