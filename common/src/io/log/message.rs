//! A message read from a log, and what goes wrong reading one.

use std::sync::Arc;

use crate::ros::Encoding;

/// One recorded message.
#[derive(Debug, Clone)]
pub struct LogMessage {
    pub topic: Arc<str>,
    /// The message type in ROS 2 spelling (`sensor_msgs/msg/PointCloud2`).
    pub datatype: Arc<str>,
    pub encoding: Option<Encoding>,
    /// When the recorder received it, ns since the Unix epoch.
    pub log_time_ns: u64,
    pub data: Vec<u8>,
    /// Where its record starts in the file.
    pub offset: u64,
}

#[derive(Debug, Clone, thiserror::Error)]
#[error("{file}: at byte {offset}: {reason}")]
pub struct LogError {
    pub file: String,
    pub offset: u64,
    pub reason: String,
}
