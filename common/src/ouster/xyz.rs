//! Ranges to points. Each pixel has a fixed direction and offset (the beam's
//! altitude and azimuth, the column's encoder angle, the beam origin's offset from
//! the lidar origin, then the lidar-to-sensor transform), so a frame is projected
//! with one multiply-add per coordinate from a table built once per sensor, as
//! ouster-sdk's XYZLut does. The offset splits into the beam distance along the
//! pixel's direction and a part that depends on the column only, so the table holds
//! one direction per pixel (12 B, not 24: 3 MB at 2048x128; the projection took as
//! long with the larger one). The cloud comes out destaggered: every row shifted by
//! `pixel_shift_by_row` so a column of the image looks in one direction.

use core::f64::consts::TAU;

use nalgebra::{Matrix3, Vector3};

use super::{Frame, SensorInfo};
use crate::msg::PointXYZI;

/// Which measurement becomes a point's intensity.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Intensity {
    /// Calibrated reflectivity (what the perception stages were tuned on).
    #[default]
    Reflectivity,
    Signal,
    NearIr,
}

impl Intensity {
    /// The packet field it comes from.
    pub fn field(self) -> super::Field {
        match self {
            Intensity::Reflectivity => super::Field::Reflectivity,
            Intensity::Signal => super::Field::Signal,
            Intensity::NearIr => super::Field::NearIr,
        }
    }
}

#[derive(Debug, Clone)]
pub struct XyzLut {
    width: usize,
    height: usize,
    /// Per staggered pixel: metres per mm of range.
    direction: Vec<[f32; 3]>,
    /// Per staggered column: the offset in metres the beam origin's distance leaves.
    column_offset: Vec<[f32; 3]>,
    /// The beam origin's distance from the lidar origin, mm along the direction.
    beam_distance_mm: f32,
    /// Per row: the destaggering shift, in 0..width.
    shift: Vec<usize>,
}

impl XyzLut {
    pub fn new(info: &SensorInfo) -> Self {
        let (w, h) = (info.columns_per_frame, info.pixels_per_column);
        let b2l = &info.beam_to_lidar;
        let beam_x = b2l[(0, 3)];
        let beam_z = b2l[(2, 3)];
        let beam_distance = if beam_z != 0.0 {
            beam_x.hypot(beam_z)
        } else {
            beam_x
        };
        let rotation: Matrix3<f64> = info.lidar_to_sensor.fixed_view::<3, 3>(0, 0).into();
        let translation: Vector3<f64> = info.lidar_to_sensor.fixed_view::<3, 1>(0, 3).into();
        const MM: f64 = 1e-3;

        // A pixel's offset (R o + t) with o = (cos e bx, sin e bx, bz) - bd d is the
        // column's (R (cos e bx, sin e bx, bz) + t) minus bd times its direction R d.
        let column_offset = (0..w)
            .map(|col| {
                let encoder = TAU - col as f64 * TAU / w as f64;
                let c = Vector3::new(encoder.cos() * beam_x, encoder.sin() * beam_x, beam_z);
                let o = (rotation * c + translation) * MM;
                [o.x as f32, o.y as f32, o.z as f32]
            })
            .collect();
        let mut direction = vec![[0.0; 3]; w * h];
        for row in 0..h {
            let azimuth = -info.beam_azimuth_deg[row].to_radians();
            let altitude = info.beam_altitude_deg[row].to_radians();
            for col in 0..w {
                let encoder = TAU - col as f64 * TAU / w as f64;
                let d = Vector3::new(
                    (encoder + azimuth).cos() * altitude.cos(),
                    (encoder + azimuth).sin() * altitude.cos(),
                    altitude.sin(),
                );
                let d = rotation * d * MM;
                direction[row * w + col] = [d.x as f32, d.y as f32, d.z as f32];
            }
        }
        let shift = info
            .pixel_shift_by_row
            .iter()
            .map(|s| s.rem_euclid(w as i32) as usize)
            .collect();
        Self {
            width: w,
            height: h,
            direction,
            column_offset,
            beam_distance_mm: beam_distance as f32,
            shift,
        }
    }

    pub fn points(&self) -> usize {
        self.width * self.height
    }

    /// Index in the destaggered cloud of staggered pixel (row, col).
    pub fn destaggered_index(&self, row: usize, col: usize) -> usize {
        row * self.width + (col + self.shift[row]) % self.width
    }

    /// The destaggered cloud's slots of staggered row `row` (`out` is `points()`
    /// long) as two straight runs: destaggering is a rotation of the row (column
    /// `col` lands at `col + shift`), so staggered columns `..w - shift` fill the
    /// first run and the rest the second.
    pub fn destaggered_runs<'a, T>(
        &self,
        row: usize,
        out: &'a mut [T],
    ) -> (&'a mut [T], &'a mut [T]) {
        let base = row * self.width;
        let (wrapped, straight) = out[base..base + self.width].split_at_mut(self.shift[row]);
        (straight, wrapped)
    }

    /// The same slots one by one, in staggered column order.
    pub fn destaggered_row<'a, T>(
        &self,
        row: usize,
        out: &'a mut [T],
    ) -> impl Iterator<Item = &'a mut T> {
        let (straight, wrapped) = self.destaggered_runs(row, out);
        straight.iter_mut().chain(wrapped.iter_mut())
    }

    /// Writes the organised, destaggered cloud of `frame` into `out` (`points()` long):
    /// metres in the sensor frame, NaN where there is no return, the column did not
    /// arrive or the sensor marked it invalid.
    pub fn project(&self, frame: &Frame, intensity: Intensity, out: &mut [PointXYZI]) {
        assert_eq!(out.len(), self.points(), "output size");
        assert_eq!(
            (frame.width, frame.height),
            (self.width, self.height),
            "frame size"
        );
        let w = self.width;
        let source = match intensity {
            Intensity::Reflectivity => &frame.reflectivity,
            Intensity::Signal => &frame.signal,
            Intensity::NearIr => &frame.near_ir,
        };
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, checked just above.
            unsafe { self.project_rows_avx2(frame, source, out) };
        } else {
            self.project_rows(frame, source, out);
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.project_rows(frame, source, out);
        let nan = f32::NAN;
        // Columns that are missing or marked invalid by the sensor (rare) have no returns.
        for col in (0..w).filter(|&c| !frame.valid[c]) {
            for row in 0..self.height {
                out[self.destaggered_index(row, col)] = PointXYZI::new(nan, nan, nan, 0.0);
            }
        }
    }

    /// `project_rows` with 256-bit vectors, bit for bit the same points (the same IEEE
    /// operations, no fused multiply-add). With it and the straight runs, projecting
    /// a 2048x128 frame in `cargo bench --bench ouster` went from 0.55 to 0.41 ms
    /// (medians of three runs side by side; the straight runs alone: 0.47 ms).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn project_rows_avx2(&self, frame: &Frame, source: &[u16], out: &mut [PointXYZI]) {
        self.project_rows(frame, source, out);
    }

    /// Every row as its two straight runs of the destaggered cloud
    /// (`destaggered_runs`), so the compiler can vectorise the loop over a run.
    #[inline(always)]
    fn project_rows(&self, frame: &Frame, source: &[u16], out: &mut [PointXYZI]) {
        let w = self.width;
        for row in 0..self.height {
            let (straight, wrapped) = self.destaggered_runs(row, out);
            let k = straight.len();
            let pixels = row * w..(row + 1) * w;
            let (ranges, values) = (&frame.range_mm[pixels.clone()], &source[pixels.clone()]);
            let directions = &self.direction[pixels];
            let offsets = &self.column_offset;
            self.project_run(
                straight,
                &ranges[..k],
                &values[..k],
                &directions[..k],
                &offsets[..k],
            );
            self.project_run(
                wrapped,
                &ranges[k..],
                &values[k..],
                &directions[k..],
                &offsets[k..],
            );
        }
    }

    /// One run of pixels of a row into as many points.
    #[inline(always)]
    fn project_run(
        &self,
        out: &mut [PointXYZI],
        ranges: &[u32],
        values: &[u16],
        directions: &[[f32; 3]],
        offsets: &[[f32; 3]],
    ) {
        let n = out.len();
        // Equal lengths up front, so the loop below has no bounds checks.
        let (ranges, values, directions, offsets) =
            (&ranges[..n], &values[..n], &directions[..n], &offsets[..n]);
        let nan = f32::NAN;
        for i in 0..n {
            let (r, d, o) = (ranges[i], directions[i], offsets[i]);
            // Plain multiply-add: f32::mul_add is a libm call without an FMA
            // target feature, and took projection from 0.5 to 3 ms a frame.
            let rf = r as f32 - self.beam_distance_mm;
            let p = PointXYZI::new(
                rf * d[0] + o[0],
                rf * d[1] + o[1],
                rf * d[2] + o[2],
                f32::from(values[i]),
            );
            out[i] = if r == 0 {
                PointXYZI::new(nan, nan, nan, 0.0)
            } else {
                p
            };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::packet::LidarProfile;
    use super::*;

    fn info(w: usize, h: usize) -> SensorInfo {
        SensorInfo {
            prod_line: "t".into(),
            prod_sn: "1".into(),
            firmware: "t".into(),
            init_id: 0,
            lidar_mode: format!("{w}x10"),
            frame_rate_hz: 10.0,
            profile: LidarProfile::Rng19Rfl8Sig16Nir16,
            columns_per_frame: w,
            columns_per_packet: 16,
            pixels_per_column: h,
            column_window: (0, w - 1),
            pixel_shift_by_row: (0..h as i32).map(|r| r % 4 * 3).collect(),
            beam_altitude_deg: (0..h).map(|r| 10.0 - r as f64).collect(),
            beam_azimuth_deg: vec![0.0; h],
            beam_to_lidar: nalgebra::Matrix4::identity(),
            lidar_to_sensor: nalgebra::Matrix4::identity(),
            udp_port_lidar: None,
        }
    }

    #[test]
    fn column_zero_looks_forward_and_columns_turn_clockwise() {
        let info = info(512, 8);
        let lut = XyzLut::new(&info);
        let mut frame = Frame::new(512, 8, 512);
        frame.valid.fill(true);
        frame.range_mm.fill(10_000);
        let mut cloud = vec![PointXYZI::default(); lut.points()];
        lut.project(&frame, Intensity::Reflectivity, &mut cloud);
        // Row 0 (altitude 10 deg), no shift: column 0 at +x, column 128 (a quarter
        // turn later) at -y, as the sensor spins clockwise seen from above.
        let p = cloud[0];
        assert!(
            (p.x - 10.0 * 10f32.to_radians().cos()).abs() < 1e-4,
            "{p:?}"
        );
        assert!(p.y.abs() < 1e-4 && (p.z - 10.0 * 10f32.to_radians().sin()).abs() < 1e-4);
        let q = cloud[128];
        assert!(q.x.abs() < 1e-3 && q.y < -9.8, "{q:?}");
    }

    #[test]
    fn points_follow_the_vendor_formula_with_beam_offset_and_a_mounting_transform() {
        // An OS-0-128's beam origin (15.806 mm out, 0 up) and lidar-to-sensor transform
        // (turned half a revolution, 36.18 mm up), with the beams spread in azimuth.
        let (w, h) = (1024, 16);
        let mut info = info(w, h);
        info.beam_azimuth_deg = (0..h).map(|r| 1.5 - 0.4 * r as f64).collect();
        info.beam_to_lidar[(0, 3)] = 15.806;
        info.beam_to_lidar[(2, 3)] = 2.5;
        info.lidar_to_sensor = nalgebra::Matrix4::new(
            -1.0, 0.0, 0.0, 0.0, //
            0.0, -1.0, 0.0, 0.0, //
            0.0, 0.0, 1.0, 36.18, //
            0.0, 0.0, 0.0, 1.0,
        );
        let lut = XyzLut::new(&info);
        let mut frame = Frame::new(w, h, w);
        frame.valid.fill(true);
        for (i, r) in frame.range_mm.iter_mut().enumerate() {
            *r = 300 + (i as u32 * 7919) % 120_000;
        }
        let mut cloud = vec![PointXYZI::default(); lut.points()];
        lut.project(&frame, Intensity::Reflectivity, &mut cloud);

        // ouster-sdk's make_xyz_lut, per pixel in f64.
        let (bx, bz) = (15.806, 2.5);
        let n = f64::hypot(bx, bz);
        let m = info.lidar_to_sensor;
        let mut worst = 0.0f64;
        for row in 0..h {
            for col in 0..w {
                let encoder = TAU - col as f64 * TAU / w as f64;
                let azimuth = -info.beam_azimuth_deg[row].to_radians();
                let altitude = info.beam_altitude_deg[row].to_radians();
                let d = Vector3::new(
                    (encoder + azimuth).cos() * altitude.cos(),
                    (encoder + azimuth).sin() * altitude.cos(),
                    altitude.sin(),
                );
                let o = Vector3::new(
                    encoder.cos() * bx - d.x * n,
                    encoder.sin() * bx - d.y * n,
                    -d.z * n + bz,
                );
                let r = f64::from(frame.range_mm[row * w + col]);
                let lidar = d * r + o;
                let sensor = m.fixed_view::<3, 3>(0, 0) * lidar + m.fixed_view::<3, 1>(0, 3);
                let expected = sensor * 1e-3;
                let p = cloud[lut.destaggered_index(row, col)];
                let got = Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
                worst = worst.max((got - expected).norm());
            }
        }
        // f32 resolves 120 m to about 8 um.
        assert!(
            worst < 5e-5,
            "worst point {worst} m from the vendor formula"
        );
    }

    #[test]
    fn vector_and_plain_projections_give_the_same_points() {
        // `project` takes the AVX2 path on any CPU of the last decade (this one's).
        #[cfg(target_arch = "x86_64")]
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 here: project compared with itself");
        }
        let info = info(1024, 32);
        let lut = XyzLut::new(&info);
        let mut frame = Frame::new(1024, 32, 1024);
        frame.valid.fill(true);
        for (i, (r, v)) in frame
            .range_mm
            .iter_mut()
            .zip(&mut frame.reflectivity)
            .enumerate()
        {
            *r = if i % 11 == 0 {
                0
            } else {
                300 + (i as u32 * 7919) % 120_000
            };
            *v = (i % 256) as u16;
        }
        let mut plain = vec![PointXYZI::default(); lut.points()];
        lut.project_rows(&frame, &frame.reflectivity, &mut plain);
        let mut cloud = vec![PointXYZI::default(); lut.points()];
        lut.project(&frame, Intensity::Reflectivity, &mut cloud);
        let bits = |p: &PointXYZI| [p.x, p.y, p.z, p.intensity].map(f32::to_bits);
        for (i, (a, b)) in plain.iter().zip(&cloud).enumerate() {
            assert_eq!(bits(a), bits(b), "point {i}");
        }
        assert_eq!(
            plain.iter().filter(|p| !p.is_finite()).count(),
            32 * 1024 / 11 + 1
        );
    }

    #[test]
    fn destaggering_moves_each_row_by_its_shift_and_missing_is_nan() {
        let info = info(512, 8);
        let lut = XyzLut::new(&info);
        let mut frame = Frame::new(512, 8, 512);
        frame.valid.fill(true);
        // Only staggered column 0 has returns.
        for row in 0..8 {
            frame.range_mm[row * 512] = 5_000;
        }
        let mut cloud = vec![PointXYZI::default(); lut.points()];
        lut.project(&frame, Intensity::Reflectivity, &mut cloud);
        for row in 0..8 {
            let shift = row % 4 * 3;
            for col in 0..512 {
                let p = cloud[row * 512 + col];
                assert_eq!(p.is_finite(), col == shift, "row {row} col {col}");
            }
        }
    }
}
