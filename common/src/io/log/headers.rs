//! The header each replayed message goes out with. A message pylonloc recorded
//! has its live run's header beside it (`native`): that one, moved to this
//! pipeline's clock, so a lockstep replay repeats the live run bit for bit. A
//! foreign log's message gets the next seq of its stream, and a scan the flight
//! controller's pose at its capture, as the ouster stage stamps one.

use super::playback::{Pending, Playback, Stream};
use super::replay::{Recorded, Replayed};
use crate::msg::{CloudLayout, FrameId, Header};
use crate::pose_history::PoseHistory;

pub struct Headers {
    /// Replaces the scans' recorded frame when given.
    frame_id: Option<FrameId>,
    /// A foreign cloud's sweep time, on the log's clock (0: unknown).
    sweep_ns: u64,
    poses: PoseHistory,
    /// Messages given a header, per stream.
    counts: [u64; 3],
}

impl Headers {
    pub fn new(frame_id: Option<FrameId>, sweep_ns: u64) -> Self {
        Self {
            frame_id,
            sweep_ns,
            // 4 s of a 100 Hz flight controller, poses up to 0.2 s apart.
            poses: PoseHistory::new(400, 200_000_000),
            counts: [0; 3],
        }
    }

    /// The header of `p`, the next of its stream; a flight-controller sample is
    /// also remembered for the poses of the scans after it.
    pub fn next(&mut self, playback: &Playback, p: &Pending) -> Header {
        let stream = p.stream();
        let seq = self.counts[stream as usize];
        self.counts[stream as usize] += 1;
        let stamp_ns = p.stamp_ns;
        match &p.item.message {
            Replayed::Scan {
                frame_id,
                shape,
                native,
                ..
            } => {
                let frame = self.frame_id.unwrap_or_else(|| FrameId::new(frame_id));
                match native {
                    Some(n) => playback.recorded_header(stamp_ns, n, Some(frame)),
                    None => Header {
                        layout: CloudLayout {
                            width: shape.width,
                            height: shape.height,
                            sweep_ns: playback.on_pipeline_clock(self.sweep_ns),
                        },
                        pose: self.poses.at(stamp_ns).unwrap_or_default(),
                        ..Header::new(seq, stamp_ns, frame)
                    },
                }
            }
            Replayed::Fcu {
                odometry, native, ..
            } => {
                self.poses.push(stamp_ns, odometry);
                odometry_header(playback, seq, stamp_ns, native.as_deref(), "fcu")
            }
            Replayed::Gps { native, .. } => {
                odometry_header(playback, seq, stamp_ns, native.as_deref(), "gps")
            }
        }
    }

    /// Messages given a header so far on `stream`.
    pub fn count(&self, stream: Stream) -> u64 {
        self.counts[stream as usize]
    }
}

/// An odometry message's header: the live run's, or the next of its stream.
fn odometry_header(
    playback: &Playback,
    seq: u64,
    stamp_ns: u64,
    native: Option<&Recorded>,
    frame: &str,
) -> Header {
    match native {
        Some(n) => playback.recorded_header(stamp_ns, n, None),
        None => Header::new(seq, stamp_ns, FrameId::new(frame)),
    }
}
