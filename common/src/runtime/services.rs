//! Opening iceoryx2 services for topics. Each topic is a publish-subscribe service
//! plus an event service of the same name, so that receivers can sleep in a WaitSet
//! until the publisher notifies.

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use super::RuntimeError;
use crate::msg::{
    Candidates, Estimate, GroundTruth, Header, LidarReturn, MsgKind, Odometry, PointXYZI,
    StageStats, TowerFix,
};
use crate::topic::Qos;

pub(crate) type Ipc = ipc::Service;

/// Service name of a stage's statistics topic.
pub fn stats_topic_name(namespace: &str, stage: &str) -> String {
    if namespace.is_empty() {
        format!("pylonloc/stats/{stage}")
    } else {
        format!("{namespace}/pylonloc/stats/{stage}")
    }
}

pub(crate) fn service_name(name: &str) -> Result<ServiceName, RuntimeError> {
    name.try_into()
        .map_err(|e| RuntimeError::ipc(format!("service name `{name}`"), e))
}

macro_rules! pubsub_factory {
    ($node:expr, $name:expr, $qos:expr, $payload:ty) => {
        pubsub_factory!($node, $name, $qos, $payload, open_or_create)
    };
    ($node:expr, $name:expr, $qos:expr, $payload:ty, $how:ident) => {{
        let qos: &Qos = $qos;
        $node
            .service_builder(&service_name($name)?)
            .publish_subscribe::<$payload>()
            .user_header::<Header>()
            .max_publishers(qos.max_publishers)
            .max_subscribers(qos.max_subscribers)
            .subscriber_max_buffer_size(qos.subscriber_buffer)
            .subscriber_max_borrowed_samples(qos.subscriber_borrowed)
            .history_size(qos.history)
            .enable_safe_overflow(true)
            .$how()
            .map_err(|e| RuntimeError::ipc(format!("open topic `{}`", $name), e))?
    }};
}
pub(crate) use pubsub_factory;

/// The port factories of every kind of topic, held by the launcher so that services
/// outlive the stages that use them.
pub enum TopicFactory {
    Cloud(publish_subscribe::PortFactory<Ipc, [PointXYZI], Header>),
    Returns(publish_subscribe::PortFactory<Ipc, [LidarReturn], Header>),
    Odometry(publish_subscribe::PortFactory<Ipc, Odometry, Header>),
    Candidates(publish_subscribe::PortFactory<Ipc, Candidates, Header>),
    TowerFix(publish_subscribe::PortFactory<Ipc, TowerFix, Header>),
    Estimate(publish_subscribe::PortFactory<Ipc, Estimate, Header>),
    GroundTruth(publish_subscribe::PortFactory<Ipc, GroundTruth, Header>),
    StageStats(publish_subscribe::PortFactory<Ipc, StageStats, Header>),
}

impl TopicFactory {
    /// Publishers and subscribers connected to the topic now.
    pub fn connections(&self) -> (usize, usize) {
        use iceoryx2::service::port_factory::PortFactory as _;
        macro_rules! count {
            ($f:expr) => {{
                let d = $f.dynamic_config();
                (d.number_of_publishers(), d.number_of_subscribers())
            }};
        }
        match self {
            TopicFactory::Cloud(f) => count!(f),
            TopicFactory::Returns(f) => count!(f),
            TopicFactory::Odometry(f) => count!(f),
            TopicFactory::Candidates(f) => count!(f),
            TopicFactory::TowerFix(f) => count!(f),
            TopicFactory::Estimate(f) => count!(f),
            TopicFactory::GroundTruth(f) => count!(f),
            TopicFactory::StageStats(f) => count!(f),
        }
    }
}

/// Creates (or opens) a topic's publish-subscribe and event services.
pub fn create_topic(
    node: &Node<Ipc>,
    name: &str,
    kind: MsgKind,
    qos: &Qos,
) -> Result<(TopicFactory, event::PortFactory<Ipc>), RuntimeError> {
    let factory = match kind {
        MsgKind::Cloud => TopicFactory::Cloud(pubsub_factory!(node, name, qos, [PointXYZI])),
        MsgKind::Returns => TopicFactory::Returns(pubsub_factory!(node, name, qos, [LidarReturn])),
        MsgKind::Odometry => TopicFactory::Odometry(pubsub_factory!(node, name, qos, Odometry)),
        MsgKind::Candidates => {
            TopicFactory::Candidates(pubsub_factory!(node, name, qos, Candidates))
        }
        MsgKind::TowerFix => TopicFactory::TowerFix(pubsub_factory!(node, name, qos, TowerFix)),
        MsgKind::Estimate => TopicFactory::Estimate(pubsub_factory!(node, name, qos, Estimate)),
        MsgKind::GroundTruth => {
            TopicFactory::GroundTruth(pubsub_factory!(node, name, qos, GroundTruth))
        }
        MsgKind::StageStats => {
            TopicFactory::StageStats(pubsub_factory!(node, name, qos, StageStats))
        }
    };
    Ok((factory, open_event(node, name)?))
}

pub fn open_event(node: &Node<Ipc>, name: &str) -> Result<event::PortFactory<Ipc>, RuntimeError> {
    node.service_builder(&service_name(name)?)
        .event()
        .open_or_create()
        .map_err(|e| RuntimeError::ipc(format!("open event service `{name}`"), e))
}

pub(crate) fn listener(
    events: &event::PortFactory<Ipc>,
    name: &str,
) -> Result<Listener<Ipc>, RuntimeError> {
    events
        .listener_builder()
        .create()
        .map_err(|e| RuntimeError::ipc(format!("listener on `{name}`"), e))
}

pub(crate) fn notifier(
    events: &event::PortFactory<Ipc>,
    name: &str,
) -> Result<Notifier<Ipc>, RuntimeError> {
    events
        .notifier_builder()
        .create()
        .map_err(|e| RuntimeError::ipc(format!("notifier on `{name}`"), e))
}
