//! One topic off the UAV: a zenoh publisher that never holds the pipeline. Every
//! put is best-effort with zenoh's drop congestion control (a full transmission
//! queue drops the message, and it is counted), and nothing is queued here.

use zenoh::bytes::Encoding;
use zenoh::pubsub::Publisher;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::{Session, Wait};

use super::wire::{WireHeader, WireType};

/// What an outlet sent and what the link refused.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Sent {
    pub messages: u64,
    pub bytes: u64,
    pub dropped: u64,
}

/// How urgent a topic is on a shared radio link.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Urgency {
    /// What the flight depends on (estimates, fixes): sent at once, first.
    Control,
    /// Baselines and the like.
    Data,
    /// Bulk (clouds): batched, after everything else.
    Bulk,
}

pub struct Outlet {
    publisher: Publisher<'static>,
    encoding: Encoding,
    pub sent: Sent,
}

impl Outlet {
    /// A publisher on `key` for messages of type `kind`.
    pub fn declare(
        session: &Session,
        key: String,
        kind: WireType,
        urgency: Urgency,
    ) -> Result<Self, String> {
        let (priority, express) = match urgency {
            Urgency::Control => (Priority::InteractiveHigh, true),
            Urgency::Data => (Priority::Data, true),
            Urgency::Bulk => (Priority::DataLow, false),
        };
        let publisher = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Drop)
            .priority(priority)
            .express(express)
            .wait()
            .map_err(|e| format!("publisher {key}: {e}"))?;
        Ok(Self {
            publisher,
            encoding: Encoding::APPLICATION_CDR.with_schema(kind.schema()),
            sent: Sent::default(),
        })
    }

    /// Puts `payload` with its `header` as the attachment; a refusal is counted in
    /// `sent.dropped` and returned, for the caller to log once.
    pub fn put(&mut self, payload: Vec<u8>, header: &WireHeader) -> Result<(), zenoh::Error> {
        let len = payload.len() as u64;
        let put = self
            .publisher
            .put(payload)
            .encoding(self.encoding.clone())
            .attachment(header.encode().to_vec())
            .wait();
        match put {
            Ok(()) => {
                self.sent.messages += 1;
                self.sent.bytes += len;
            }
            Err(_) => self.sent.dropped += 1,
        }
        put
    }
}
