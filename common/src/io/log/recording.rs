//! A flight being recorded: each input port's messages in both their forms
//! (`recorded.rs`) on the record queue, under `<prefix>/<port>` and, unless the
//! native form is off, `<prefix>/<port>/native`. The record stage hands each input
//! here.

use super::mcap_file::{McapRecorder, RosType};
use super::native::{self, NativeError, NativeRecord};
use super::record_queue::{Dropped, RecordQueue, RecordSummary};
use super::recorded::{forms, Forms};
use super::LogError;
use crate::msg::Header;
use crate::runtime::Payload;

/// Why one message is missing from the recording (the recording goes on).
#[derive(Debug, thiserror::Error)]
pub enum NotRecorded {
    #[error("{0}")]
    Kind(String),
    #[error(transparent)]
    Native(#[from] NativeError),
    #[error(transparent)]
    Dropped(#[from] Dropped),
}

pub struct Recording {
    queue: RecordQueue,
    /// Ports recorded; a port's native topic comes after all the ROS ones.
    ports: usize,
    world_frame: String,
    native: bool,
    /// The cloud encoder's buffer, kept between messages.
    bytes: Vec<u8>,
}

impl Recording {
    /// Starts writing to `recorder`: topics `<prefix>/<port>` for these port names,
    /// poses in `world_frame`, at most `budget_bytes` waiting for the disk.
    pub fn start(
        recorder: McapRecorder,
        prefix: &str,
        ports: &[&str],
        world_frame: String,
        native: bool,
        budget_bytes: usize,
    ) -> Self {
        let prefix = prefix.trim_end_matches('/');
        let ros: Vec<String> = ports.iter().map(|p| format!("{prefix}/{p}")).collect();
        let natives = ros.iter().map(|t| format!("{t}{}", native::TOPIC_SUFFIX));
        let topics = ros.iter().cloned().chain(natives).collect();
        Self {
            queue: RecordQueue::start(recorder, topics, budget_bytes),
            ports: ports.len(),
            world_frame,
            native,
            bytes: Vec::new(),
        }
    }

    /// Queues port `port`'s message, published under `h` in a run of epoch `epoch_ns`.
    pub fn record(
        &mut self,
        port: usize,
        payload: Payload<'_>,
        h: &Header,
        epoch_ns: u64,
    ) -> Result<(), NotRecorded> {
        let Forms { native: exact, ros } =
            forms(payload, h, &self.world_frame, &mut self.bytes).map_err(NotRecorded::Kind)?;
        if let Some(payload) = exact.filter(|_| self.native) {
            // First, so that a replay has it when the ROS form arrives.
            let cdr = NativeRecord {
                epoch_ns,
                header: *h,
                payload,
            }
            .to_cdr()?;
            let topic = self.ports + port;
            self.queue
                .push(topic, RosType::UInt8MultiArray, h.stamp_ns, cdr)?;
        }
        if let Some((ty, cdr)) = ros {
            self.queue.push(port, ty, h.stamp_ns, cdr)?;
        }
        Ok(())
    }

    /// Writes what is queued and closes the file.
    pub fn finish(self) -> Result<RecordSummary, LogError> {
        self.queue.finish()
    }
}
