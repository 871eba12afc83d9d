//! Frames from packets. UDP delivers packets lost, twice, late or out of order, and a
//! sensor may restart mid-frame; the assembler counts each case and never lets the
//! columns of two frames mix: a frame is handed out once, either complete or marked
//! with the columns it lacks (zero there, as ouster-sdk leaves them).

use super::packet::{decode_pixel, Field, LidarProfile, PacketError, PacketFormat, Pixel};
use super::SensorInfo;

/// The most columns one packet may carry (sensors send 16).
pub const MAX_COLUMNS_PER_PACKET: usize = 64;

/// Packets of a frame already handed out may still arrive this many frames later;
/// a larger step back in the frame id is a restart of the counter, not a late packet.
const LATE_FRAMES: i16 = 2;

/// One rotation, in the sensor's staggered layout: `height` rows (beam 0 on top) of
/// `width` columns indexed by measurement id, row-major, as ouster-sdk's LidarScan.
#[derive(Debug, Clone)]
pub struct Frame {
    pub frame_id: u16,
    pub init_id: u32,
    pub width: usize,
    pub height: usize,
    pub range_mm: Vec<u32>,
    pub reflectivity: Vec<u16>,
    pub signal: Vec<u16>,
    pub near_ir: Vec<u16>,
    /// Per column: sensor timestamp (ns), measurement id and status word.
    pub timestamp: Vec<u64>,
    pub measurement_id: Vec<u16>,
    pub status: Vec<u32>,
    /// Per column: whether it arrived and the sensor marked it valid.
    pub valid: Vec<bool>,
    received: Vec<bool>,
    columns_received: usize,
    columns_expected: usize,
}

impl Frame {
    pub fn new(width: usize, height: usize, columns_expected: usize) -> Self {
        let n = width * height;
        Self {
            frame_id: 0,
            init_id: 0,
            width,
            height,
            range_mm: vec![0; n],
            reflectivity: vec![0; n],
            signal: vec![0; n],
            near_ir: vec![0; n],
            timestamp: vec![0; width],
            measurement_id: vec![0; width],
            status: vec![0; width],
            valid: vec![false; width],
            received: vec![false; width],
            columns_received: 0,
            columns_expected,
        }
    }

    pub fn is_complete(&self) -> bool {
        self.columns_received >= self.columns_expected
    }

    /// Columns of the sensor's window that did not arrive.
    pub fn missing_columns(&self) -> usize {
        self.columns_expected.saturating_sub(self.columns_received)
    }

    pub fn received(&self, column: usize) -> bool {
        self.received[column]
    }

    /// The earliest and latest column timestamps that arrived (sensor clock, ns).
    pub fn time_span_ns(&self) -> Option<(u64, u64)> {
        let mut span: Option<(u64, u64)> = None;
        for (c, t) in self.timestamp.iter().enumerate() {
            if self.received[c] {
                span = Some(span.map_or((*t, *t), |(a, b)| (a.min(*t), b.max(*t))));
            }
        }
        span
    }

    fn start(&mut self, frame_id: u16, init_id: u32) {
        self.frame_id = frame_id;
        self.init_id = init_id;
        self.received.fill(false);
        self.columns_received = 0;
    }

    /// Zeroes what a missing column still holds from an earlier frame.
    fn clear_missing(&mut self) {
        for c in 0..self.width {
            if self.received[c] {
                continue;
            }
            self.timestamp[c] = 0;
            self.measurement_id[c] = 0;
            self.status[c] = 0;
            self.valid[c] = false;
            for row in 0..self.height {
                let i = row * self.width + c;
                self.range_mm[i] = 0;
                self.reflectivity[i] = 0;
                self.signal[i] = 0;
                self.near_ir[i] = 0;
            }
        }
    }
}

/// What the assembler has seen since it started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct AssemblyStats {
    pub packets: u64,
    /// Wrong size or type: not a lidar packet of this sensor's configuration.
    pub bad_packets: u64,
    pub frames: u64,
    pub incomplete_frames: u64,
    pub missing_columns: u64,
    pub duplicate_columns: u64,
    /// Packets whose columns came before ones already received in the same frame.
    pub out_of_order_packets: u64,
    /// Packets of a frame already handed out (dropped).
    pub late_packets: u64,
    /// Frame ids skipped entirely (whole frames lost).
    pub lost_frames: u64,
    /// A new init id (eUDP): the sensor re-initialised.
    pub restarts: u64,
    /// Frames dropped unfinished because the sensor restarted in the middle of them.
    pub torn_frames: u64,
    /// Columns with a measurement id outside the frame or the column window.
    pub bad_columns: u64,
    /// Columns the sensor itself marked invalid (kept, but projected as no return).
    pub invalid_columns: u64,
}

/// Collects packets into frames. Allocation-free after construction.
#[derive(Debug)]
pub struct FrameAssembler {
    format: PacketFormat,
    info: SensorInfo,
    frame: Frame,
    /// Whether `frame` holds a started, not yet handed-out frame.
    active: bool,
    highest_column: Option<u16>,
    last_done: Option<(u32, u16)>,
    /// Whether reflectivity, signal and near-IR are decoded (range always is).
    fields: [bool; 3],
    pub stats: AssemblyStats,
}

impl FrameAssembler {
    /// Decodes every field.
    pub fn new(info: &SensorInfo) -> Self {
        Self::with_fields(info, &[Field::Reflectivity, Field::Signal, Field::NearIr])
    }

    /// Decodes the range and `fields` only (the others stay zero): a driver that
    /// publishes one intensity saves half the work.
    pub fn with_fields(info: &SensorInfo, fields: &[Field]) -> Self {
        let mut assembler = Self {
            fields: [false; 3],
            format: PacketFormat::for_sensor(info),
            frame: Frame::new(
                info.columns_per_frame,
                info.pixels_per_column,
                info.columns_in_window(),
            ),
            info: info.clone(),
            active: false,
            highest_column: None,
            last_done: None,
            stats: AssemblyStats::default(),
        };
        assembler.set_fields(fields);
        assembler
    }

    /// Decodes the range and `fields` from the next packet on (a stage learns that
    /// a consumer wants every field only once its ports are open).
    pub fn set_fields(&mut self, fields: &[Field]) {
        self.fields =
            [Field::Reflectivity, Field::Signal, Field::NearIr].map(|f| fields.contains(&f));
    }

    pub fn format(&self) -> &PacketFormat {
        &self.format
    }

    /// Whether a started frame is waiting for more packets.
    pub fn pending(&self) -> bool {
        self.active
    }

    /// Adds one UDP payload; `emit` gets every frame this packet finishes (the one it
    /// completes, or the previous one when it starts a newer frame).
    pub fn push(&mut self, buf: &[u8], emit: &mut dyn FnMut(&Frame)) -> Result<(), PacketError> {
        // A copy (a few sizes), so the packet does not borrow the assembler.
        let format = self.format;
        let packet = match format.parse(buf) {
            Ok(p) => p,
            Err(e) => {
                self.stats.bad_packets += 1;
                return Err(e);
            }
        };
        self.stats.packets += 1;
        let frame_id = packet.frame_id();
        let init_id = packet.init_id().unwrap_or(0);

        if self.active && init_id != self.frame.init_id {
            // Half a frame from before the restart must not be finished with columns
            // from after it.
            self.stats.restarts += 1;
            self.stats.torn_frames += 1;
            self.active = false;
            self.last_done = None;
        } else if !self.active && self.last_done.is_some_and(|(init, _)| init != init_id) {
            self.stats.restarts += 1;
            self.last_done = None;
        }

        if self.active {
            let step = frame_id.wrapping_sub(self.frame.frame_id) as i16;
            if (-LATE_FRAMES..0).contains(&step) {
                self.stats.late_packets += 1;
                return Ok(());
            }
            if step != 0 {
                self.stats.lost_frames += step.max(1) as u64 - 1;
                self.finish(emit);
            }
        } else if let Some((_, done)) = self.last_done {
            let step = frame_id.wrapping_sub(done) as i16;
            if (-LATE_FRAMES..=0).contains(&step) {
                self.stats.late_packets += 1;
                return Ok(());
            }
            self.stats.lost_frames += step.max(1) as u64 - 1;
        }
        if !self.active {
            self.frame.start(frame_id, init_id);
            self.highest_column = None;
            self.active = true;
        }

        let (width, frame) = (self.frame.width, &mut self.frame);
        let mut out_of_order = false;
        // Headers first; then the pixels row by row across the packet's columns, so
        // each row of the images is written in one run (the SDK's blocked copy).
        let mut accepted = [(&[][..], 0usize); MAX_COLUMNS_PER_PACKET];
        let mut n = 0;
        for column in packet.columns() {
            let m = column.measurement_id();
            let c = m as usize;
            if c >= width || !self.info.in_window(c) {
                self.stats.bad_columns += 1;
                continue;
            }
            if frame.received[c] {
                self.stats.duplicate_columns += 1;
                continue;
            }
            if self.highest_column.is_some_and(|h| m < h) {
                out_of_order = true;
            }
            self.highest_column = Some(self.highest_column.map_or(m, |h| h.max(m)));
            frame.received[c] = true;
            frame.columns_received += 1;
            frame.timestamp[c] = column.timestamp();
            frame.measurement_id[c] = m;
            frame.status[c] = column.status();
            frame.valid[c] = column.is_valid();
            if !frame.valid[c] {
                self.stats.invalid_columns += 1;
            }
            accepted[n] = (column.pixel_data(), c);
            n += 1;
        }
        let (columns, fields) = (&accepted[..n], self.fields);
        match self.format.profile {
            LidarProfile::Legacy => fill(frame, columns, fields, |b| {
                decode_pixel(LidarProfile::Legacy, b)
            }),
            LidarProfile::Rng19Rfl8Sig16Nir16 => fill(frame, columns, fields, |b| {
                decode_pixel(LidarProfile::Rng19Rfl8Sig16Nir16, b)
            }),
            LidarProfile::Rng19Rfl8Sig16Nir16Dual => fill(frame, columns, fields, |b| {
                decode_pixel(LidarProfile::Rng19Rfl8Sig16Nir16Dual, b)
            }),
            LidarProfile::Rng15Rfl8Nir8 => fill(frame, columns, fields, |b| {
                decode_pixel(LidarProfile::Rng15Rfl8Nir8, b)
            }),
        }
        if out_of_order {
            self.stats.out_of_order_packets += 1;
        }
        if self.frame.is_complete() {
            self.finish(emit);
        }
        Ok(())
    }

    /// Hands out the started frame, if any (end of a recording, or a sensor gone quiet).
    pub fn flush(&mut self, emit: &mut dyn FnMut(&Frame)) {
        if self.active {
            self.finish(emit);
        }
    }

    fn finish(&mut self, emit: &mut dyn FnMut(&Frame)) {
        self.active = false;
        self.stats.frames += 1;
        if !self.frame.is_complete() {
            self.stats.incomplete_frames += 1;
            self.stats.missing_columns += self.frame.missing_columns() as u64;
            self.frame.clear_missing();
        }
        self.last_done = Some((self.frame.init_id, self.frame.frame_id));
        emit(&self.frame);
    }
}

/// Writes the pixels of `columns` (raw pixel data, frame column) into the images.
/// `decode` is one profile's, so the profile is resolved once per packet.
#[inline(always)]
fn fill(
    frame: &mut Frame,
    columns: &[(&[u8], usize)],
    [reflectivity, signal, near_ir]: [bool; 3],
    decode: impl Fn(&[u8]) -> Pixel,
) {
    let w = frame.width;
    let Some(first) = columns.first() else {
        return;
    };
    let pixel_bytes = first.0.len() / frame.height;
    for row in 0..frame.height {
        let at = row * pixel_bytes;
        let base = row * w;
        for &(data, c) in columns {
            let px = decode(&data[at..at + pixel_bytes]);
            let i = base + c;
            frame.range_mm[i] = px.range_mm;
            if reflectivity {
                frame.reflectivity[i] = px.reflectivity;
            }
            if signal {
                frame.signal[i] = px.signal;
            }
            if near_ir {
                frame.near_ir[i] = px.near_ir;
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::super::packet::{ColumnSpec, LidarProfile, PacketWriter, Pixel};
    use super::*;

    const W: usize = 512;
    const H: usize = 16;
    const CPP: usize = 16;

    pub(crate) fn info() -> SensorInfo {
        SensorInfo {
            prod_line: "OS-0-16".into(),
            prod_sn: "1".into(),
            firmware: "test".into(),
            init_id: 7,
            lidar_mode: "512x10".into(),
            frame_rate_hz: 10.0,
            profile: LidarProfile::Rng19Rfl8Sig16Nir16,
            columns_per_frame: W,
            columns_per_packet: CPP,
            pixels_per_column: H,
            column_window: (0, W - 1),
            pixel_shift_by_row: vec![0; H],
            beam_altitude_deg: vec![0.0; H],
            beam_azimuth_deg: vec![0.0; H],
            beam_to_lidar: nalgebra::Matrix4::identity(),
            lidar_to_sensor: nalgebra::Matrix4::identity(),
            udp_port_lidar: None,
        }
    }

    /// The packets of frame `frame_id`, pixel range encoding frame and column.
    pub(crate) fn packets(writer: &PacketWriter, frame_id: u16) -> Vec<Vec<u8>> {
        (0..W / CPP)
            .map(|p| {
                let pixels: Vec<Vec<Pixel>> = (0..CPP)
                    .map(|i| {
                        let c = (p * CPP + i) as u32;
                        vec![
                            Pixel {
                                range_mm: u32::from(frame_id) * 1000 + c,
                                ..Default::default()
                            };
                            H
                        ]
                    })
                    .collect();
                let columns: Vec<ColumnSpec> = (0..CPP)
                    .map(|i| ColumnSpec {
                        timestamp: u64::from(frame_id) * 100_000_000 + (p * CPP + i) as u64,
                        measurement_id: (p * CPP + i) as u16,
                        valid: true,
                        pixels: &pixels[i],
                    })
                    .collect();
                let mut buf = Vec::new();
                writer.write(frame_id, &columns, &mut buf);
                buf
            })
            .collect()
    }

    pub(crate) fn writer(init_id: u32) -> PacketWriter {
        PacketWriter {
            format: PacketFormat::for_sensor(&info()),
            init_id,
            prod_sn: 1,
        }
    }

    /// (frame id, complete, missing columns, whether every received column holds its own frame's data)
    fn run(stream: &[Vec<u8>]) -> (Vec<(u16, bool, usize, bool)>, AssemblyStats) {
        let mut asm = FrameAssembler::new(&info());
        let mut frames = Vec::new();
        let mut emit = |f: &Frame| {
            let own = (0..W).all(|c| {
                !f.received(c) || f.range_mm[c] == u32::from(f.frame_id) * 1000 + c as u32
            });
            let zeroed = (0..W).all(|c| f.received(c) || f.range_mm[c] == 0);
            frames.push((
                f.frame_id,
                f.is_complete(),
                f.missing_columns(),
                own && zeroed,
            ));
        };
        for p in stream {
            asm.push(p, &mut emit).unwrap();
        }
        asm.flush(&mut emit);
        (frames, asm.stats)
    }

    /// Every lidar profile at every column count and beam count the sensors have:
    /// a frame written as packets comes out of the assembler as the image it was
    /// written from, and projects to points at its ranges.
    #[test]
    fn every_profile_mode_and_beam_count_decodes_to_its_image() {
        use super::super::encode::{frame_packets, plain_sensor};
        use super::super::{Intensity, XyzLut};
        use crate::msg::PointXYZI;
        for profile in LidarProfile::ALL {
            for columns in [512, 1024, 2048] {
                for beams in [32, 64, 128] {
                    let case = format!("{profile} {columns}x{beams}");
                    let info = plain_sensor(profile, columns, beams);
                    // Multiples of 8 mm (RNG15's unit) from 1 m to 200 m, none alike
                    // in a row or a column.
                    let ranges: Vec<u32> = (0..columns * beams)
                        .map(|i| 1000 + 8 * ((i as u32 * 7919) % 24_875))
                        .collect();
                    let mut asm = FrameAssembler::new(&info);
                    let mut frames = Vec::new();
                    for p in frame_packets(&info, 3, 0, &ranges) {
                        asm.push(&p, &mut |f| frames.push(f.clone())).unwrap();
                    }
                    assert_eq!(frames.len(), 1, "{case}");
                    let f = &frames[0];
                    assert!(f.is_complete() && f.valid.iter().all(|&v| v), "{case}");
                    assert_eq!(f.range_mm, ranges, "{case}");
                    let reflectivity: Vec<u16> =
                        ranges.iter().map(|r| (r / 100 % 256) as u16).collect();
                    assert_eq!(f.reflectivity, reflectivity, "{case}");

                    let lut = XyzLut::new(&info);
                    let mut cloud = vec![PointXYZI::default(); lut.points()];
                    lut.project(f, Intensity::Reflectivity, &mut cloud);
                    for (i, (p, r)) in cloud.iter().zip(&ranges).enumerate() {
                        let norm = (p.x * p.x + p.y * p.y + p.z * p.z).sqrt();
                        let r = *r as f32 / 1000.0;
                        assert!(
                            (norm - r).abs() < 1e-4 * r,
                            "{case} pixel {i}: {norm} m, not {r}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn in_order_frames_are_complete_at_their_last_packet() {
        let w = writer(7);
        let stream: Vec<_> = [10, 11, 12].iter().flat_map(|f| packets(&w, *f)).collect();
        let (frames, stats) = run(&stream);
        assert_eq!(
            frames,
            vec![
                (10, true, 0, true),
                (11, true, 0, true),
                (12, true, 0, true)
            ]
        );
        assert_eq!(stats.frames, 3);
        assert_eq!(
            stats.incomplete_frames + stats.lost_frames + stats.late_packets,
            0
        );
    }

    #[test]
    fn dropped_duplicated_and_reordered_packets_are_counted() {
        let w = writer(7);
        let mut a = packets(&w, 10);
        a.remove(3); // one packet (16 columns) lost
        let dup = a[5].clone();
        a.insert(6, dup);
        a.swap(8, 9);
        let mut stream = a;
        let b = packets(&w, 11);
        stream.extend(b);
        let (frames, stats) = run(&stream);
        assert_eq!(frames, vec![(10, false, 16, true), (11, true, 0, true)]);
        assert_eq!(stats.missing_columns, 16);
        assert_eq!(stats.duplicate_columns, 16);
        assert_eq!(stats.out_of_order_packets, 1);
        assert_eq!(stats.incomplete_frames, 1);
    }

    #[test]
    fn late_packet_of_a_finished_frame_is_dropped_not_mixed_in() {
        let w = writer(7);
        let a = packets(&w, 10);
        let b = packets(&w, 11);
        let mut stream: Vec<_> = a[..a.len() - 1].to_vec();
        stream.push(b[0].clone()); // frame 11 starts: 10 is handed out incomplete
        stream.push(a[a.len() - 1].clone()); // 10's last packet, late
        stream.extend(b[1..].iter().cloned());
        let (frames, stats) = run(&stream);
        assert_eq!(frames, vec![(10, false, 16, true), (11, true, 0, true)]);
        assert_eq!(stats.late_packets, 1);
    }

    #[test]
    fn frame_id_rollover_and_lost_frames() {
        let w = writer(7);
        let stream: Vec<_> = [65534, 65535, 0, 3]
            .iter()
            .flat_map(|f| packets(&w, *f))
            .collect();
        let (frames, stats) = run(&stream);
        let ids: Vec<_> = frames.iter().map(|f| (f.0, f.1)).collect();
        assert_eq!(
            ids,
            vec![(65534, true), (65535, true), (0, true), (3, true)]
        );
        assert_eq!(stats.lost_frames, 2);
        assert_eq!(stats.late_packets, 0);
    }

    #[test]
    fn restart_mid_frame_drops_the_torn_frame() {
        let before = writer(7);
        let after = writer(8);
        let a = packets(&before, 500);
        let mut stream: Vec<_> = a[..10].to_vec();
        // The sensor restarts: a new init id, frame counter from 0.
        stream.extend(packets(&after, 0));
        let (frames, stats) = run(&stream);
        assert_eq!(frames, vec![(0, true, 0, true)]);
        assert_eq!(stats.restarts, 1);
        assert_eq!(stats.torn_frames, 1);
    }

    #[test]
    fn garbage_is_an_error_and_counted() {
        let mut asm = FrameAssembler::new(&info());
        let mut n = 0;
        assert!(asm.push(&[1, 2, 3], &mut |_| n += 1).is_err());
        assert_eq!(asm.stats.bad_packets, 1);
        assert_eq!(n, 0);
    }
}
