//! Publishes a synthetic cloud every period: a stand-in sensor for runtime tests
//! and benchmarks, not a simulation (that is `sim`).

use std::process::ExitCode;
use std::time::Duration;

use pylonloc_common::msg::{FrameId, MsgKind, PointXYZI};
use pylonloc_common::runtime::{run_main, Outputs, PortSpec, Stage, StageError, Tick};

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// Points per cloud.
    points: usize,
    rate_hz: f64,
    frame_id: String,
    /// Every n-th cloud is made larger than a cloud topic holds (0 = never), to
    /// exercise the capacity check.
    oversize_every: u64,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            points: 262_144,
            rate_hz: 10.0,
            frame_id: "os_sensor".into(),
            oversize_every: 0,
        }
    }
}

struct SynthSource {
    params: Params,
    cloud: Vec<PointXYZI>,
}

impl Stage for SynthSource {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[];
    const OUTPUTS: &'static [PortSpec] = &[PortSpec::new("out", MsgKind::Cloud)];

    fn new(params: Params) -> Result<Self, StageError> {
        if !(params.rate_hz > 0.0 && params.rate_hz <= 1000.0) {
            let why = format!("{} is not in (0, 1000]", params.rate_hz);
            return Err(StageError::invalid_param("rate_hz", why));
        }
        let cloud = ring_pattern(0..params.points);
        Ok(Self { params, cloud })
    }

    fn period(&self) -> Option<Duration> {
        Some(Duration::from_secs_f64(1.0 / self.params.rate_hz))
    }

    fn tick(&mut self, tick: Tick, out: &mut Outputs<'_>) -> Result<(), StageError> {
        out.header_mut().frame_id = FrameId::new(&self.params.frame_id);
        let oversize =
            self.params.oversize_every > 0 && tick.seq.is_multiple_of(self.params.oversize_every);
        let len = if oversize {
            out.capacity(0) + 1
        } else {
            self.params.points
        };
        if self.cloud.len() < len {
            // Only the rare oversized cloud gets here: allocated once, then kept.
            let more = ring_pattern(self.cloud.len()..len);
            self.cloud.extend(more);
        }
        out.send_cloud(0, &self.cloud[..len])
    }
}

/// Points `range` of a 128-beam, 2048-column ring pattern, made up front: the source
/// must not be the bottleneck.
fn ring_pattern(range: std::ops::Range<usize>) -> Vec<PointXYZI> {
    range
        .map(|i| {
            let (beam, col) = ((i % 128) as f32, (i / 128) as f32);
            let azimuth = col * core::f32::consts::TAU / 2048.0;
            let elevation = (beam - 64.0).to_radians() * 0.7;
            let range = 5.0 + (i % 7) as f32;
            PointXYZI::new(
                range * elevation.cos() * azimuth.cos(),
                range * elevation.cos() * azimuth.sin(),
                range * elevation.sin(),
                beam,
            )
        })
        .collect()
}

fn main() -> ExitCode {
    run_main::<SynthSource>("synth-source")
}
