//! When and where each Ouster frame was captured: its scan index, its stamp (the
//! host's clock at reception or the sensor's own) and the flight controller's pose
//! at that moment, as the header the cloud goes out with.

use super::{Frame, FrameSeq, SensorInfo};
use crate::msg::{CloudLayout, FrameId, Header, Odometry};
use crate::pose_history::PoseHistory;

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// Stamp frames with the host's clock at reception (a sensor without PTP counts
    /// from its own boot).
    #[default]
    Host,
    /// The sensor's column timestamps (PTP-synchronised sensors, recordings).
    Sensor,
}

/// A frame's header, and the sensor time of its first column (what the per-pixel
/// returns count their column times from).
#[derive(Debug, Clone, Copy)]
pub struct Capture {
    pub header: Header,
    pub first_column_ns: u64,
}

/// Stamps the frames of one sensor.
#[derive(Debug)]
pub struct FrameStamper {
    clock: Clock,
    frame_id: FrameId,
    layout: CloudLayout,
    seq: FrameSeq,
    poses: PoseHistory,
    warned_no_pose: bool,
}

impl FrameStamper {
    pub fn new(info: &SensorInfo, clock: Clock, frame_id: FrameId) -> Self {
        Self {
            clock,
            frame_id,
            layout: CloudLayout {
                width: info.columns_per_frame as u32,
                height: info.pixels_per_column as u32,
                sweep_ns: info.frame_period_ns(),
            },
            seq: FrameSeq::default(),
            // 2 s of a 100 Hz flight controller.
            poses: PoseHistory::new(200, 200_000_000),
            warned_no_pose: false,
        }
    }

    /// A flight-controller pose, stamped `stamp_ns` on the pipeline clock.
    pub fn push_pose(&mut self, stamp_ns: u64, odometry: &Odometry) {
        self.poses.push(stamp_ns, odometry);
    }

    /// The capture of `frame`, finished at `now_ns` (host clock) in a pipeline that
    /// started at `epoch_ns`; `None` for a frame without a single column.
    pub fn capture(&mut self, frame: &Frame, epoch_ns: u64, now_ns: u64) -> Option<Capture> {
        let (first_ts, last_ts) = frame.time_span_ns()?;
        // The pipeline clock's scan index, for the first frame of a sensor run.
        let from_clock = now_ns.saturating_sub(epoch_ns) / self.layout.sweep_ns;
        let seq = self.seq.next(frame.frame_id, frame.init_id, from_clock);
        let stamp_ns = match self.clock {
            Clock::Sensor => first_ts,
            // The frame began one sweep (as long as its columns span) ago.
            Clock::Host => now_ns.saturating_sub(last_ts - first_ts),
        };
        let pose = self.poses.at(stamp_ns);
        if pose.is_none() && !std::mem::replace(&mut self.warned_no_pose, true) {
            tracing::warn!("ouster: no flight-controller pose near the capture time; scans go out level at the origin until one arrives");
        }
        Some(Capture {
            header: Header {
                pose: pose.unwrap_or_default(),
                layout: self.layout,
                ..Header::new(seq, stamp_ns, self.frame_id)
            },
            first_column_ns: first_ts,
        })
    }
}
