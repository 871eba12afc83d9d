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

use pylonloc_common::clock::monotonic_ns;
use pylonloc_common::invalid;
use pylonloc_common::msg::MsgKind;
use pylonloc_common::remote::inbox::{self, Inbox};
use pylonloc_common::remote::outlet::{Outlet, Urgency};
use pylonloc_common::remote::session::LinkParams;
use pylonloc_common::remote::wire::{self, WireHeader, WireType};
use pylonloc_common::runtime::{run_main, Input, Outputs, Payload, PortSpec, Stage, StageError};
use pylonloc_common::thin::{ThinParams, Thinner};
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
    params: Params,
    /// One per input port, declared at start; None in check mode.
    outgoing: Vec<Option<Outlet>>,
    inbox: Option<Inbox>,
    thinner: Thinner,
    bytes: Vec<u8>,
    warned_drop: bool,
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

    fn new(params: Params) -> Result<Self, StageError> {
        params.check()?;
        let mut bridge = Self {
            outgoing: Vec::new(),
            inbox: None,
            thinner: Thinner::new(params.cloud),
            bytes: Vec::new(),
            warned_drop: false,
            _session: None,
            params,
        };
        if std::env::var_os(pylonloc_common::runtime::ENV_CHECK).is_some() {
            return Ok(bridge);
        }
        let p = &bridge.params;
        let session = p.link.open().map_err(|e| invalid("link", e))?;
        let key = |topic: &str| wire::key(&p.prefix, &p.uav, topic);
        for spec in Self::INPUTS {
            let urgency = match spec.name {
                "estimate" | "fix" => Urgency::Control,
                "gps_only" => Urgency::Data,
                _ => Urgency::Bulk,
            };
            let outlet = Outlet::declare(&session, key(spec.name), wire_type(spec.kind), urgency)
                .map_err(|e| invalid("link", e))?;
            bridge.outgoing.push(Some(outlet));
        }
        pylonloc_common::remote::status::serve_status(&session, &key("status"), p.status_hz)
            .map_err(|e| invalid("link", e))?;
        bridge.inbox =
            Some(Inbox::open(&session, &p.prefix, &p.receive).map_err(|e| invalid("receive", e))?);
        tracing::info!(
            "bridge: {} as `{}` under {}/{} (listen {:?}, connect {:?})",
            p.link.mode,
            p.uav,
            p.prefix,
            p.uav,
            p.link.listen,
            p.link.connect
        );
        bridge._session = Some(session);
        Ok(bridge)
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let h = input.header;
        let payload = match input.payload {
            Payload::Estimate(e) => {
                Some(wire::estimate_payload(e, h.stamp_ns, h.frame_id.as_str()))
            }
            Payload::TowerFix(f) => wire::fix_payload(f, h.stamp_ns, &self.params.world_frame),
            Payload::Cloud(points) => self.thinner.thin(h.stamp_ns, points).then(|| {
                wire::cloud_payload(
                    &self.thinner.points,
                    h.stamp_ns,
                    h.frame_id.as_str(),
                    &mut self.bytes,
                )
            }),
            other => {
                return Err(StageError::BadInput(format!(
                    "{} is not bridged",
                    other.kind()
                )));
            }
        };
        let (Some(payload), Some(Some(out))) = (payload, self.outgoing.get_mut(input.port)) else {
            return Ok(());
        };
        if let Err(e) = out.put(payload, &WireHeader::of(h, monotonic_ns())) {
            if !std::mem::replace(&mut self.warned_drop, true) {
                tracing::warn!("bridge: the link refused a message ({e}); counted from now on");
            }
        }
        Ok(())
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
        for (spec, out) in Self::INPUTS.iter().zip(&self.outgoing) {
            if let Some(o) = out
                .as_ref()
                .filter(|o| o.sent.messages + o.sent.dropped > 0)
            {
                tracing::info!(
                    "bridge: {} sent {} ({:.1} kB), dropped {}",
                    spec.name,
                    o.sent.messages,
                    o.sent.bytes as f64 / 1e3,
                    o.sent.dropped
                );
            }
        }
        if let Some(inbox) = &self.inbox {
            inbox.log_counts();
        }
    }
}

/// How an input port's messages travel.
fn wire_type(kind: MsgKind) -> WireType {
    match kind {
        MsgKind::TowerFix => WireType::TowerFix,
        MsgKind::Cloud => WireType::Cloud,
        _ => WireType::Odometry,
    }
}

fn main() -> ExitCode {
    run_main::<Bridge>("bridge")
}
