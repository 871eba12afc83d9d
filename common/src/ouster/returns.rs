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
        let (range, reflectivity, signal, near_ir) = image_row(frame, row);
        let pixels = range.iter().zip(reflectivity).zip(signal).zip(near_ir);
        for (dest, ((((&r, &rf), &s), &n), &t)) in lut
            .destaggered_row(row, out)
            .zip(pixels.zip(&frame.timestamp))
        {
            *dest = LidarReturn {
                range_mm: r,
                t_ns: u32::try_from(t.saturating_sub(t0_ns)).unwrap_or(u32::MAX),
                reflectivity: rf,
                signal: s,
                near_ir: n,
                ring: row as u16,
            };
        }
    }
    // Columns that are missing or marked invalid by the sensor (rare): no returns.
    for col in (0..w).filter(|&c| !frame.valid[c]) {
        for row in 0..h {
            let dest = &mut out[lut.destaggered_index(row, col)];
            *dest = LidarReturn {
                t_ns: dest.t_ns,
                ring: dest.ring,
                ..Default::default()
            };
        }
    }
}

/// Row `row` of the frame's range, reflectivity, signal and near-IR images.
#[allow(clippy::type_complexity)]
fn image_row(frame: &Frame, row: usize) -> (&[u32], &[u16], &[u16], &[u16]) {
    let r = row * frame.width..(row + 1) * frame.width;
    (
        &frame.range_mm[r.clone()],
        &frame.reflectivity[r.clone()],
        &frame.signal[r.clone()],
        &frame.near_ir[r],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::PointXYZI;
    use crate::ouster::encode::plain_sensor;
    use crate::ouster::{Intensity, LidarProfile};

    #[test]
    fn returns_are_index_aligned_with_the_cloud_and_an_invalid_column_has_none() {
        let (w, h) = (512, 16);
        let mut info = plain_sensor(LidarProfile::Rng19Rfl8Sig16Nir16, w, h);
        info.pixel_shift_by_row = (0..h as i32).map(|r| r % 4 * 5).collect();
        let lut = XyzLut::new(&info);
        let mut frame = Frame::new(w, h, w);
        frame.valid.fill(true);
        for (i, r) in frame.range_mm.iter_mut().enumerate() {
            // Every seventh pixel without a return.
            *r = if i % 7 == 0 { 0 } else { 1000 + i as u32 };
            frame.reflectivity[i] = (i % 251) as u16;
            frame.signal[i] = (i % 65_521) as u16;
            frame.near_ir[i] = (i % 4093) as u16;
        }
        for (c, t) in frame.timestamp.iter_mut().enumerate() {
            *t = 5_000_000 + c as u64 * 97_656;
        }
        frame.valid[100] = false;
        let mut cloud = vec![PointXYZI::default(); lut.points()];
        lut.project(&frame, Intensity::Reflectivity, &mut cloud);
        let mut out = vec![LidarReturn::default(); lut.points()];
        returns(&frame, &lut, 5_000_000, &mut out);
        for row in 0..h {
            for col in 0..w {
                let i = row * w + col;
                let r = out[lut.destaggered_index(row, col)];
                assert_eq!(r.ring as usize, row);
                assert_eq!(r.t_ns as u64, col as u64 * 97_656, "the column's time");
                let p = cloud[lut.destaggered_index(row, col)];
                assert_eq!(r.range_mm > 0, p.is_finite(), "row {row} col {col}");
                if col == 100 {
                    assert_eq!((r.range_mm, r.reflectivity, r.signal), (0, 0, 0));
                } else {
                    assert_eq!(r.range_mm, frame.range_mm[i]);
                    assert_eq!(r.reflectivity, frame.reflectivity[i]);
                    assert_eq!(r.signal, frame.signal[i]);
                    assert_eq!(r.near_ir, frame.near_ir[i]);
                    if p.is_finite() {
                        assert_eq!(p.intensity, f32::from(frame.reflectivity[i]));
                    }
                }
            }
        }
    }
}
