//! Files: point clouds, meshes and pylon surveys (`cloud/`), sensor logs and
//! captures (`log/`), PNG images. Every error names the file.

pub mod cloud;
pub mod image;
pub mod log;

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
