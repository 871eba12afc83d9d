//! Consumes clouds. With `seq_log` set it appends one line per cloud
//! (`seq points latency_us`), so tests can check exactly what arrived.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::process::ExitCode;

use pylonloc_common::clock::monotonic_ns;
use pylonloc_common::msg::MsgKind;
use pylonloc_common::runtime::{run_main, Input, Outputs, PortSpec, Stage, StageError};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    seq_log: String,
}

struct Sink {
    log: Option<BufWriter<File>>,
}

impl Stage for Sink {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("in", MsgKind::Cloud)];
    const OUTPUTS: &'static [PortSpec] = &[];

    fn new(params: Params) -> Result<Self, StageError> {
        let log = match params.seq_log.as_str() {
            "" => None,
            path => Some(BufWriter::new(
                File::options().create(true).append(true).open(path)?,
            )),
        };
        Ok(Self { log })
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let points = input
            .payload
            .as_cloud()
            .ok_or_else(|| StageError::BadInput("expected a cloud".into()))?;
        if let Some(log) = self.log.as_mut() {
            let latency_us = input
                .header
                .trace
                .origin_ns()
                .map_or(0.0, |t| monotonic_ns().saturating_sub(t) as f64 / 1e3);
            writeln!(log, "{} {} {latency_us:.3}", input.header.seq, points.len())?;
            // A killed sink must not lose what it already logged.
            log.flush()?;
        }
        Ok(())
    }
}

fn main() -> ExitCode {
    run_main::<Sink>("sink")
}
