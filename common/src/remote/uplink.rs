//! What a bridge sends off the UAV: one outlet per bridged topic under
//! `<prefix>/<uav>/<topic>`, each message in the wire format (a scan thinned
//! first, a scan without a valid fix sends nothing), a put the link refuses counted
//! and said once.

use zenoh::Session;

use super::outlet::{Outlet, Urgency};
use super::wire::{self, WireHeader, WireType};
use crate::clock::monotonic_ns;
use crate::msg::{Header, MsgKind};
use crate::runtime::{Payload, PortSpec};
use crate::thin::{ThinParams, Thinner};

pub struct Uplink {
    /// One per bridged topic, in the order given; empty when only checking.
    outlets: Vec<(&'static str, Outlet)>,
    /// Frame of the tower fixes' poses.
    world_frame: String,
    thinner: Thinner,
    bytes: Vec<u8>,
    warned_drop: bool,
}

/// How urgent a topic is: the flight depends on the estimate and the fixes, not on
/// the baseline, and least of all on the cloud a person watches.
fn urgency(topic: &str) -> Urgency {
    match topic {
        "estimate" | "fix" => Urgency::Control,
        "gps_only" => Urgency::Data,
        _ => Urgency::Bulk,
    }
}

/// How a topic's messages travel.
fn wire_type(kind: MsgKind) -> WireType {
    match kind {
        MsgKind::TowerFix => WireType::TowerFix,
        MsgKind::Cloud => WireType::Cloud,
        _ => WireType::Odometry,
    }
}

impl Uplink {
    /// Sends nothing (a stage in check mode, with no session).
    pub fn unconnected(world_frame: &str, cloud: ThinParams) -> Self {
        Self {
            outlets: Vec::new(),
            world_frame: world_frame.into(),
            thinner: Thinner::new(cloud),
            bytes: Vec::new(),
            warned_drop: false,
        }
    }

    /// An outlet on `session` for each of `topics` (the bridge's input ports).
    pub fn declare(
        session: &Session,
        prefix: &str,
        uav: &str,
        topics: &[PortSpec],
        world_frame: &str,
        cloud: ThinParams,
    ) -> Result<Self, String> {
        let mut uplink = Self::unconnected(world_frame, cloud);
        for topic in topics {
            let key = wire::key(prefix, uav, topic.name);
            let outlet = Outlet::declare(session, key, wire_type(topic.kind), urgency(topic.name))?;
            uplink.outlets.push((topic.name, outlet));
        }
        Ok(uplink)
    }

    /// Puts the message of topic `index` (as `declare` was given them).
    pub fn send(
        &mut self,
        index: usize,
        header: &Header,
        payload: Payload<'_>,
    ) -> Result<(), String> {
        let (stamp_ns, frame) = (header.stamp_ns, header.frame_id.as_str());
        // Nothing is encoded (or thinned) for a topic that has no outlet.
        let Some((_, outlet)) = self.outlets.get_mut(index) else {
            return Ok(());
        };
        let encoded = match payload {
            Payload::Estimate(e) => Some(wire::estimate_payload(e, stamp_ns, frame)),
            Payload::TowerFix(f) => wire::fix_payload(f, stamp_ns, &self.world_frame),
            Payload::Cloud(points) => self.thinner.thin(stamp_ns, points).then(|| {
                wire::cloud_payload(&self.thinner.points, stamp_ns, frame, &mut self.bytes)
            }),
            other => return Err(format!("{} is not bridged", other.kind())),
        };
        let Some(encoded) = encoded else {
            return Ok(());
        };
        if let Err(e) = outlet.put(encoded, &WireHeader::of(header, monotonic_ns())) {
            if !std::mem::replace(&mut self.warned_drop, true) {
                tracing::warn!("bridge: the link refused a message ({e}); counted from now on");
            }
        }
        Ok(())
    }

    /// What each topic that saw traffic sent and dropped, in the log.
    pub fn log_counts(&self) {
        for (topic, o) in &self.outlets {
            if o.sent.messages + o.sent.dropped > 0 {
                tracing::info!(
                    "bridge: {topic} sent {} ({:.1} kB), dropped {}",
                    o.sent.messages,
                    o.sent.bytes as f64 / 1e3,
                    o.sent.dropped
                );
            }
        }
    }
}
