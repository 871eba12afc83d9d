//! Finished frames out as the stage publishes them: the organised cloud of the
//! chosen intensity, stamped with its capture, and the per-pixel returns beside it
//! when a stage reads them.

use super::{returns, Clock, Frame, FrameStamper, Intensity, SensorInfo, XyzLut};
use crate::clock::realtime_ns;
use crate::msg::{FrameId, MsgKind, Odometry};
use crate::runtime::{Outputs, PortSpec, StageError};

/// The ouster stage's outputs; `SCAN` and `RETURNS` index them.
pub const OUTPUTS: &[PortSpec] = &[
    PortSpec::new("scan", MsgKind::Cloud),
    // Costs every field's decoding and 4 MiB a frame: only when asked for.
    PortSpec::optional("returns", MsgKind::Returns),
];
const SCAN: usize = 0;
pub const RETURNS: usize = 1;

#[derive(Debug)]
pub struct FramePublisher {
    intensity: Intensity,
    publish_incomplete: bool,
    lut: XyzLut,
    stamper: FrameStamper,
    dropped_incomplete: u64,
}

impl FramePublisher {
    /// `publish_incomplete`: frames that lack columns go out (NaN there) rather
    /// than being dropped.
    pub fn new(
        info: &SensorInfo,
        intensity: Intensity,
        publish_incomplete: bool,
        clock: Clock,
        frame_id: FrameId,
    ) -> Self {
        Self {
            intensity,
            publish_incomplete,
            lut: XyzLut::new(info),
            stamper: FrameStamper::new(info, clock, frame_id),
            dropped_incomplete: 0,
        }
    }

    /// A flight-controller pose, stamped `stamp_ns` on the pipeline clock: a
    /// frame carries the pose at its capture.
    pub fn push_pose(&mut self, stamp_ns: u64, odometry: &Odometry) {
        self.stamper.push_pose(stamp_ns, odometry);
    }

    /// Incomplete frames not published.
    pub fn dropped_incomplete(&self) -> u64 {
        self.dropped_incomplete
    }

    pub fn publish(&mut self, frame: &Frame, out: &mut Outputs<'_>) -> Result<(), StageError> {
        if !frame.is_complete() && !self.publish_incomplete {
            self.dropped_incomplete += 1;
            return Ok(());
        }
        let Some(capture) = self.stamper.capture(frame, out.epoch_ns(), realtime_ns()) else {
            return Ok(());
        };
        *out.header_mut() = capture.header;
        let (lut, intensity) = (&self.lut, self.intensity);
        out.send_cloud_with(SCAN, lut.points(), |cloud| {
            lut.project(frame, intensity, cloud)
        })?;
        if out.is_open(RETURNS) {
            out.send_returns_with(RETURNS, lut.points(), |r| {
                returns(frame, lut, capture.first_column_ns, r)
            })?;
        }
        Ok(())
    }
}
