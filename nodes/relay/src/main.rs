//! Forwards every cloud unchanged: a middle stage for runtime tests and benchmarks.

use std::process::ExitCode;

use pylonloc_common::msg::MsgKind;
use pylonloc_common::runtime::{run_main, Input, Outputs, PortSpec, Stage, StageError};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// A label for experiments (e.g. which build is running); logged at start.
    tag: String,
}

struct Relay;

impl Stage for Relay {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("in", MsgKind::Cloud)];
    const OUTPUTS: &'static [PortSpec] = &[PortSpec::new("out", MsgKind::Cloud)];

    fn new(params: Params) -> Result<Self, StageError> {
        if !params.tag.is_empty() {
            tracing::info!("relay tag: {}", params.tag);
        }
        Ok(Relay)
    }

    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let points = input
            .payload
            .as_cloud()
            .ok_or_else(|| StageError::BadInput("expected a cloud".into()))?;
        out.send_cloud(0, points)
    }
}

fn main() -> ExitCode {
    run_main::<Relay>("relay")
}
