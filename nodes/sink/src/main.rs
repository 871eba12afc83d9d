//! Consumes clouds. With `seq_log` set it appends one line per cloud
//! (`seq points latency_us stamp_ns x y z yaw sweep_ns`: the header's pose and
//! its layout's sweep time), so tests can check exactly what arrived; with
//! `dump_dir` it also writes every cloud there as `<seq>.pcd` (binary, organised).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use pylonloc_common::clock::monotonic_ns;
use pylonloc_common::io::cloud::pcd::{write_xyzi, Viewpoint};
use pylonloc_common::msg::MsgKind;
use pylonloc_common::runtime::{run_main, Input, Outputs, PortSpec, Stage, StageError};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    seq_log: String,
    dump_dir: String,
}

struct Sink {
    log: Option<BufWriter<File>>,
    dump_dir: Option<PathBuf>,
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
        let dump_dir = (!params.dump_dir.is_empty()).then(|| PathBuf::from(&params.dump_dir));
        if let Some(dir) = &dump_dir {
            std::fs::create_dir_all(dir)?;
        }
        Ok(Self { log, dump_dir })
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let points = input
            .payload
            .as_cloud()
            .ok_or_else(|| StageError::BadInput("expected a cloud".into()))?;
        if let Some(dir) = &self.dump_dir {
            let width = match input.header.layout.width as usize {
                w if w > 0 && points.len().is_multiple_of(w) => w,
                _ => points.len().max(1),
            };
            // Written aside and renamed, so a reader never sees half a cloud.
            let part = dir.join(format!("{}.pcd.part", input.header.seq));
            write_xyzi(
                &part,
                points,
                width,
                Viewpoint::from_pose(&input.header.pose),
            )
            .map_err(|e| StageError::BadInput(e.to_string()))?;
            std::fs::rename(&part, part.with_extension(""))?;
        }
        if let Some(log) = self.log.as_mut() {
            let latency_us = input
                .header
                .trace
                .origin_ns()
                .map_or(0.0, |t| monotonic_ns().saturating_sub(t) as f64 / 1e3);
            let (h, p) = (&input.header, &input.header.pose);
            writeln!(
                log,
                "{} {} {latency_us:.3} {} {} {} {} {} {}",
                h.seq,
                points.len(),
                h.stamp_ns,
                p.x,
                p.y,
                p.z,
                p.yaw,
                h.layout.sweep_ns
            )?;
            // A killed sink must not lose what it already logged.
            log.flush()?;
        }
        Ok(())
    }
}

fn main() -> ExitCode {
    run_main::<Sink>("sink")
}
