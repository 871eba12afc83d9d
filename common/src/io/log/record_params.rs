//! What the record stage is told in launch.toml, and the recording it starts.

use std::path::Path;

use super::mcap_file::McapRecorder;
use super::recording::Recording;
use crate::invalid::{self, Invalid};

#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordParams {
    /// The MCAP file to write (replaced if it exists).
    pub file: String,
    /// ROS topic prefix, e.g. `/uav1/pylonloc` gives `/uav1/pylonloc/estimate`.
    pub prefix: String,
    /// Frame id of the odometry poses.
    pub world_frame: String,
    /// Encoded messages that may wait for the writer thread (MiB); beyond it
    /// messages are dropped and counted.
    pub queue_mb: usize,
    /// Also write every message in pylonloc's exact form (for bit-for-bit replay).
    pub native: bool,
}

impl Default for RecordParams {
    fn default() -> Self {
        Self {
            file: String::new(),
            prefix: "/uav1/pylonloc".into(),
            world_frame: "uav1/pylonloc_origin".into(),
            queue_mb: 256,
            native: true,
        }
    }
}

impl RecordParams {
    /// The file created and the recording of `ports` started, or the refusal.
    pub fn start(&self, ports: &[&str]) -> Result<Recording, Invalid> {
        if self.file.is_empty() {
            return Err(Invalid::other("file", "", "no file to record to"));
        }
        invalid::at_least("queue_mb", self.queue_mb, 1)?;
        let recorder = McapRecorder::create(Path::new(&self.file))
            .map_err(|e| Invalid::other("file", "", e))?;
        Ok(Recording::start(
            recorder,
            &self.prefix,
            ports,
            self.world_frame.clone(),
            self.native,
            self.queue_mb << 20,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recording_needs_a_file_it_can_create_and_a_queue() {
        let refused = |p: RecordParams| p.start(&["scan"]).err().unwrap().to_string();
        assert!(refused(RecordParams::default()).contains("file"));
        let dir = std::env::temp_dir().join(format!("record_params_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("run.mcap").display().to_string();
        let no_queue = RecordParams {
            file: file.clone(),
            queue_mb: 0,
            ..RecordParams::default()
        };
        assert!(refused(no_queue).contains("queue_mb"));
        let nowhere = RecordParams {
            file: dir.join("missing/run.mcap").display().to_string(),
            ..RecordParams::default()
        };
        assert!(refused(nowhere).contains("file"));
        let ok = RecordParams {
            file: file.clone(),
            ..RecordParams::default()
        };
        let summary = ok.start(&["scan"]).unwrap().finish().unwrap();
        assert_eq!(summary.written, 0);
        assert!(Path::new(&file).is_file());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
