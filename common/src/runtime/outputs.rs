use std::cell::Cell;

use iceoryx2::port::notifier::Notifier;

use super::ports::{FixedMessage, OutPort};
use super::services::Ipc;
use super::stage::PortSpec;
use super::watermark::Watermarks;
use super::StageError;
use crate::clock::monotonic_ns;
use crate::msg::{Header, LidarReturn, MsgKind, PointXYZI, TraceEntry, CLOUD_CAPACITY};

/// What a stage may publish while it handles one input or tick. Every message sent
/// carries the current header forward, with this stage's trace entry appended.
pub struct Outputs<'a> {
    /// `None`: an optional output the launch file does not connect.
    pub(crate) ports: &'a [Option<OutPort>],
    pub(crate) notifiers: &'a [Option<Notifier<Ipc>>],
    pub(crate) specs: &'static [PortSpec],
    /// Largest cloud (points) of each output port.
    pub(crate) capacities: &'a [usize],
    pub(crate) header: Header,
    pub(crate) stage_id: u32,
    pub(crate) received_ns: u64,
    pub(crate) published: u64,
    pub(crate) finished: bool,
    pub(crate) epoch_ns: u64,
    pub(crate) watermarks: Option<&'a Watermarks>,
    /// Messages not sent because a process of this stage already published their seq.
    pub(crate) repeats: &'a Cell<u64>,
}

impl Outputs<'_> {
    /// The header outgoing messages get: the input's, or a source's fresh one.
    pub fn header(&self) -> &Header {
        &self.header
    }

    pub fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }

    /// The pipeline epoch (ns since the Unix epoch): time zero of sources' clocks.
    pub fn epoch_ns(&self) -> u64 {
        self.epoch_ns
    }

    /// The largest cloud (points) output `port` can carry (launch.toml's topic `capacity`).
    pub fn capacity(&self, port: usize) -> usize {
        self.capacities.get(port).copied().unwrap_or(CLOUD_CAPACITY)
    }

    /// Whether output `port` is open: false for an optional output the launch file
    /// leaves unconnected, whose work the stage can then skip.
    pub fn is_open(&self, port: usize) -> bool {
        self.ports.get(port).is_some_and(Option::is_some)
    }

    /// Ends the stage after this call (a source whose flight or recording is over).
    /// The launcher ends the whole run if the stage is marked `ends_run`.
    pub fn finish(&mut self) {
        self.finished = true;
    }

    /// Publishes a cloud, copying `points` once into shared memory.
    pub fn send_cloud(&mut self, port: usize, points: &[PointXYZI]) -> Result<(), StageError> {
        let Some((out, name)) = self.claim_port(port, MsgKind::Cloud, points.len())? else {
            return Ok(());
        };
        out.send_cloud(|| self.stamped_header(), points)
            .map_err(|source| StageError::Port { port: name, source })?;
        self.notify(port);
        Ok(())
    }

    /// Publishes a cloud of `len` points that `fill` writes directly in shared memory.
    pub fn send_cloud_with(
        &mut self,
        port: usize,
        len: usize,
        fill: impl FnOnce(&mut [PointXYZI]),
    ) -> Result<(), StageError> {
        let Some((out, name)) = self.claim_port(port, MsgKind::Cloud, len)? else {
            return Ok(());
        };
        out.send_cloud_with(|| self.stamped_header(), len, fill)
            .map_err(|source| StageError::Port { port: name, source })?;
        self.notify(port);
        Ok(())
    }

    /// Publishes the per-pixel returns of a cloud, `len` of them written by `fill`
    /// directly in shared memory.
    pub fn send_returns_with(
        &mut self,
        port: usize,
        len: usize,
        fill: impl FnOnce(&mut [LidarReturn]),
    ) -> Result<(), StageError> {
        let Some((out, name)) = self.claim_port(port, MsgKind::Returns, len)? else {
            return Ok(());
        };
        out.send_returns_with(|| self.stamped_header(), len, fill)
            .map_err(|source| StageError::Port { port: name, source })?;
        self.notify(port);
        Ok(())
    }

    /// Publishes a small fixed-size message.
    pub fn send<T: FixedMessage>(&mut self, port: usize, message: T) -> Result<(), StageError> {
        let Some((out, name)) = self.claim_port(port, T::KIND, 1)? else {
            return Ok(());
        };
        let header = self.stamped_header();
        out.send_fixed(&header, message.into_value())
            .map_err(|source| StageError::Port { port: name, source })?;
        self.notify(port);
        Ok(())
    }

    /// The port to send on after checking kind and size, with this seq claimed on
    /// it; `None` when it was already published there (see `claim`), so there is
    /// nothing to send.
    fn claim_port(
        &self,
        port: usize,
        kind: MsgKind,
        len: usize,
    ) -> Result<Option<(&OutPort, &'static str)>, StageError> {
        let (out, spec) = self
            .ports
            .get(port)
            .zip(self.specs.get(port))
            .ok_or(StageError::NoSuchPort(port))?;
        let out = out.as_ref().ok_or(StageError::NotConnected(spec.name))?;
        if out.kind() != kind {
            return Err(StageError::WrongKind {
                port: spec.name,
                expected: out.kind(),
                got: kind,
            });
        }
        let capacity = self.capacity(port);
        if kind.is_slice() && len > capacity {
            return Err(StageError::CloudTooLarge {
                port: spec.name,
                len,
                capacity,
            });
        }
        Ok(self.claim(port).then_some((out, spec.name)))
    }

    /// Whether this message's seq is new on `port` (see `watermark`); a repeat is
    /// counted and not sent, which is no error: the message is out already.
    fn claim(&self, port: usize) -> bool {
        let new = self
            .watermarks
            .is_none_or(|w| w.claim(port, self.header.seq));
        if !new {
            if self.repeats.get() == 0 {
                tracing::info!(
                    "seq {} on `{}` was published by an earlier process of this stage; \
                     not sent again (logged once, counted in the stop line)",
                    self.header.seq,
                    self.specs.get(port).map_or("?", |s| s.name)
                );
            }
            self.repeats.set(self.repeats.get() + 1);
        }
        new
    }

    fn stamped_header(&self) -> Header {
        let mut header = self.header;
        header.trace.push(TraceEntry {
            stage_id: self.stage_id,
            received_ns: self.received_ns,
            done_ns: monotonic_ns(),
            ..Default::default()
        });
        header
    }

    fn notify(&mut self, port: usize) {
        self.published += 1;
        // A failed wake-up only delays the receiver until its next event or deadline;
        // the sample itself is already delivered.
        if let Some(Some(notifier)) = self.notifiers.get(port) {
            let _ = notifier.notify();
        }
    }
}
