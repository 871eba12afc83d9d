//! Point-cloud and mesh files. Every error names the file.

pub mod bag;
pub mod cloud_file;
pub mod image;
pub mod log;
pub mod mcap_file;
pub mod mesh;
pub mod native;
pub mod pcap;
pub mod pcd;
pub mod playback;
pub mod ply;
pub mod pylons;
pub mod record_queue;
pub mod recorded;
pub mod replay;

use std::path::Path;

#[derive(Debug, Clone, thiserror::Error)]
#[error("{file}: {reason}")]
pub struct FileError {
    pub file: String,
    pub reason: String,
}

impl FileError {
    pub fn new(path: &Path, reason: impl ToString) -> Self {
        Self {
            file: path.display().to_string(),
            reason: reason.to_string(),
        }
    }
}

/// The lower-case file extension, or "" without one.
pub fn extension(path: &Path) -> String {
    path.extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase()
}
