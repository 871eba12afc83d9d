//! MCAP files (as `ros2 bag record -s mcap` and Foxglove write them), read front to
//! back with the `mcap` crate's sans-io reader: no index needed, so a file whose
//! recording was cut off still gives every message before the cut.

use std::collections::HashMap;
use std::fs::File;
use std::io::Read;
use std::path::Path;
use std::sync::Arc;

use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::{LogError, LogMessage};
use crate::ros::{msgs::normalize_type, Encoding};

/// Larger records than this are refused as corrupt rather than allocated (a full
/// 2048 x 128 Ouster PointCloud2 of 48-byte points is 12.6 MB).
const MAX_RECORD: usize = 256 << 20;
/// The reader asks for a whole record at once; feeding it in pieces this size
/// keeps a corrupt record length from allocating more than the file holds.
const READ_SIZE: usize = 4 << 20;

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
                    let buf = self.reader.insert(n.min(READ_SIZE));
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
                    if ![op::SCHEMA, op::CHANNEL, op::MESSAGE].contains(&opcode) {
                        continue;
                    }
                    if let Err(reason) = lengths_fit(opcode, data) {
                        return Err(LogError {
                            file: self.file.clone(),
                            offset: self.fed,
                            reason,
                        });
                    }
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

/// The `mcap` crate's record parser allocates a string's declared length before it
/// checks it against the record (a fuzzed 19 KB file asked for 2 GB): the lengths
/// inside schema and channel records are checked here first.
fn lengths_fit(opcode: u8, body: &[u8]) -> Result<(), String> {
    let (mut pos, names) = match opcode {
        op::SCHEMA => (2, ["schema name", "schema encoding", "schema data"]),
        op::CHANNEL => (
            4,
            [
                "channel topic",
                "channel message encoding",
                "channel metadata",
            ],
        ),
        _ => return Ok(()),
    };
    let mut start = pos;
    for what in names {
        let len =
            length_at(body, pos).ok_or_else(|| format!("a record cut off before its {what}"))?;
        start = pos + 4;
        if len > body.len().saturating_sub(start) {
            return Err(format!(
                "a {what} of {len} bytes in a record of {} bytes",
                body.len()
            ));
        }
        pos = start + len;
    }
    if opcode == op::CHANNEL {
        // The metadata map (the last field): key and value strings inside it.
        let mut p = start;
        while p < pos {
            for part in ["metadata key", "metadata value"] {
                let len = length_at(body, p)
                    .filter(|&len| len <= pos.saturating_sub(p + 4))
                    .ok_or_else(|| format!("a channel {part} runs past its map"))?;
                p += 4 + len;
            }
        }
    }
    Ok(())
}

/// The little-endian u32 length prefix at `at`.
fn length_at(body: &[u8], at: usize) -> Option<usize> {
    let b = body.get(at..at.checked_add(4)?)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
}

/// The message types a recording holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RosType {
    PointCloud2,
    Odometry,
    PoseWithCovarianceStamped,
    /// std_msgs/UInt8MultiArray: pylonloc's native form of a message (`io::log::native`).
    UInt8MultiArray,
}

impl RosType {
    /// The type name and its `ros2msg` definition.
    fn schema(self) -> (&'static str, String) {
        use crate::ros::{msgs, schemas};
        match self {
            Self::PointCloud2 => (msgs::POINT_CLOUD2, schemas::point_cloud2()),
            Self::Odometry => (msgs::ODOMETRY, schemas::odometry()),
            Self::PoseWithCovarianceStamped => (
                msgs::POSE_WITH_COVARIANCE_STAMPED,
                schemas::pose_with_covariance_stamped(),
            ),
            Self::UInt8MultiArray => (msgs::UINT8_MULTI_ARRAY, schemas::uint8_multi_array()),
        }
    }
}

/// An MCAP file in the ROS 2 profile (CDR messages, `ros2msg` schemas), as
/// `ros2 bag record -s mcap` writes it: Foxglove and `ros2 bag play` read it.
pub struct McapRecorder {
    file: String,
    writer: mcap::Writer<std::io::BufWriter<File>>,
    schemas: HashMap<RosType, u16>,
    channels: HashMap<String, u16>,
    sequence: u32,
}

impl McapRecorder {
    pub fn create(path: &Path) -> Result<Self, LogError> {
        let err = |reason: String| LogError {
            file: path.display().to_string(),
            offset: 0,
            reason,
        };
        let file = File::create(path).map_err(|e| err(e.to_string()))?;
        let writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("pylonloc ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .create(std::io::BufWriter::new(file))
            .map_err(|e| err(e.to_string()))?;
        Ok(Self {
            file: path.display().to_string(),
            writer,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            sequence: 0,
        })
    }

    fn error(&self, e: mcap::McapError) -> LogError {
        LogError {
            file: self.file.clone(),
            offset: 0,
            reason: e.to_string(),
        }
    }

    fn channel(&mut self, topic: &str, ty: RosType) -> Result<u16, LogError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let schema = match self.schemas.get(&ty) {
            Some(&id) => id,
            None => {
                let (name, def) = ty.schema();
                let id = self
                    .writer
                    .add_schema(name, "ros2msg", def.as_bytes())
                    .map_err(|e| self.error(e))?;
                self.schemas.insert(ty, id);
                id
            }
        };
        // rosbag2 expects the QoS key on every channel; empty means the defaults.
        let metadata =
            std::collections::BTreeMap::from([("offered_qos_profiles".to_string(), String::new())]);
        let id = self
            .writer
            .add_channel(schema, topic, "cdr", &metadata)
            .map_err(|e| self.error(e))?;
        self.channels.insert(topic.to_owned(), id);
        Ok(id)
    }

    /// Appends one CDR-encoded message, logged at `stamp_ns`.
    pub fn write(
        &mut self,
        topic: &str,
        ty: RosType,
        stamp_ns: u64,
        cdr: &[u8],
    ) -> Result<(), LogError> {
        let channel_id = self.channel(topic, ty)?;
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: stamp_ns,
            publish_time: stamp_ns,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, cdr)
            .map_err(|e| self.error(e))
    }

    /// Writes the summary and the footer: without them readers must scan the file.
    pub fn finish(&mut self) -> Result<(), LogError> {
        self.writer.finish().map(|_| ()).map_err(|e| self.error(e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(out: &mut Vec<u8>, opcode: u8, body: &[u8]) {
        out.push(opcode);
        out.extend_from_slice(&(body.len() as u64).to_le_bytes());
        out.extend_from_slice(body);
    }

    /// The error of the first step through `file`, written to a temporary file.
    fn first_error(name: &str, file: &[u8]) -> LogError {
        let path = std::env::temp_dir().join(format!("pyl-{name}-{}.mcap", std::process::id()));
        std::fs::write(&path, file).unwrap();
        let e = McapLog::open(&path).unwrap().step().unwrap_err();
        std::fs::remove_file(&path).unwrap();
        e
    }

    /// Fuzz finding (ros_log target): a record claiming 1 GB made the reader
    /// allocate it before reading; now the allocation follows what the file has.
    #[test]
    fn a_record_claiming_a_gigabyte_allocates_only_what_the_file_holds() {
        let mut file = mcap::MAGIC.to_vec();
        file.push(op::CHANNEL);
        file.extend_from_slice(&(200u64 << 20).to_le_bytes());
        file.extend_from_slice(&[0; 64]);
        let e = first_error("long", &file);
        assert!(e.reason.contains("cut off"), "{e}");
        assert_eq!(e.offset, file.len() as u64);
    }

    /// Fuzz finding (ros_log target): a channel record claiming a 1.98 GB topic name
    /// made the `mcap` crate allocate it. Now it is an error naming the file.
    #[test]
    fn a_channel_claiming_a_huge_topic_is_refused_without_allocating_it() {
        let mut file = mcap::MAGIC.to_vec();
        record(&mut file, op::HEADER, &[0; 8]);
        let mut channel = vec![1, 0, 0, 0];
        channel.extend_from_slice(&0x7660_0000u32.to_le_bytes());
        channel.extend_from_slice(b"/topic");
        record(&mut file, op::CHANNEL, &channel);
        let e = first_error("huge", &file);
        assert!(e.file.ends_with(".mcap"), "{e}");
        assert!(
            e.reason.contains("a channel topic of 1986002944 bytes"),
            "{e}"
        );
    }

    #[test]
    fn metadata_entries_must_stay_inside_their_map() {
        let mut body = vec![1, 0, 0, 0];
        for s in [&b"/t"[..], b"cdr"] {
            body.extend_from_slice(&(s.len() as u32).to_le_bytes());
            body.extend_from_slice(s);
        }
        body.extend_from_slice(&8u32.to_le_bytes());
        body.extend_from_slice(&100u32.to_le_bytes());
        body.extend_from_slice(&[0; 4]);
        assert!(lengths_fit(op::CHANNEL, &body)
            .unwrap_err()
            .contains("metadata key runs past its map"));
    }
}
