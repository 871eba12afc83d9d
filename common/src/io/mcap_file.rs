//! MCAP files (as `ros2 bag record -s mcap` and Foxglove write them), read front to
//! back with the `mcap` crate's sans-io reader: no index needed, so a file whose
//! recording was cut off still gives every message before the cut.

use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::Path;
use std::sync::Arc;

use mcap::records::Record;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::log::{LogError, LogMessage};
use crate::ros::{msgs::normalize_type, Encoding};

/// Larger records than this are refused as corrupt rather than allocated.
const MAX_RECORD: usize = 1 << 30;

struct Channel {
    topic: Arc<str>,
    datatype: Arc<str>,
    encoding: Option<Encoding>,
}

pub struct McapLog {
    file: String,
    src: File,
    reader: LinearReader,
    /// Bytes handed to the reader so far: where an error was noticed.
    fed: u64,
    schemas: HashMap<u16, Arc<str>>,
    channels: HashMap<u16, Channel>,
}

impl McapLog {
    pub fn open(path: &Path) -> Result<Self, LogError> {
        let src = File::open(path).map_err(|e| LogError {
            file: path.display().to_string(),
            offset: 0,
            reason: e.to_string(),
        })?;
        let options = LinearReaderOptions::default().with_record_length_limit(MAX_RECORD);
        Ok(Self {
            file: path.display().to_string(),
            src,
            reader: LinearReader::new_with_options(options),
            fed: 0,
            schemas: HashMap::new(),
            channels: HashMap::new(),
        })
    }

    fn error(&self, reason: impl Into<String>) -> LogError {
        LogError {
            file: self.file.clone(),
            offset: self.fed,
            reason: reason.into(),
        }
    }

    /// The next message; None at the end of the file.
    pub(super) fn step(&mut self) -> Result<Option<LogMessage>, LogError> {
        loop {
            let record = match self.reader.next_event() {
                None => return Ok(None),
                Some(Err(e)) => {
                    let reason = match e {
                        mcap::McapError::UnexpectedEof => {
                            "the file ends inside a record (cut off?)".to_string()
                        }
                        e => e.to_string(),
                    };
                    return Err(LogError {
                        file: self.file.clone(),
                        offset: self.fed,
                        reason,
                    });
                }
                Some(Ok(LinearReadEvent::ReadRequest(n))) => {
                    let buf = self.reader.insert(n);
                    let read = self.src.read(buf).map_err(|e| LogError {
                        file: self.file.clone(),
                        offset: self.fed,
                        reason: e.to_string(),
                    })?;
                    self.reader.notify_read(read);
                    self.fed += read as u64;
                    continue;
                }
                Some(Ok(LinearReadEvent::Record { data, opcode })) => {
                    mcap::parse_record(opcode, data).map(|r| r.into_owned())
                }
            };
            match record.map_err(|e| self.error(e.to_string()))? {
                Record::Schema { header, .. } => {
                    self.schemas
                        .insert(header.id, normalize_type(&header.name).into());
                }
                Record::Channel(c) => {
                    let datatype = self
                        .schemas
                        .get(&c.schema_id)
                        .cloned()
                        .unwrap_or_else(|| "".into());
                    self.channels.insert(
                        c.id,
                        Channel {
                            topic: c.topic.into(),
                            datatype,
                            encoding: Encoding::from_name(&c.message_encoding),
                        },
                    );
                }
                Record::Message { header, data } => {
                    let Some(channel) = self.channels.get(&header.channel_id) else {
                        return Err(self.error(format!(
                            "a message on channel {}, which no record declared",
                            header.channel_id
                        )));
                    };
                    return Ok(Some(LogMessage {
                        topic: channel.topic.clone(),
                        datatype: channel.datatype.clone(),
                        encoding: channel.encoding,
                        log_time_ns: header.log_time,
                        data: data.into_owned(),
                        offset: self.fed,
                    }));
                }
                _ => {}
            }
        }
    }
}
