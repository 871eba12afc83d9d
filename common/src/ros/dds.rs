//! nav_msgs/Odometry on ROS 2 through a native DDS node (ros2-client over RustDDS):
//! no ROS installation, no C DDS. Publishing never waits: the writer is reliable (so
//! reliable and best-effort subscribers both match) with a keep-last history, and a
//! full send window refuses the message, for the caller to count.

use ros2_client::{
    qos::{Durability, History, Reliability, WhenFull},
    Context, ContextOptions, MessageTypeName, Name, NodeName, NodeOptions, Publisher, QosProfile,
};

use super::msgs::Odometry;
use crate::invalid::{Invalid, Rule};

/// Where and how the odometry is published.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DdsParams {
    /// Absolute ROS 2 topic name.
    pub topic: String,
    /// Name and namespace of the ROS 2 node.
    pub node: String,
    pub namespace: String,
    /// DDS domain (ROS_DOMAIN_ID); -1 takes ROS_DOMAIN_ID from the environment, else 0.
    pub domain_id: i32,
    /// Messages kept for late retransmission to reliable subscribers.
    pub depth: usize,
}

impl Default for DdsParams {
    fn default() -> Self {
        Self {
            topic: "/uav1/pylonloc/odom".into(),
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

pub struct OdometryPublisher {
    publisher: Publisher<Cdr>,
    /// The DDS domain joined.
    pub domain_id: u16,
    // Kept alive: dropping the node or context would end the DDS participant.
    _node: ros2_client::Node,
    _context: Context,
}

impl OdometryPublisher {
    /// Joins the DDS domain as node `p.node` and offers `p.topic`; the node answers
    /// ROS graph queries (`ros2 node list`, `ros2 topic info`) on a thread of its own.
    pub fn open(p: &DdsParams) -> Result<Self, Invalid> {
        let domain_id = match p.domain_id {
            -1 => match std::env::var("ROS_DOMAIN_ID") {
                Ok(v) => v.parse::<u16>().map_err(|e| {
                    Invalid::other("domain_id", -1, format!("ROS_DOMAIN_ID={v}: {e}"))
                })?,
                Err(_) => 0,
            },
            d => u16::try_from(d)
                .ok()
                .filter(|d| *d <= 232)
                .ok_or_else(|| Invalid::new("domain_id", d, Rule::Within("0..=232".into())))?,
        };
        crate::invalid::at_least("depth", p.depth, 1)?;
        let (namespace, base) = p
            .topic
            .rsplit_once('/')
            .filter(|(_, base)| !base.is_empty() && p.topic.starts_with('/'))
            .ok_or_else(|| Invalid::other("topic", &p.topic, "is not an absolute topic name"))?;
        let topic_name = Name::new(if namespace.is_empty() { "/" } else { namespace }, base)
            .map_err(|e| Invalid::other("topic", &p.topic, format!("{e:?}")))?;
        let node_name = NodeName::new(&p.namespace, &p.node)
            .map_err(|e| Invalid::other("node", &p.node, format!("in `{}`: {e:?}", p.namespace)))?;
        let context =
            Context::with_options(ContextOptions::new().domain_id(domain_id)).map_err(|e| {
                Invalid::other("domain_id", domain_id, format!("DDS participant: {e:?}"))
            })?;
        let mut node = context
            .new_node(node_name, NodeOptions::new())
            .map_err(|e| Invalid::other("node", &p.node, format!("{e:?}")))?;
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
            .map_err(|e| Invalid::other("topic", &p.topic, format!("{e:?}")))?;
        let publisher = node
            .create_publisher::<Cdr>(&topic, None)
            .map_err(|e| Invalid::other("topic", &p.topic, format!("{e:?}")))?;
        let spinner = node
            .spinner()
            .map_err(|e| Invalid::other("node", &p.node, format!("{e:?}")))?;
        std::thread::Builder::new()
            .name("ros2-spin".into())
            .spawn(move || {
                let _ = futures::executor::block_on(spinner.spin());
            })
            .map_err(|e| Invalid::other("node", &p.node, e))?;
        Ok(Self {
            publisher,
            domain_id,
            _node: node,
            _context: context,
        })
    }

    /// Offers `odom` to the subscribers; an error when the send window is full.
    pub fn publish(&self, odom: &Odometry) -> Result<(), String> {
        self.publisher
            .publish(Cdr(odom.encode()))
            .map_err(|e| e.to_string())
    }
}
