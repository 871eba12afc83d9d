//! A topic reader for tools outside the pipeline (launcher, `pylonloc echo`,
//! benchmarks): subscribe to any topic and sleep until something arrives.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;

use super::ports::InPort;
use super::services::{listener, open_event, Ipc};
use super::stage::Payload;
use super::RuntimeError;
use crate::domain::Domain;
use crate::msg::{Header, MsgKind};

pub struct TopicReader {
    port: InPort,
    listener: Listener<Ipc>,
    pub kind: MsgKind,
}

impl TopicReader {
    /// Subscribes to `service`, which must carry `kind` (iceoryx2 refuses a mismatch).
    pub fn open(node: &Node<Ipc>, service: &str, kind: MsgKind) -> Result<Self, RuntimeError> {
        let port = InPort::open(node, service, kind)?;
        let listener = listener(&open_event(node, service)?, service)?;
        Ok(Self {
            port,
            listener,
            kind,
        })
    }

    /// Subscribes to an existing service, with whichever message kind it carries.
    pub fn open_any(node: &Node<Ipc>, service: &str) -> Result<Self, RuntimeError> {
        let mut last = None;
        for kind in MsgKind::ALL {
            let opened = InPort::connect(node, service, kind, true).and_then(|port| {
                let listener = listener(&open_event(node, service)?, service)?;
                Ok(Self {
                    port,
                    listener,
                    kind,
                })
            });
            match opened {
                Ok(reader) => return Ok(reader),
                Err(e) => last = Some(e),
            }
        }
        Err(last.unwrap_or_else(|| RuntimeError::ipc(service, "no message kind")))
    }

    /// Handles the oldest waiting message; `None` when there is none.
    pub fn receive<R>(
        &self,
        f: impl FnOnce(&Header, Payload<'_>) -> R,
    ) -> Result<Option<R>, RuntimeError> {
        self.port
            .receive(f)
            .map_err(|e| RuntimeError::ipc("receive", e))
    }

    /// Sleeps until the publisher notifies or `timeout` passes.
    pub fn wait(&self, timeout: Duration) -> Result<(), RuntimeError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|_| ())
            .map_err(|e| RuntimeError::ipc("wait", e))
    }
}

/// A node for tools: no signal handling of its own, so the tool keeps its own
/// Ctrl-C handler (iceoryx2 and ctrlc cannot both own SIGINT).
pub fn tool_node(domain: &Domain, name: &str) -> Result<Node<Ipc>, RuntimeError> {
    let node_name: NodeName = name
        .try_into()
        .map_err(|e| RuntimeError::ipc("node name", e))?;
    NodeBuilder::new()
        .name(&node_name)
        .config(&domain.iceoryx2_config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Ipc>()
        .map_err(|e| RuntimeError::ipc("create node", e))
}
