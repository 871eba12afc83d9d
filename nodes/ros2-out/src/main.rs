//! The ros2 stage: the fused estimate, live on ROS 2 as nav_msgs/Odometry for the
//! flight controller's loop (the MRS estimation manager takes it as a correction),
//! through a native DDS node (ros2-client): no ROS installation needed.
//!
//! Publishing never blocks the pipeline: the writer is reliable (so reliable and
//! best-effort subscribers both match) with a keep-last history, and a full send
//! window drops the message, counted, instead of waiting.

use std::process::ExitCode;

use pylonloc_common::msg::MsgKind;
use pylonloc_common::ros::convert;
use pylonloc_common::ros::msgs::Header;
use pylonloc_common::runtime::{run_main, Input, Outputs, Payload, PortSpec, Stage, StageError};
use ros2_client::{
    qos::{Durability, History, Reliability, WhenFull},
    Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, Publisher, QosProfile,
};

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// Absolute ROS 2 topic name.
    topic: String,
    /// Frame of the pose (`header.frame_id`).
    frame_id: String,
    /// Frame of the body (`child_frame_id`); empty: the estimate's own (fuse's
    /// `child_frame_id`).
    child_frame_id: String,
    /// Name and namespace of the ROS 2 node.
    node: String,
    namespace: String,
    /// DDS domain (ROS_DOMAIN_ID); -1 takes ROS_DOMAIN_ID from the environment, else 0.
    domain_id: i32,
    /// Messages kept for late retransmission to reliable subscribers.
    depth: usize,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            topic: "/uav1/pylonloc/odom".into(),
            frame_id: "uav1/pylonloc_origin".into(),
            child_frame_id: String::new(),
            node: "pylonloc".into(),
            namespace: "/uav1".into(),
            domain_id: -1,
            depth: 10,
        }
    }
}

/// An encoded CDR message (`ros::msgs`, the encoder the MCAP recorder uses too),
/// handed to the DDS writer as it is. The writer adds its own encapsulation
/// header, so the message's is skipped; a tuple of bytes is written by the CDR
/// serializer byte for byte, with no length and no padding.
struct Cdr(Vec<u8>);

/// The 4-byte CDR encapsulation header that `encode` writes first.
const ENCAPSULATION: usize = 4;

impl serde::Serialize for Cdr {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let body = &self.0[ENCAPSULATION..];
        let mut t = s.serialize_tuple(body.len())?;
        for b in body {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

struct Ros2 {
    frame_id: String,
    child_frame_id: String,
    publisher: Publisher<Cdr>,
    dropped: u64,
    // Kept alive: dropping the node or context would end the DDS participant.
    _node: ros2_client::Node,
    _context: Context,
}

fn invalid(key: &'static str, e: impl std::fmt::Display) -> StageError {
    StageError::InvalidParam {
        key,
        reason: e.to_string(),
    }
}

impl Stage for Ros2 {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("estimate", MsgKind::Estimate)];
    const OUTPUTS: &'static [PortSpec] = &[];

    fn new(p: Params) -> Result<Self, StageError> {
        let domain_id = match p.domain_id {
            -1 => match std::env::var("ROS_DOMAIN_ID") {
                Ok(v) => v
                    .parse::<u16>()
                    .map_err(|e| invalid("domain_id", format!("ROS_DOMAIN_ID={v}: {e}")))?,
                Err(_) => 0,
            },
            d => u16::try_from(d).ok().filter(|d| *d <= 232).ok_or_else(|| {
                invalid("domain_id", format!("{d} is not a DDS domain (0..=232)"))
            })?,
        };
        if p.depth == 0 {
            return Err(invalid("depth", "must be at least 1"));
        }
        let (namespace, base) = p
            .topic
            .rsplit_once('/')
            .filter(|(_, base)| !base.is_empty() && p.topic.starts_with('/'))
            .ok_or_else(|| {
                invalid(
                    "topic",
                    format!("`{}` is not an absolute topic name", p.topic),
                )
            })?;
        let topic_name = Name::new(if namespace.is_empty() { "/" } else { namespace }, base)
            .map_err(|e| invalid("topic", format!("`{}`: {e:?}", p.topic)))?;
        let node_name = NodeName::new(&p.namespace, &p.node)
            .map_err(|e| invalid("node", format!("`{}` in `{}`: {e:?}", p.node, p.namespace)))?;
        let context = Context::with_options(ContextOptions::new().domain_id(domain_id))
            .map_err(|e| invalid("domain_id", format!("DDS participant: {e:?}")))?;
        let mut node = context
            .new_node(node_name, NodeOptions::new())
            .map_err(|e| invalid("node", format!("{e:?}")))?;
        let qos = QosProfile::publisher_default()
            .reliability(Reliability::Reliable {
                when_full: WhenFull::Fail,
            })
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: p.depth });
        let topic = node
            .create_topic(
                &topic_name,
                MessageTypeName::new("nav_msgs", "Odometry"),
                &qos,
            )
            .map_err(|e| invalid("topic", format!("{e:?}")))?;
        let publisher = node
            .create_publisher::<Cdr>(&topic, None)
            .map_err(|e| invalid("topic", format!("{e:?}")))?;
        // The spinner answers ROS graph queries (`ros2 node list`, `ros2 topic info`).
        let spinner = node
            .spinner()
            .map_err(|e| invalid("node", format!("{e:?}")))?;
        std::thread::Builder::new()
            .name("ros2-spin".into())
            .spawn(move || {
                let _ = futures::executor::block_on(spinner.spin());
            })
            .map_err(|e| invalid("node", e))?;
        tracing::info!(
            "publishing nav_msgs/Odometry on {} (DDS domain {domain_id})",
            p.topic
        );
        Ok(Self {
            frame_id: p.frame_id,
            child_frame_id: p.child_frame_id,
            publisher,
            dropped: 0,
            _node: node,
            _context: context,
        })
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let Payload::Estimate(e) = input.payload else {
            return Err(StageError::BadInput(format!(
                "{} is not an estimate",
                input.payload.kind()
            )));
        };
        let header = Header {
            stamp_ns: input.header.stamp_ns,
            frame_id: self.frame_id.clone(),
        };
        let mut odom = convert::estimate(e, header);
        if !self.child_frame_id.is_empty() {
            odom.child_frame_id.clone_from(&self.child_frame_id);
        }
        if let Err(err) = self.publisher.publish(Cdr(odom.encode())) {
            self.dropped += 1;
            return Err(StageError::Send {
                port: "ros2",
                reason: format!("{err} ({} dropped so far)", self.dropped),
            });
        }
        Ok(())
    }

    fn stop(&mut self) {
        tracing::info!("ros2: {} estimates dropped", self.dropped);
    }
}

fn main() -> ExitCode {
    run_main::<Ros2>("ros2")
}
