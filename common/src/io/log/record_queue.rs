//! Recording on a thread of its own: the stage hands over encoded messages and
//! goes back to its inputs, while the writer compresses and writes them. A slow disk
//! or compressor then costs queued memory, up to a budget, and beyond that the
//! messages it could not take (counted); never the stage's own inputs, whose
//! iceoryx2 buffers would otherwise overflow while a chunk is compressed.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, OnceLock};
use std::thread::JoinHandle;

use super::mcap_file::{McapRecorder, RosType};
use super::LogError;

struct Message {
    topic: usize,
    ty: RosType,
    stamp_ns: u64,
    data: Vec<u8>,
}

/// What a finished recording holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordSummary {
    pub written: u64,
    /// Messages refused because the queue was over its budget.
    pub dropped: u64,
}

/// Why a message was not queued.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Dropped {
    #[error("dropped: {queued_mib} MiB are already waiting for the disk")]
    OverBudget { queued_mib: usize },
    #[error("dropped: the recording failed: {0}")]
    WriterFailed(String),
}

pub struct RecordQueue {
    tx: Option<mpsc::Sender<Message>>,
    queued: Arc<AtomicUsize>,
    failure: Arc<OnceLock<String>>,
    budget_bytes: usize,
    dropped: u64,
    writer: Option<JoinHandle<Result<u64, LogError>>>,
}

impl RecordQueue {
    /// Starts the writer thread for `recorder`, with these topic names (messages
    /// name their topic by index) and at most `budget_bytes` waiting to be written.
    pub fn start(mut recorder: McapRecorder, topics: Vec<String>, budget_bytes: usize) -> Self {
        let (tx, rx) = mpsc::channel::<Message>();
        let queued = Arc::new(AtomicUsize::new(0));
        let failure = Arc::new(OnceLock::new());
        let (writer_queued, writer_failure) = (queued.clone(), failure.clone());
        let writer = std::thread::Builder::new()
            .name("record-writer".into())
            .spawn(move || {
                let mut written = 0;
                let mut error = None;
                for m in rx {
                    writer_queued.fetch_sub(m.data.len(), Ordering::Relaxed);
                    if error.is_some() {
                        continue;
                    }
                    match recorder.write(&topics[m.topic], m.ty, m.stamp_ns, &m.data) {
                        Ok(()) => written += 1,
                        Err(e) => {
                            let _ = writer_failure.set(e.to_string());
                            error = Some(e);
                        }
                    }
                }
                match error {
                    Some(e) => Err(e),
                    None => recorder.finish().map(|()| written),
                }
            })
            .expect("spawning a thread");
        Self {
            tx: Some(tx),
            queued,
            failure,
            budget_bytes,
            dropped: 0,
            writer: Some(writer),
        }
    }

    /// Queues one encoded message, or says why it was dropped (and counts it).
    pub fn push(
        &mut self,
        topic: usize,
        ty: RosType,
        stamp_ns: u64,
        data: Vec<u8>,
    ) -> Result<(), Dropped> {
        let result = self.try_push(Message {
            topic,
            ty,
            stamp_ns,
            data,
        });
        if result.is_err() {
            self.dropped += 1;
        }
        result
    }

    fn try_push(&mut self, message: Message) -> Result<(), Dropped> {
        if let Some(e) = self.failure.get() {
            return Err(Dropped::WriterFailed(e.clone()));
        }
        let (queued, bytes) = (self.queued.load(Ordering::Relaxed), message.data.len());
        if queued + bytes > self.budget_bytes {
            return Err(Dropped::OverBudget {
                queued_mib: queued >> 20,
            });
        }
        // Counted before sending: the writer subtracts as soon as it takes it.
        self.queued.fetch_add(bytes, Ordering::Relaxed);
        match self.tx.as_ref().map(|tx| tx.send(message)) {
            Some(Ok(())) => Ok(()),
            _ => Err(Dropped::WriterFailed(
                "the writer thread has stopped".into(),
            )),
        }
    }

    /// Writes what is queued, then the file's summary and footer.
    pub fn finish(mut self) -> Result<RecordSummary, LogError> {
        drop(self.tx.take());
        let written = match self.writer.take().map(JoinHandle::join) {
            Some(Ok(result)) => result?,
            Some(Err(_)) => {
                return Err(LogError {
                    file: String::new(),
                    offset: 0,
                    reason: "the writer thread panicked".into(),
                })
            }
            None => 0,
        };
        Ok(RecordSummary {
            written,
            dropped: self.dropped,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_queued_message_is_in_the_file_and_an_over_budget_one_is_counted() {
        let path = std::env::temp_dir().join(format!("pyl-queue-{}.mcap", std::process::id()));
        let recorder = McapRecorder::create(&path).unwrap();
        let mut queue = RecordQueue::start(recorder, vec!["/a".into()], 1000);
        assert_eq!(
            queue.push(0, RosType::Odometry, 1, vec![0; 1001]),
            Err(Dropped::OverBudget { queued_mib: 0 })
        );
        for stamp in 0..100 {
            queue.push(0, RosType::Odometry, stamp, vec![0; 8]).unwrap();
        }
        let summary = queue.finish().unwrap();
        assert_eq!(
            summary,
            RecordSummary {
                written: 100,
                dropped: 1
            }
        );
        let mut stamps = Vec::new();
        for m in crate::io::log::open(&path).unwrap() {
            stamps.push(m.unwrap().log_time_ns);
        }
        std::fs::remove_file(&path).unwrap();
        assert_eq!(stamps, (0..100).collect::<Vec<_>>());
    }
}
