//! Recorded sensor logs (ROS 1 bags and MCAP files), read as one stream of messages
//! in file order. A damaged record ends the stream with an error naming the file and
//! byte offset, after every intact message before it. Beside the readers: what a
//! replay publishes from a log and when (`replay.rs`, `playback.rs`, `publisher.rs`), what the record
//! stage writes (`record_params.rs`, `recording.rs`, `record_queue.rs`, `recorded.rs`,
//! `native.rs`), and pcap captures.

use std::path::{Path, PathBuf};

pub mod bag;
pub mod headers;
pub mod mcap_file;
mod message;
pub mod native;
pub mod pcap;
pub mod playback;
pub mod publisher;
pub mod record_params;
pub mod record_queue;
pub mod recorded;
pub mod recording;
pub mod replay;
pub mod replay_params;

use bag::Ros1Bag;
use mcap_file::McapLog;
pub use message::{LogError, LogMessage};

/// Every message of a log in file order; after an error, nothing more.
pub struct LogReader {
    format: Format,
    done: bool,
}

enum Format {
    Bag(Ros1Bag),
    Mcap(McapLog),
}

/// Opens a ROS 1 bag, an MCAP file, or a ROS 2 bag directory (its `.mcap` file), by
/// the file's magic bytes rather than its name.
pub fn open(path: &Path) -> Result<LogReader, LogError> {
    let file = resolve(path)?;
    let err = |reason: String| LogError {
        file: file.display().to_string(),
        offset: 0,
        reason,
    };
    let mut magic = [0u8; 13];
    let n = std::fs::File::open(&file)
        .and_then(|mut f| std::io::Read::read(&mut f, &mut magic))
        .map_err(|e| err(e.to_string()))?;
    let magic = &magic[..n];
    if magic.starts_with(bag::MAGIC) {
        Ok(LogReader::new(Format::Bag(Ros1Bag::open(&file)?)))
    } else if magic.starts_with(mcap::MAGIC) {
        Ok(LogReader::new(Format::Mcap(McapLog::open(&file)?)))
    } else if magic.starts_with(b"#ROSBAG V") {
        Err(err(format!(
            "bag format {} is not supported (only V2.0, what ROS 1 records)",
            String::from_utf8_lossy(magic).trim()
        )))
    } else if magic.starts_with(b"SQLite format") {
        Err(err(
            "a ROS 2 sqlite3 bag: convert it with `ros2 bag convert` or `mcap convert` to MCAP"
                .into(),
        ))
    } else {
        Err(err(
            "neither a ROS 1 bag (#ROSBAG V2.0) nor an MCAP file".into()
        ))
    }
}

/// A ROS 2 bag is a directory with `metadata.yaml` and the storage file(s) beside it.
fn resolve(path: &Path) -> Result<PathBuf, LogError> {
    if !path.is_dir() {
        return Ok(path.to_path_buf());
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| LogError {
            file: path.display().to_string(),
            offset: 0,
            reason: e.to_string(),
        })?
        .flatten()
        .map(|e| e.path())
        .filter(|p| super::extension(p) == "mcap")
        .collect();
    files.sort();
    match files.as_slice() {
        [one] => Ok(one.clone()),
        [] => Err(LogError {
            file: path.display().to_string(),
            offset: 0,
            reason: "a directory without an .mcap file (a ROS 2 bag in MCAP storage has one)"
                .into(),
        }),
        many => Err(LogError {
            file: path.display().to_string(),
            offset: 0,
            reason: format!(
                "{} .mcap files: name the one to read (split bags are not joined)",
                many.len()
            ),
        }),
    }
}

impl LogReader {
    fn new(format: Format) -> Self {
        Self {
            format,
            done: false,
        }
    }
}

impl Iterator for LogReader {
    type Item = Result<LogMessage, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = match &mut self.format {
            Format::Bag(b) => b.step(),
            Format::Mcap(m) => m.step(),
        }
        .transpose();
        if !matches!(item, Some(Ok(_))) {
            self.done = true;
        }
        item
    }
}
