//! A frame's per-pixel fields in the cloud's layout: what ouster-ros's `PointOS`
//! carries beside x, y, z (range, reflectivity, signal, near-IR, ring, column time),
//! destaggered exactly as `XyzLut::project` destaggers the points.

use super::{Frame, XyzLut};
use crate::msg::LidarReturn;

/// Writes the returns of `frame` into `out` (`lut.points()` long), index-aligned with
/// the cloud `lut.project` makes of it. `t_ns` counts from `t0_ns` on the sensor
/// clock (the frame's first column). Columns missing or marked invalid get range 0
/// and zero fields, where the cloud has NaN; an invalid column keeps its time.
pub fn returns(frame: &Frame, lut: &XyzLut, t0_ns: u64, out: &mut [LidarReturn]) {
    let (w, h) = (frame.width, frame.height);
    assert_eq!(out.len(), w * h, "output size");
    assert_eq!(lut.points(), w * h, "frame size");
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let t = frame.timestamp[col].saturating_sub(t0_ns);
            let timed = LidarReturn {
                t_ns: u32::try_from(t).unwrap_or(u32::MAX),
                ring: row as u16,
                ..Default::default()
            };
            out[lut.destaggered_index(row, col)] = if frame.valid[col] {
                LidarReturn {
                    range_mm: frame.range_mm[i],
                    reflectivity: frame.reflectivity[i],
                    signal: frame.signal[i],
                    near_ir: frame.near_ir[i],
                    ..timed
                }
            } else {
                timed
            };
        }
    }
}
