//! Typed publishers and subscribers behind one enum per direction, so that the
//! runtime can hold a stage's ports of mixed kinds in one list.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

use super::services::{pubsub_factory, service_name, Ipc};
use super::stage::Payload;
use super::RuntimeError;
use crate::msg::{
    Candidates, Estimate, GroundTruth, Header, LidarReturn, MsgKind, Odometry, PointXYZI,
    StageStats, TowerFix,
};
use crate::topic::Qos;

/// Why a port could not pass a message on.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    /// iceoryx2 refused a loan, a send or a receive (its error, as it names it).
    #[error("iceoryx2 {step}: {reason}")]
    Ipc { step: &'static str, reason: String },
    #[error("a {got} message on a port of {port}")]
    WrongKind { port: MsgKind, got: MsgKind },
}

impl PortError {
    fn ipc(step: &'static str, e: impl core::fmt::Debug) -> Self {
        PortError::Ipc {
            step,
            reason: format!("{e:?}"),
        }
    }
}

pub(crate) enum InPort {
    Cloud(Subscriber<Ipc, [PointXYZI], Header>),
    Returns(Subscriber<Ipc, [LidarReturn], Header>),
    Odometry(Subscriber<Ipc, Odometry, Header>),
    Candidates(Subscriber<Ipc, Candidates, Header>),
    TowerFix(Subscriber<Ipc, TowerFix, Header>),
    Estimate(Subscriber<Ipc, Estimate, Header>),
    GroundTruth(Subscriber<Ipc, GroundTruth, Header>),
    StageStats(Subscriber<Ipc, StageStats, Header>),
}

pub(crate) enum OutPort {
    Cloud(Publisher<Ipc, [PointXYZI], Header>),
    Returns(Publisher<Ipc, [LidarReturn], Header>),
    Odometry(Publisher<Ipc, Odometry, Header>),
    Candidates(Publisher<Ipc, Candidates, Header>),
    TowerFix(Publisher<Ipc, TowerFix, Header>),
    Estimate(Publisher<Ipc, Estimate, Header>),
    GroundTruth(Publisher<Ipc, GroundTruth, Header>),
    StageStats(Publisher<Ipc, StageStats, Header>),
}

macro_rules! subscriber {
    ($node:expr, $name:expr, $payload:ty, $kind:expr, $how:ident) => {{
        let factory = pubsub_factory!($node, $name, &Qos::for_kind($kind), $payload, $how);
        factory
            .subscriber_builder()
            .create()
            .map_err(|e| RuntimeError::ipc(format!("subscriber on `{}`", $name), e))?
    }};
}

macro_rules! publisher {
    ($node:expr, $name:expr, $payload:ty, $kind:expr) => {{
        let factory = pubsub_factory!($node, $name, &Qos::for_kind($kind), $payload);
        factory
            .publisher_builder()
            .max_loaned_samples(Qos::for_kind($kind).publisher_loaned)
            .create()
            .map_err(|e| RuntimeError::ipc(format!("publisher on `{}`", $name), e))?
    }};
}

impl InPort {
    pub(crate) fn open(node: &Node<Ipc>, name: &str, kind: MsgKind) -> Result<Self, RuntimeError> {
        Self::connect(node, name, kind, false)
    }

    /// With `existing_only`, fails instead of creating a service nobody publishes on.
    pub(crate) fn connect(
        node: &Node<Ipc>,
        name: &str,
        kind: MsgKind,
        existing_only: bool,
    ) -> Result<Self, RuntimeError> {
        let _ = service_name(name)?;
        macro_rules! by_kind {
            ($how:ident) => {
                match kind {
                    MsgKind::Cloud => {
                        InPort::Cloud(subscriber!(node, name, [PointXYZI], kind, $how))
                    }
                    MsgKind::Returns => {
                        InPort::Returns(subscriber!(node, name, [LidarReturn], kind, $how))
                    }
                    MsgKind::Odometry => {
                        InPort::Odometry(subscriber!(node, name, Odometry, kind, $how))
                    }
                    MsgKind::Candidates => {
                        InPort::Candidates(subscriber!(node, name, Candidates, kind, $how))
                    }
                    MsgKind::TowerFix => {
                        InPort::TowerFix(subscriber!(node, name, TowerFix, kind, $how))
                    }
                    MsgKind::Estimate => {
                        InPort::Estimate(subscriber!(node, name, Estimate, kind, $how))
                    }
                    MsgKind::GroundTruth => {
                        InPort::GroundTruth(subscriber!(node, name, GroundTruth, kind, $how))
                    }
                    MsgKind::StageStats => {
                        InPort::StageStats(subscriber!(node, name, StageStats, kind, $how))
                    }
                }
            };
        }
        Ok(if existing_only {
            by_kind!(open)
        } else {
            by_kind!(open_or_create)
        })
    }

    /// Takes the oldest waiting message, hands it to `f` while it is borrowed from
    /// shared memory, and returns `f`'s result; `None` when the queue is empty.
    /// Whether a message is waiting (for spinning without taking it).
    pub(crate) fn has_samples(&self) -> bool {
        macro_rules! has {
            ($($variant:ident),*) => {
                match self {
                    $(InPort::$variant(s) => s.has_samples().unwrap_or(false),)*
                }
            };
        }
        has!(
            Cloud,
            Returns,
            Odometry,
            Candidates,
            TowerFix,
            Estimate,
            GroundTruth,
            StageStats
        )
    }

    pub(crate) fn receive<R>(
        &self,
        f: impl FnOnce(&Header, Payload<'_>) -> R,
    ) -> Result<Option<R>, PortError> {
        macro_rules! take {
            ($sub:expr, $variant:ident, $access:ident) => {
                match $sub.receive().map_err(|e| PortError::ipc("receive", e))? {
                    Some(sample) => {
                        Some(f(sample.user_header(), Payload::$variant(sample.$access())))
                    }
                    None => None,
                }
            };
        }
        Ok(match self {
            InPort::Cloud(s) => take!(s, Cloud, payload),
            InPort::Returns(s) => take!(s, Returns, payload),
            InPort::Odometry(s) => take!(s, Odometry, payload),
            InPort::Candidates(s) => take!(s, Candidates, payload),
            InPort::TowerFix(s) => take!(s, TowerFix, payload),
            InPort::Estimate(s) => take!(s, Estimate, payload),
            InPort::GroundTruth(s) => take!(s, GroundTruth, payload),
            InPort::StageStats(s) => take!(s, StageStats, payload),
        })
    }
}

fn send_slice_with<T: Copy + Default + core::fmt::Debug + ZeroCopySend + 'static>(
    publisher: &Publisher<Ipc, [T], Header>,
    header: impl FnOnce() -> Header,
    len: usize,
    fill: impl FnOnce(&mut [T]),
) -> Result<(), PortError> {
    let sample = publisher
        .loan_slice_uninit(len)
        .map_err(|e| PortError::ipc("loan", e))?;
    let mut sample = sample.write_from_fn(|_| T::default());
    fill(sample.payload_mut());
    *sample.user_header_mut() = header();
    sample
        .send()
        .map(|_| ())
        .map_err(|e| PortError::ipc("send", e))
}

impl OutPort {
    /// `capacity`: the largest cloud (points) this publisher can send; unused by other kinds.
    pub(crate) fn open(
        node: &Node<Ipc>,
        name: &str,
        kind: MsgKind,
        capacity: usize,
    ) -> Result<Self, RuntimeError> {
        // Slices are allocated for the topic's capacity up front (Static), so the
        // hot path never resizes a segment.
        macro_rules! slice_publisher {
            ($item:ty) => {
                pubsub_factory!(node, name, &Qos::for_kind(kind), [$item])
                    .publisher_builder()
                    .initial_max_slice_len(capacity)
                    .allocation_strategy(AllocationStrategy::Static)
                    .max_loaned_samples(Qos::for_kind(kind).publisher_loaned)
                    .create()
                    .map_err(|e| RuntimeError::ipc(format!("publisher on `{name}`"), e))?
            };
        }
        Ok(match kind {
            MsgKind::Cloud => OutPort::Cloud(slice_publisher!(PointXYZI)),
            MsgKind::Returns => OutPort::Returns(slice_publisher!(LidarReturn)),
            MsgKind::Odometry => OutPort::Odometry(publisher!(node, name, Odometry, kind)),
            MsgKind::Candidates => OutPort::Candidates(publisher!(node, name, Candidates, kind)),
            MsgKind::TowerFix => OutPort::TowerFix(publisher!(node, name, TowerFix, kind)),
            MsgKind::Estimate => OutPort::Estimate(publisher!(node, name, Estimate, kind)),
            MsgKind::GroundTruth => OutPort::GroundTruth(publisher!(node, name, GroundTruth, kind)),
            MsgKind::StageStats => OutPort::StageStats(publisher!(node, name, StageStats, kind)),
        })
    }

    /// Connects subscribers that joined since the last send and hands them the
    /// history (the latest message), without waiting for the next message.
    pub(crate) fn update_connections(&self) {
        let _ = match self {
            OutPort::Cloud(p) => p.update_connections(),
            OutPort::Returns(p) => p.update_connections(),
            OutPort::Odometry(p) => p.update_connections(),
            OutPort::Candidates(p) => p.update_connections(),
            OutPort::TowerFix(p) => p.update_connections(),
            OutPort::Estimate(p) => p.update_connections(),
            OutPort::GroundTruth(p) => p.update_connections(),
            OutPort::StageStats(p) => p.update_connections(),
        };
    }

    pub(crate) fn kind(&self) -> MsgKind {
        match self {
            OutPort::Cloud(_) => MsgKind::Cloud,
            OutPort::Returns(_) => MsgKind::Returns,
            OutPort::Odometry(_) => MsgKind::Odometry,
            OutPort::Candidates(_) => MsgKind::Candidates,
            OutPort::TowerFix(_) => MsgKind::TowerFix,
            OutPort::Estimate(_) => MsgKind::Estimate,
            OutPort::GroundTruth(_) => MsgKind::GroundTruth,
            OutPort::StageStats(_) => MsgKind::StageStats,
        }
    }

    /// Copies `points` straight into a loaned shared-memory sample and sends it.
    /// `header` is called last, so that its trace stamp includes the copy.
    pub(crate) fn send_cloud(
        &self,
        header: impl FnOnce() -> Header,
        points: &[PointXYZI],
    ) -> Result<(), PortError> {
        let OutPort::Cloud(publisher) = self else {
            return Err(self.wrong_kind(MsgKind::Cloud));
        };
        let sample = publisher
            .loan_slice_uninit(points.len())
            .map_err(|e| PortError::ipc("loan", e))?;
        let mut sample = sample.write_from_slice(points);
        *sample.user_header_mut() = header();
        sample
            .send()
            .map(|_| ())
            .map_err(|e| PortError::ipc("send", e))
    }

    /// Loans a zeroed sample of `len` points, lets `fill` write it in place, sends it.
    pub(crate) fn send_cloud_with(
        &self,
        header: impl FnOnce() -> Header,
        len: usize,
        fill: impl FnOnce(&mut [PointXYZI]),
    ) -> Result<(), PortError> {
        let OutPort::Cloud(publisher) = self else {
            return Err(self.wrong_kind(MsgKind::Cloud));
        };
        send_slice_with(publisher, header, len, fill)
    }

    /// As `send_cloud_with`, for a cloud's per-pixel returns.
    pub(crate) fn send_returns_with(
        &self,
        header: impl FnOnce() -> Header,
        len: usize,
        fill: impl FnOnce(&mut [LidarReturn]),
    ) -> Result<(), PortError> {
        let OutPort::Returns(publisher) = self else {
            return Err(self.wrong_kind(MsgKind::Returns));
        };
        send_slice_with(publisher, header, len, fill)
    }

    pub(crate) fn send_fixed(&self, header: &Header, value: FixedValue) -> Result<(), PortError> {
        macro_rules! send {
            ($publisher:expr, $value:expr) => {{
                let mut sample = $publisher
                    .loan_uninit()
                    .map_err(|e| PortError::ipc("loan", e))?;
                *sample.user_header_mut() = *header;
                sample
                    .write_payload($value)
                    .send()
                    .map(|_| ())
                    .map_err(|e| PortError::ipc("send", e))
            }};
        }
        match (self, value) {
            (OutPort::Odometry(p), FixedValue::Odometry(v)) => send!(p, v),
            (OutPort::Candidates(p), FixedValue::Candidates(v)) => send!(p, v),
            (OutPort::TowerFix(p), FixedValue::TowerFix(v)) => send!(p, v),
            (OutPort::Estimate(p), FixedValue::Estimate(v)) => send!(p, v),
            (OutPort::GroundTruth(p), FixedValue::GroundTruth(v)) => send!(p, v),
            (OutPort::StageStats(p), FixedValue::StageStats(v)) => send!(p, v),
            (_, value) => Err(self.wrong_kind(value.kind())),
        }
    }

    fn wrong_kind(&self, got: MsgKind) -> PortError {
        PortError::WrongKind {
            port: self.kind(),
            got,
        }
    }
}

/// A fixed-size message by value, for sending through a port of its kind.
// Moved once per send and never stored: boxing the large variant would only add an allocation.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub enum FixedValue {
    Odometry(Odometry),
    Candidates(Candidates),
    TowerFix(TowerFix),
    Estimate(Estimate),
    GroundTruth(GroundTruth),
    StageStats(StageStats),
}

impl FixedValue {
    pub fn kind(&self) -> MsgKind {
        match self {
            FixedValue::Odometry(_) => MsgKind::Odometry,
            FixedValue::Candidates(_) => MsgKind::Candidates,
            FixedValue::TowerFix(_) => MsgKind::TowerFix,
            FixedValue::Estimate(_) => MsgKind::Estimate,
            FixedValue::GroundTruth(_) => MsgKind::GroundTruth,
            FixedValue::StageStats(_) => MsgKind::StageStats,
        }
    }
}

/// The small, fixed-size message types (everything but clouds).
pub trait FixedMessage: Copy {
    const KIND: MsgKind;
    fn into_value(self) -> FixedValue;
}

macro_rules! fixed_message {
    ($ty:ident) => {
        impl FixedMessage for $ty {
            const KIND: MsgKind = MsgKind::$ty;
            fn into_value(self) -> FixedValue {
                FixedValue::$ty(self)
            }
        }
    };
}
fixed_message!(Odometry);
fixed_message!(Candidates);
fixed_message!(TowerFix);
fixed_message!(Estimate);
fixed_message!(GroundTruth);
fixed_message!(StageStats);
