//! What the bridge stage is told in launch.toml, and the link it opens from it:
//! the uplink of its input topics, the status report served, and the inbox of
//! other pipelines' topics.

use std::collections::BTreeMap;

use zenoh::Session;

use super::inbox::{self, Inbox};
use super::session::LinkParams;
use super::uplink::Uplink;
use super::wire;
use crate::invalid::{self, Invalid};
use crate::runtime::{Outputs, PortSpec, StageError};
use crate::thin::ThinParams;

#[derive(Debug, Clone, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BridgeParams {
    /// This UAV's name on the link (the key's second part).
    pub uav: String,
    /// First part of every key.
    pub prefix: String,
    /// Frame of the tower fixes' poses.
    pub world_frame: String,
    pub link: LinkParams,
    /// Status reports put per second (0: only on query).
    pub status_hz: f64,
    /// What the `scan` input sends: a coarse voxel grid at a low rate, which is
    /// what a person watching needs and what a radio link carries.
    pub cloud: ThinParams,
    /// Topics of other pipelines to publish here: output port -> `<uav>/<topic>`
    /// (e.g. `remote_estimate = "uav2/estimate"`).
    pub receive: BTreeMap<String, String>,
}

impl Default for BridgeParams {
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

/// The bridge's side of the link.
pub struct BridgeLink {
    pub uplink: Uplink,
    /// `None` unconnected (check mode).
    pub inbox: Option<Inbox>,
    // Kept alive: the publishers, subscribers and queryable live as long as it.
    _session: Option<Session>,
}

impl BridgeParams {
    /// Every refusal a key can earn without opening the link.
    pub fn check(&self) -> Result<(), Invalid> {
        wire::check_name("uav", &self.uav, false)?;
        wire::check_name("prefix", &self.prefix, true)?;
        self.link
            .config()
            .map_err(|e| Invalid::other("link", "", e))?;
        invalid::within("status_hz", self.status_hz, 0.0..=100.0)?;
        self.cloud.validate().map_err(|e| e.under("cloud"))?;
        for (port, remote) in &self.receive {
            inbox::check_remote(port, remote).map_err(|e| e.under("receive"))?;
        }
        Ok(())
    }

    /// Checked, and nothing opened: what `pylonloc launch --check` builds.
    pub fn unconnected(&self) -> Result<BridgeLink, Invalid> {
        self.check()?;
        Ok(BridgeLink {
            uplink: Uplink::unconnected(&self.world_frame, self.cloud),
            inbox: None,
            _session: None,
        })
    }

    /// Opens the zenoh session, an outlet for each of `topics` (the stage's
    /// inputs), the status report and the inbox.
    pub fn open(&self, topics: &[PortSpec]) -> Result<BridgeLink, Invalid> {
        self.check()?;
        let session = self
            .link
            .open()
            .map_err(|e| Invalid::other("link", "", e))?;
        let uplink = Uplink::declare(
            &session,
            &self.prefix,
            &self.uav,
            topics,
            &self.world_frame,
            self.cloud,
        )
        .map_err(|e| Invalid::other("link", "", e))?;
        let status_key = wire::key(&self.prefix, &self.uav, "status");
        super::status::serve_status(&session, &status_key, self.status_hz)
            .map_err(|e| Invalid::other("link", "", e))?;
        let inbox = Inbox::open(&session, &self.prefix, &self.receive)
            .map_err(|e| Invalid::other("receive", "", e))?;
        tracing::info!(
            "bridge: {} as `{}` under {}/{} (listen {:?}, connect {:?})",
            self.link.mode,
            self.uav,
            self.prefix,
            self.uav,
            self.link.listen,
            self.link.connect
        );
        Ok(BridgeLink {
            uplink,
            inbox: Some(inbox),
            _session: Some(session),
        })
    }
}

impl BridgeLink {
    /// Readable when another pipeline's topic came in.
    pub fn fd(&self) -> Option<std::os::fd::RawFd> {
        self.inbox.as_ref().map(Inbox::fd)
    }

    /// What came in, published on the stage's outputs with its own headers.
    pub fn deliver(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let Some(inbox) = &mut self.inbox else {
            return Ok(());
        };
        while let Some((port, header, estimate)) = inbox.pop() {
            *out.header_mut() = header;
            out.send(port, estimate)?;
        }
        Ok(())
    }

    pub fn log_counts(&self) {
        self.uplink.log_counts();
        if let Some(inbox) = &self.inbox {
            inbox.log_counts();
        }
    }
}
