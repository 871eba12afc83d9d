//! The start gate: at the first launch no stage handles or sends a message before
//! every stage of the pipeline has opened its ports. Without it a consumer that
//! comes up late (a recorder writing a file, a stage on a busy machine) misses the
//! first messages of the run, because a topic's history holds only the latest one.
//!
//! Each gated stage opens a listener on the gate's event service before any of its
//! ports, so once the launcher sees every port of the launch file connected, every
//! stage is already listening and none can miss the notification. Restarted and
//! swapped stages are not gated: the pipeline is running by then.

use std::time::{Duration, Instant};

use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use super::services::{listener, notifier, open_event, service_name, Ipc};
use super::{RuntimeError, TopicFactory};

/// Set (non-empty) by the launcher for the stages of its first start.
pub const ENV_START_GATE: &str = "PYLONLOC_START_GATE";

/// The event service of the gate, in the pipeline's domain.
pub const GATE_SERVICE: &str = "pylonloc/start";

/// How long a stage waits for the gate before starting anyway (the launcher opens
/// it after its own timeout, well before this, unless it has died).
const STAGE_WAIT: Duration = Duration::from_secs(30);

/// Stage side: the listener, opened before the stage's ports.
pub(crate) struct GateListener(iceoryx2::port::listener::Listener<Ipc>);

impl GateListener {
    pub(crate) fn open(node: &Node<Ipc>) -> Result<Self, RuntimeError> {
        let events = open_event(node, GATE_SERVICE)?;
        Ok(Self(listener(&events, GATE_SERVICE)?))
    }

    /// Blocks until the launcher opens the gate. Returns false when the stage was
    /// asked to stop meanwhile.
    pub(crate) fn wait(self, node: &Node<Ipc>, stage: &str) -> bool {
        let give_up = Instant::now() + STAGE_WAIT;
        loop {
            match self.0.timed_wait(|_| {}, Duration::from_millis(50)) {
                Ok(0) => {}
                Ok(_) => return true,
                Err(e) => {
                    tracing::warn!("stage `{stage}`: waiting for the start gate: {e:?}");
                    return true;
                }
            }
            if node.wait(Duration::ZERO).is_err() {
                return false;
            }
            if Instant::now() >= give_up {
                tracing::warn!(
                    "stage `{stage}`: the launcher did not open the start gate within {STAGE_WAIT:?}; starting anyway"
                );
                return true;
            }
        }
    }
}

/// How many ports of one topic the launch file declares.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Expected {
    pub publishers: usize,
    pub subscribers: usize,
}

/// Launcher side: the notifier, and the check that every declared port is open.
pub struct StartGate {
    notifier: Notifier<Ipc>,
    opened: bool,
}

impl StartGate {
    pub fn create(node: &Node<Ipc>, stages: usize) -> Result<Self, RuntimeError> {
        let events = node
            .service_builder(&service_name(GATE_SERVICE)?)
            .event()
            .max_listeners(stages.max(1) + 4)
            .open_or_create()
            .map_err(|e| RuntimeError::ipc(format!("create `{GATE_SERVICE}`"), e))?;
        Ok(Self {
            notifier: notifier(&events, GATE_SERVICE)?,
            opened: false,
        })
    }

    pub fn is_open(&self) -> bool {
        self.opened
    }

    /// The topics (by name) whose declared ports are not all open yet.
    pub fn missing<'a>(
        topics: impl Iterator<Item = (&'a str, &'a TopicFactory, Expected)>,
    ) -> Vec<String> {
        topics
            .filter_map(|(name, factory, expected)| {
                let (publishers, subscribers) = factory.connections();
                (publishers < expected.publishers || subscribers < expected.subscribers).then(
                    || {
                        format!(
                            "`{name}` ({publishers}/{} publishers, {subscribers}/{} subscribers)",
                            expected.publishers, expected.subscribers
                        )
                    },
                )
            })
            .collect()
    }

    /// Lets every waiting stage go.
    pub fn open(&mut self) -> Result<(), RuntimeError> {
        self.opened = true;
        self.notifier
            .notify()
            .map(|_| ())
            .map_err(|e| RuntimeError::ipc("open the start gate", e))
    }
}
