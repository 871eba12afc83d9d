//! Records pipeline topics to an MCAP file in the ROS 2 profile: clouds as
//! sensor_msgs/PointCloud2 (x, y, z, intensity), odometry and estimates as
//! nav_msgs/Odometry. Foxglove opens the file, `ros2 bag play` plays it, and the
//! `replay` stage reads it back. Topic names in the file are `<prefix>/<port>`.

use std::path::PathBuf;
use std::process::ExitCode;

use pylonloc_common::io::mcap_file::{McapRecorder, RosType};
use pylonloc_common::io::record_queue::RecordQueue;
use pylonloc_common::msg::MsgKind;
use pylonloc_common::ros::convert;
use pylonloc_common::ros::msgs::{Header, PointCloud2};
use pylonloc_common::ros::pointcloud2::{xyzi_bytes, xyzi_fields};
use pylonloc_common::runtime::{run_main, Input, Outputs, Payload, PortSpec, Stage, StageError};

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// The MCAP file to write (replaced if it exists).
    file: String,
    /// ROS topic prefix, e.g. `/uav1/pylonloc` gives `/uav1/pylonloc/estimate`.
    prefix: String,
    /// Frame id of the odometry poses.
    world_frame: String,
    /// Encoded messages that may wait for the writer thread (MiB); beyond it
    /// messages are dropped and counted.
    queue_mb: usize,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            file: String::new(),
            prefix: "/uav1/pylonloc".into(),
            world_frame: "uav1/pylonloc_origin".into(),
            queue_mb: 256,
        }
    }
}

struct Record {
    queue: Option<RecordQueue>,
    world_frame: String,
    bytes: Vec<u8>,
}

impl Stage for Record {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[
        PortSpec::new("scan", MsgKind::Cloud),
        PortSpec::new("gps", MsgKind::Odometry),
        PortSpec::new("fcu", MsgKind::Odometry),
        PortSpec::new("estimate", MsgKind::Estimate),
        PortSpec::new("gps_only", MsgKind::Estimate),
    ];
    const OUTPUTS: &'static [PortSpec] = &[];

    fn new(p: Params) -> Result<Self, StageError> {
        if p.file.is_empty() {
            return Err(StageError::InvalidParam {
                key: "file",
                reason: "no file to record to".into(),
            });
        }
        let recorder = McapRecorder::create(&PathBuf::from(&p.file)).map_err(|e| {
            StageError::InvalidParam {
                key: "file",
                reason: e.to_string(),
            }
        })?;
        if p.queue_mb == 0 {
            return Err(StageError::InvalidParam {
                key: "queue_mb",
                reason: "must be at least 1".into(),
            });
        }
        let prefix = p.prefix.trim_end_matches('/');
        let topics = Self::INPUTS
            .iter()
            .map(|s| format!("{prefix}/{}", s.name))
            .collect();
        Ok(Self {
            queue: Some(RecordQueue::start(recorder, topics, p.queue_mb << 20)),
            world_frame: p.world_frame,
            bytes: Vec::new(),
        })
    }

    fn warn_when_silent(&self, _port: usize) -> bool {
        false
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let h = input.header;
        let header = |frame: &str| Header {
            stamp_ns: h.stamp_ns,
            frame_id: frame.to_owned(),
        };
        let (ty, cdr) = match input.payload {
            Payload::Cloud(points) => {
                xyzi_bytes(points, &mut self.bytes);
                // Organised as the header says, else one row.
                let (width, height) = match h.layout {
                    l if l.height > 0 && l.width as usize * l.height as usize == points.len() => {
                        (l.width, l.height)
                    }
                    _ => (points.len() as u32, 1),
                };
                let cloud = PointCloud2 {
                    header: header(h.frame_id.as_str()),
                    height,
                    width,
                    fields: xyzi_fields(),
                    is_bigendian: false,
                    point_step: 16,
                    row_step: 16 * width,
                    data: &self.bytes,
                    is_dense: points.iter().all(|p| p.is_finite()),
                };
                (RosType::PointCloud2, cloud.encode())
            }
            Payload::Odometry(o) => (
                RosType::Odometry,
                convert::to_ros_odometry(o, header(&self.world_frame), h.frame_id.as_str())
                    .encode(),
            ),
            Payload::Estimate(e) => (
                RosType::Odometry,
                convert::estimate(e, header(&self.world_frame)).encode(),
            ),
            other => {
                return Err(StageError::BadInput(format!(
                    "{} cannot be recorded",
                    other.kind()
                )))
            }
        };
        let queue = self.queue.as_mut().expect("until stop");
        queue
            .push(input.port, ty, h.stamp_ns, cdr)
            .map_err(|e| StageError::BadInput(e.to_string()))
    }

    fn stop(&mut self) {
        match self.queue.take().map(RecordQueue::finish) {
            Some(Ok(s)) => tracing::info!(
                "record: {} messages written, {} dropped",
                s.written,
                s.dropped
            ),
            Some(Err(e)) => tracing::error!("record: {e}"),
            None => {}
        }
    }
}

fn main() -> ExitCode {
    run_main::<Record>("record")
}
