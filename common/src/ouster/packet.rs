//! Ouster lidar packets: where each column and pixel field sits for each UDP lidar
//! profile (the sensor's firmware user manual, "Lidar Data Format"). A packet is
//! `columns_per_packet` measurement blocks; eUDP profiles add a 32-byte packet header
//! (packet type, frame id, init id, serial) and a 32-byte footer, the legacy one a
//! per-column frame id, encoder count and status word instead.

use core::fmt;
use core::str::FromStr;

/// The UDP lidar profile (`udp_profile_lidar` in the metadata).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LidarProfile {
    Legacy,
    /// Single return: 19-bit range, 8-bit reflectivity, 16-bit signal and NIR.
    Rng19Rfl8Sig16Nir16,
    /// Dual return; the second return is not decoded.
    Rng19Rfl8Sig16Nir16Dual,
    /// Low data rate: 15-bit range in units of 8 mm, 8-bit reflectivity and NIR.
    Rng15Rfl8Nir8,
}

impl LidarProfile {
    pub const ALL: [LidarProfile; 4] = [
        LidarProfile::Legacy,
        LidarProfile::Rng19Rfl8Sig16Nir16,
        LidarProfile::Rng19Rfl8Sig16Nir16Dual,
        LidarProfile::Rng15Rfl8Nir8,
    ];

    pub fn name(self) -> &'static str {
        match self {
            LidarProfile::Legacy => "LEGACY",
            LidarProfile::Rng19Rfl8Sig16Nir16 => "RNG19_RFL8_SIG16_NIR16",
            LidarProfile::Rng19Rfl8Sig16Nir16Dual => "RNG19_RFL8_SIG16_NIR16_DUAL",
            LidarProfile::Rng15Rfl8Nir8 => "RNG15_RFL8_NIR8",
        }
    }

    /// Bytes of one pixel (channel data block).
    pub fn pixel_bytes(self) -> usize {
        match self {
            LidarProfile::Legacy | LidarProfile::Rng19Rfl8Sig16Nir16 => 12,
            LidarProfile::Rng19Rfl8Sig16Nir16Dual => 16,
            LidarProfile::Rng15Rfl8Nir8 => 4,
        }
    }

    /// Bytes per pixel of the image ouster-sdk keeps for a field (its digests hash
    /// these), or `None` when the profile does not carry the field.
    pub fn field_bytes(self, field: Field) -> Option<usize> {
        match (self, field) {
            (_, Field::Range) => Some(4),
            (LidarProfile::Legacy, Field::Reflectivity) => Some(2),
            (_, Field::Reflectivity) => Some(1),
            (LidarProfile::Rng15Rfl8Nir8, Field::Signal) => None,
            (_, Field::Signal | Field::NearIr) => Some(2),
        }
    }

    fn is_legacy(self) -> bool {
        self == LidarProfile::Legacy
    }
}

impl fmt::Display for LidarProfile {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for LidarProfile {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        LidarProfile::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| {
                let names: Vec<_> = LidarProfile::ALL.iter().map(|p| p.name()).collect();
                format!(
                    "unsupported lidar profile `{s}` (supported: {})",
                    names.join(", ")
                )
            })
    }
}

/// The per-pixel measurements pylonloc keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// mm
    Range,
    Reflectivity,
    Signal,
    NearIr,
}

/// One pixel decoded (fields the profile lacks are 0).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Pixel {
    pub range_mm: u32,
    pub reflectivity: u16,
    pub signal: u16,
    pub near_ir: u16,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    #[error("{got} bytes where a {profile} lidar packet of {columns}x{pixels} has {expected}")]
    Size {
        got: usize,
        expected: usize,
        profile: LidarProfile,
        columns: usize,
        pixels: usize,
    },
    #[error("packet type {0:#06x} is not a lidar packet (0x0001)")]
    PacketType(u16),
}

/// Sizes and offsets of one sensor configuration's lidar packets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PacketFormat {
    pub profile: LidarProfile,
    pub columns_per_packet: usize,
    pub pixels_per_column: usize,
    header_bytes: usize,
    column_header_bytes: usize,
    column_bytes: usize,
    pub packet_bytes: usize,
}

impl PacketFormat {
    pub fn new(profile: LidarProfile, pixels_per_column: usize, columns_per_packet: usize) -> Self {
        let legacy = profile.is_legacy();
        let header_bytes = if legacy { 0 } else { 32 };
        let footer_bytes = if legacy { 0 } else { 32 };
        let column_header_bytes = if legacy { 16 } else { 12 };
        let column_footer_bytes = if legacy { 4 } else { 0 };
        let column_bytes =
            column_header_bytes + pixels_per_column * profile.pixel_bytes() + column_footer_bytes;
        Self {
            profile,
            columns_per_packet,
            pixels_per_column,
            header_bytes,
            column_header_bytes,
            column_bytes,
            packet_bytes: header_bytes + columns_per_packet * column_bytes + footer_bytes,
        }
    }

    pub fn for_sensor(info: &super::SensorInfo) -> Self {
        Self::new(
            info.profile,
            info.pixels_per_column,
            info.columns_per_packet,
        )
    }

    /// Checks size and type; the fields are read lazily from `buf`.
    pub fn parse<'a>(&'a self, buf: &'a [u8]) -> Result<LidarPacket<'a>, PacketError> {
        if buf.len() != self.packet_bytes {
            return Err(PacketError::Size {
                got: buf.len(),
                expected: self.packet_bytes,
                profile: self.profile,
                columns: self.columns_per_packet,
                pixels: self.pixels_per_column,
            });
        }
        if !self.profile.is_legacy() {
            let packet_type = le_u16(buf, 0);
            if packet_type != 1 {
                return Err(PacketError::PacketType(packet_type));
            }
        }
        Ok(LidarPacket { format: self, buf })
    }
}

#[derive(Debug, Clone, Copy)]
pub struct LidarPacket<'a> {
    format: &'a PacketFormat,
    buf: &'a [u8],
}

impl<'a> LidarPacket<'a> {
    /// The frame (rotation) counter, 16 bits, wrapping.
    pub fn frame_id(&self) -> u16 {
        if self.format.profile.is_legacy() {
            self.column(0).legacy_frame_id()
        } else {
            le_u16(self.buf, 2)
        }
    }

    /// Changes whenever the sensor re-initialises; legacy packets do not carry it.
    pub fn init_id(&self) -> Option<u32> {
        (!self.format.profile.is_legacy()).then(|| le_u32(self.buf, 4) & 0x00ff_ffff)
    }

    pub fn prod_sn(&self) -> Option<u64> {
        (!self.format.profile.is_legacy()).then(|| {
            let mut b = [0u8; 8];
            b[..5].copy_from_slice(&self.buf[7..12]);
            u64::from_le_bytes(b)
        })
    }

    pub fn columns(&self) -> impl Iterator<Item = Column<'a>> + 'a {
        let (format, buf) = (self.format, self.buf);
        (0..format.columns_per_packet).map(move |i| Column::at(format, buf, i))
    }

    pub fn column(&self, i: usize) -> Column<'a> {
        Column::at(self.format, self.buf, i)
    }
}

/// One measurement block: a column header and `pixels_per_column` pixels.
#[derive(Debug, Clone, Copy)]
pub struct Column<'a> {
    profile: LidarProfile,
    header: &'a [u8],
    pixels: &'a [u8],
    status_word: u32,
}

impl<'a> Column<'a> {
    fn at(format: &PacketFormat, buf: &'a [u8], i: usize) -> Self {
        let start = format.header_bytes + i * format.column_bytes;
        let block = &buf[start..start + format.column_bytes];
        let (header, rest) = block.split_at(format.column_header_bytes);
        let pixel_bytes = format.pixels_per_column * format.profile.pixel_bytes();
        let status_word = if format.profile.is_legacy() {
            le_u32(rest, pixel_bytes)
        } else {
            u32::from(le_u16(header, 10))
        };
        Self {
            profile: format.profile,
            header,
            pixels: &rest[..pixel_bytes],
            status_word,
        }
    }

    /// ns, on the sensor clock (internal oscillator, PTP or sync pulse as configured).
    pub fn timestamp(&self) -> u64 {
        le_u64(self.header, 0)
    }

    /// The column's index within the frame, 0..columns_per_frame.
    pub fn measurement_id(&self) -> u16 {
        le_u16(self.header, 8)
    }

    /// Legacy: all ones when valid. eUDP: bit 0 set when valid.
    pub fn status(&self) -> u32 {
        self.status_word
    }

    pub fn is_valid(&self) -> bool {
        if self.profile.is_legacy() {
            self.status_word == 0xffff_ffff
        } else {
            self.status_word & 1 == 1
        }
    }

    /// Legacy only (0 otherwise), 90,112 ticks per revolution.
    pub fn encoder_count(&self) -> u32 {
        if self.profile.is_legacy() {
            le_u32(self.header, 12)
        } else {
            0
        }
    }

    fn legacy_frame_id(&self) -> u16 {
        le_u16(self.header, 10)
    }

    /// The column's raw pixel blocks, `profile.pixel_bytes()` each, beam 0 first.
    pub fn pixel_data(&self) -> &'a [u8] {
        self.pixels
    }

    /// Decodes every pixel of the column in order (beam 0 first).
    pub fn pixels(&self) -> impl Iterator<Item = Pixel> + 'a {
        let profile = self.profile;
        self.pixels
            .chunks_exact(profile.pixel_bytes())
            .map(move |b| decode_pixel(profile, b))
    }
}

/// One raw pixel block of `profile`. Field positions per profile: firmware user
/// manual, "Lidar Data Packet Format".
#[inline(always)]
pub fn decode_pixel(profile: LidarProfile, b: &[u8]) -> Pixel {
    match profile {
        LidarProfile::Legacy => Pixel {
            range_mm: le_u32(b, 0) & 0x000f_ffff,
            reflectivity: le_u16(b, 4),
            signal: le_u16(b, 6),
            near_ir: le_u16(b, 8),
        },
        LidarProfile::Rng19Rfl8Sig16Nir16 => Pixel {
            range_mm: le_u32(b, 0) & 0x0007_ffff,
            reflectivity: u16::from(b[4]),
            signal: le_u16(b, 6),
            near_ir: le_u16(b, 8),
        },
        LidarProfile::Rng19Rfl8Sig16Nir16Dual => Pixel {
            range_mm: le_u32(b, 0) & 0x0007_ffff,
            reflectivity: u16::from(b[3]),
            signal: le_u16(b, 8),
            near_ir: le_u16(b, 12),
        },
        // The SDK scales the 8-bit NIR by 16 so it compares with the 16-bit profiles.
        LidarProfile::Rng15Rfl8Nir8 => Pixel {
            range_mm: u32::from(le_u16(b, 0) & 0x7fff) << 3,
            reflectivity: u16::from(b[2]),
            signal: 0,
            near_ir: u16::from(b[3]) << 4,
        },
    }
}

#[inline]
fn le_u16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

#[inline]
fn le_u32(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

#[inline]
fn le_u64(b: &[u8], at: usize) -> u64 {
    let mut v = [0u8; 8];
    v.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(v)
}

/// Writes lidar packets in the sensor's layout: for tests, benchmarks and a
/// simulated sensor, so the decoder is exercised on exactly what a sensor sends.
#[derive(Debug, Clone)]
pub struct PacketWriter {
    pub format: PacketFormat,
    pub init_id: u32,
    pub prod_sn: u64,
}

/// One column to write.
#[derive(Debug, Clone, Copy)]
pub struct ColumnSpec<'a> {
    pub timestamp: u64,
    pub measurement_id: u16,
    pub valid: bool,
    pub pixels: &'a [Pixel],
}

impl PacketWriter {
    pub fn write(&self, frame_id: u16, columns: &[ColumnSpec<'_>], out: &mut Vec<u8>) {
        let f = &self.format;
        assert_eq!(columns.len(), f.columns_per_packet, "columns per packet");
        out.clear();
        out.resize(f.packet_bytes, 0);
        let legacy = f.profile.is_legacy();
        if !legacy {
            out[0..2].copy_from_slice(&1u16.to_le_bytes());
            out[2..4].copy_from_slice(&frame_id.to_le_bytes());
            out[4..8].copy_from_slice(&(self.init_id & 0x00ff_ffff).to_le_bytes());
            out[7..12].copy_from_slice(&self.prod_sn.to_le_bytes()[..5]);
        }
        let pb = f.profile.pixel_bytes();
        for (i, c) in columns.iter().enumerate() {
            assert_eq!(c.pixels.len(), f.pixels_per_column, "pixels per column");
            let start = f.header_bytes + i * f.column_bytes;
            let block = &mut out[start..start + f.column_bytes];
            block[0..8].copy_from_slice(&c.timestamp.to_le_bytes());
            block[8..10].copy_from_slice(&c.measurement_id.to_le_bytes());
            let px_start = f.column_header_bytes;
            if legacy {
                block[10..12].copy_from_slice(&frame_id.to_le_bytes());
                let encoder = (u32::from(c.measurement_id) * 90_112) / 2048;
                block[12..16].copy_from_slice(&encoder.to_le_bytes());
                let status: u32 = if c.valid { 0xffff_ffff } else { 0 };
                let at = px_start + f.pixels_per_column * pb;
                block[at..at + 4].copy_from_slice(&status.to_le_bytes());
            } else {
                block[10..12].copy_from_slice(&u16::from(c.valid).to_le_bytes());
            }
            for (p, px) in c.pixels.iter().enumerate() {
                let b = &mut block[px_start + p * pb..px_start + (p + 1) * pb];
                encode_pixel(f.profile, px, b);
            }
        }
    }
}

fn encode_pixel(profile: LidarProfile, px: &Pixel, b: &mut [u8]) {
    match profile {
        LidarProfile::Legacy => {
            b[0..4].copy_from_slice(&(px.range_mm & 0x000f_ffff).to_le_bytes());
            b[4..6].copy_from_slice(&px.reflectivity.to_le_bytes());
            b[6..8].copy_from_slice(&px.signal.to_le_bytes());
            b[8..10].copy_from_slice(&px.near_ir.to_le_bytes());
        }
        LidarProfile::Rng19Rfl8Sig16Nir16 => {
            b[0..4].copy_from_slice(&(px.range_mm & 0x0007_ffff).to_le_bytes());
            b[4] = px.reflectivity as u8;
            b[6..8].copy_from_slice(&px.signal.to_le_bytes());
            b[8..10].copy_from_slice(&px.near_ir.to_le_bytes());
        }
        LidarProfile::Rng19Rfl8Sig16Nir16Dual => {
            b[0..4].copy_from_slice(&(px.range_mm & 0x0007_ffff).to_le_bytes());
            b[3] = px.reflectivity as u8;
            b[8..10].copy_from_slice(&px.signal.to_le_bytes());
            b[12..14].copy_from_slice(&px.near_ir.to_le_bytes());
        }
        LidarProfile::Rng15Rfl8Nir8 => {
            b[0..2].copy_from_slice(&(((px.range_mm >> 3) & 0x7fff) as u16).to_le_bytes());
            b[2] = px.reflectivity as u8;
            b[3] = (px.near_ir >> 4) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packet_sizes_match_the_firmware_manual() {
        // 16 columns x 128 pixels: the real OS-0-128 pcap's 8,448-byte payloads.
        assert_eq!(
            PacketFormat::new(LidarProfile::Rng15Rfl8Nir8, 128, 16).packet_bytes,
            8448
        );
        assert_eq!(
            PacketFormat::new(LidarProfile::Legacy, 64, 16).packet_bytes,
            12608
        );
        assert_eq!(
            PacketFormat::new(LidarProfile::Rng19Rfl8Sig16Nir16, 128, 16).packet_bytes,
            24832
        );
    }

    #[test]
    fn every_profile_round_trips_through_the_writer() {
        for profile in LidarProfile::ALL {
            let format = PacketFormat::new(profile, 32, 16);
            let writer = PacketWriter {
                format,
                init_id: 0x12_3456,
                prod_sn: 122_150_000_150,
            };
            let pixels: Vec<Pixel> = (0..32u32)
                .map(|i| Pixel {
                    range_mm: 1000 + 8 * i * 37,
                    reflectivity: (i * 7 % 256) as u16,
                    signal: if profile == LidarProfile::Rng15Rfl8Nir8 {
                        0
                    } else {
                        500 + i as u16
                    },
                    near_ir: (i as u16 * 3) << 4,
                })
                .collect();
            let columns: Vec<ColumnSpec> = (0..16)
                .map(|c| ColumnSpec {
                    timestamp: 1_000_000 + c as u64,
                    measurement_id: 32 + c,
                    valid: c != 5,
                    pixels: &pixels,
                })
                .collect();
            let mut buf = Vec::new();
            writer.write(4711, &columns, &mut buf);
            let packet = format.parse(&buf).unwrap();
            assert_eq!(packet.frame_id(), 4711, "{profile}");
            if profile != LidarProfile::Legacy {
                assert_eq!(packet.init_id(), Some(0x12_3456));
                assert_eq!(packet.prod_sn(), Some(122_150_000_150));
            }
            for (c, col) in packet.columns().enumerate() {
                assert_eq!(col.measurement_id(), 32 + c as u16);
                assert_eq!(col.timestamp(), 1_000_000 + c as u64);
                assert_eq!(col.is_valid(), c != 5, "{profile} column {c}");
                assert_eq!(col.pixels().collect::<Vec<_>>(), pixels, "{profile}");
            }
        }
    }

    #[test]
    fn wrong_size_and_type_are_errors() {
        let format = PacketFormat::new(LidarProfile::Rng15Rfl8Nir8, 128, 16);
        let e = format.parse(&[0u8; 100]).unwrap_err();
        assert!(
            e.to_string().contains("100 bytes") && e.to_string().contains("8448"),
            "{e}"
        );
        let mut buf = vec![0u8; 8448];
        buf[0] = 2;
        assert_eq!(format.parse(&buf).unwrap_err(), PacketError::PacketType(2));
    }
}
