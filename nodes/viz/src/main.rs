//! The viz stage: the flight live for Foxglove, Lichtblick and `pylonloc view`,
//! over the Foxglove WebSocket protocol (the Foxglove SDK's server). Whatever the
//! launch file connects is shown: the scan (thinned), the clusters and their
//! verdicts, the aligned tower model and the map's towers, the fixes, the fused
//! estimate, the GPS-only baseline and the truth (an evaluation stage only) as
//! poses and paths, the frames as transforms, and the launcher's status as logs.
//! It sends nothing back into the pipeline and never waits for a viewer.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use pylonloc_common::domain::{Domain, DEFAULT_DOMAIN};
use pylonloc_common::invalid;
use pylonloc_common::msg::MsgKind;
use pylonloc_common::perception::tower_map::TowerMap;
use pylonloc_common::runtime::{run_main, Input, Outputs, Payload, PortSpec, Stage, StageError};
use pylonloc_common::viz::server::{Viewer, VizParams};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// The tower map, for the towers and the aligned model (optional).
    map: Option<PathBuf>,
    /// Launcher status reports per second (0: none).
    status_hz: f64,
    #[serde(flatten)]
    viz: VizParams,
}

struct Viz {
    viewer: Option<Viewer>,
}

impl Stage for Viz {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[
        PortSpec::new("scan", MsgKind::Cloud),
        PortSpec::new("clusters", MsgKind::Cloud),
        PortSpec::new("candidates", MsgKind::Candidates),
        PortSpec::new("fix", MsgKind::TowerFix),
        PortSpec::new("estimate", MsgKind::Estimate),
        PortSpec::new("gps_only", MsgKind::Estimate),
        PortSpec::new("truth", MsgKind::GroundTruth),
    ];
    const OUTPUTS: &'static [PortSpec] = &[];

    fn new(params: Params) -> Result<Self, StageError> {
        params.viz.validate()?;
        invalid::within("status_hz", params.status_hz, 0.0..=10.0)?;
        let map = match &params.map {
            Some(path) => {
                Some(TowerMap::load_param(path).map_err(|e| StageError::invalid_param("map", e))?)
            }
            None => None,
        };
        if std::env::var_os(pylonloc_common::runtime::ENV_CHECK).is_some() {
            return Ok(Self { viewer: None });
        }
        let viewer =
            Viewer::start(params.viz, map).map_err(|e| StageError::invalid_param("port", e))?;
        tracing::info!("viz: Foxglove WebSocket on port {}", viewer.port());
        if params.status_hz > 0.0 {
            match Domain::from_env_or(DEFAULT_DOMAIN) {
                Ok(domain) => {
                    let feed = viewer.status_feed();
                    let period = Duration::from_secs_f64(1.0 / params.status_hz);
                    std::thread::spawn(move || feed.follow_launcher(&domain, period));
                }
                Err(e) => tracing::warn!("viz: no status ({e})"),
            }
        }
        Ok(Self {
            viewer: Some(viewer),
        })
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let Some(v) = &mut self.viewer else {
            return Ok(());
        };
        let h = input.header;
        match (Self::INPUTS[input.port].name, input.payload) {
            ("scan", Payload::Cloud(p)) => v.scan(h, p),
            ("clusters", Payload::Cloud(p)) => v.clusters(h, p),
            ("candidates", Payload::Candidates(c)) => v.candidates(h, c),
            ("fix", Payload::TowerFix(f)) => v.fix(h, f),
            ("estimate", Payload::Estimate(e)) => v.estimate(h, e),
            ("gps_only", Payload::Estimate(e)) => v.gps_only(h, e),
            ("truth", Payload::GroundTruth(t)) => v.truth(h, t),
            (port, other) => {
                return Err(StageError::BadInput(format!(
                    "{} on port {port}",
                    other.kind()
                )))
            }
        }
        Ok(())
    }

    /// An observer's inputs may rightly be silent (no tower in sight, no fix, a
    /// ground station without scans): never worth a warning.
    fn warn_when_silent(&self, _port: usize) -> bool {
        false
    }

    fn stop(&mut self) {
        if let Some(v) = &self.viewer {
            let c = v.counts;
            tracing::info!(
                "viz: scans sent {}, thinned out {}; updates {}",
                c.scans_sent,
                c.scans_thinned_out,
                c.updates_sent
            );
        }
    }
}

fn main() -> ExitCode {
    run_main::<Viz>("viz")
}
