//! The bridge stage: chosen topics off the UAV over zenoh, for the ground station
//! and the other UAVs of a team, and their topics in. What leaves is what the
//! launch file connects: the estimate, the GPS-only baseline, valid tower fixes and
//! the scan (voxel-downsampled and rate-limited), each under
//! `<prefix>/<uav>/<port>` in the wire format of `remote::wire` (ROS 2 CDR with a
//! versioned attachment, docs/wire.md), and the launcher's status report under
//! `<prefix>/<uav>/status`, put at `status_hz` and answered to queries
//! (`pylonloc status --remote`). What comes in (`receive`) is published on the
//! stage's outputs like any other topic.
//!
//! A slow or lost link never holds the pipeline: every put is best-effort with
//! zenoh's drop congestion control (a full transmission queue drops the message,
//! counted), nothing is queued in the bridge, and zenoh reconnects by itself.
//! Received samples reach the stage loop through a socket pair whose full buffer
//! drops them too.

use std::collections::BTreeMap;
use std::process::ExitCode;

use pylonloc_common::invalid;
use pylonloc_common::msg::MsgKind;
use pylonloc_common::remote::inbox::{self, Inbox};
use pylonloc_common::remote::session::LinkParams;
use pylonloc_common::remote::uplink::Uplink;
use pylonloc_common::remote::wire;
use pylonloc_common::runtime::{run_main, Input, Outputs, PortSpec, Stage, StageError};
use pylonloc_common::thin::ThinParams;
use zenoh::Session;

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// This UAV's name on the link (the key's second part).
    uav: String,
    /// First part of every key.
    prefix: String,
    /// Frame of the tower fixes' poses.
    world_frame: String,
    link: LinkParams,
    /// Status reports put per second (0: only on query).
    status_hz: f64,
    /// What the `scan` input sends: a coarse voxel grid at a low rate, which is
    /// what a person watching needs and what a radio link carries.
    cloud: ThinParams,
    /// Topics of other pipelines to publish here: output port -> `<uav>/<topic>`
    /// (e.g. `remote_estimate = "uav2/estimate"`).
    receive: BTreeMap<String, String>,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            uav: "uav1".into(),
            prefix: "pylonloc".into(),
            world_frame: "uav1/pylonloc_origin".into(),
            link: LinkParams::default(),
            status_hz: 1.0,
            cloud: ThinParams::default(),
            receive: BTreeMap::new(),
        }
    }
}

struct Bridge {
    uplink: Uplink,
    /// None in check mode.
    inbox: Option<Inbox>,
    // Kept alive: the publishers, subscribers and queryable live as long as it.
    _session: Option<Session>,
}

fn invalid(key: &'static str, e: impl std::fmt::Display) -> StageError {
    StageError::InvalidParam {
        key,
        reason: e.to_string(),
    }
}

impl Params {
    fn check(&self) -> Result<(), StageError> {
        wire::check_name("uav", &self.uav, false)?;
        wire::check_name("prefix", &self.prefix, true)?;
        self.link.config().map_err(|e| invalid("link", e))?;
        invalid::within("status_hz", self.status_hz, 0.0..=100.0)?;
        self.cloud.validate().map_err(|e| e.under("cloud"))?;
        for (port, remote) in &self.receive {
            inbox::check_remote(port, remote).map_err(|e| e.under("receive"))?;
        }
        Ok(())
    }
}

impl Stage for Bridge {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[
        PortSpec::new("estimate", MsgKind::Estimate),
        PortSpec::new("gps_only", MsgKind::Estimate),
        PortSpec::new("fix", MsgKind::TowerFix),
        PortSpec::new("scan", MsgKind::Cloud),
    ];
    const OUTPUTS: &'static [PortSpec] = &[
        PortSpec::new("remote_estimate", MsgKind::Estimate),
        PortSpec::new("remote_gps_only", MsgKind::Estimate),
    ];

    fn new(p: Params) -> Result<Self, StageError> {
        p.check()?;
        if std::env::var_os(pylonloc_common::runtime::ENV_CHECK).is_some() {
            return Ok(Self {
                uplink: Uplink::unconnected(&p.world_frame, p.cloud),
                inbox: None,
                _session: None,
            });
        }
        let session = p.link.open().map_err(|e| invalid("link", e))?;
        let uplink = Uplink::declare(
            &session,
            &p.prefix,
            &p.uav,
            Self::INPUTS,
            &p.world_frame,
            p.cloud,
        )
        .map_err(|e| invalid("link", e))?;
        let status_key = wire::key(&p.prefix, &p.uav, "status");
        pylonloc_common::remote::status::serve_status(&session, &status_key, p.status_hz)
            .map_err(|e| invalid("link", e))?;
        let inbox =
            Inbox::open(&session, &p.prefix, &p.receive).map_err(|e| invalid("receive", e))?;
        tracing::info!(
            "bridge: {} as `{}` under {}/{} (listen {:?}, connect {:?})",
            p.link.mode,
            p.uav,
            p.prefix,
            p.uav,
            p.link.listen,
            p.link.connect
        );
        Ok(Self {
            uplink,
            inbox: Some(inbox),
            _session: Some(session),
        })
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        self.uplink
            .send(input.port, input.header, input.payload)
            .map_err(StageError::BadInput)
    }

    fn device(&self) -> Option<std::os::fd::RawFd> {
        self.inbox.as_ref().map(Inbox::fd)
    }

    fn on_readable(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let Some(inbox) = &mut self.inbox else {
            return Ok(());
        };
        while let Some((port, header, estimate)) = inbox.pop() {
            *out.header_mut() = header;
            out.send(port, estimate)?;
        }
        Ok(())
    }

    fn stop(&mut self) {
        self.uplink.log_counts();
        if let Some(inbox) = &self.inbox {
            inbox.log_counts();
        }
    }
}

fn main() -> ExitCode {
    run_main::<Bridge>("bridge")
}
