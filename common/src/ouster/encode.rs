//! Range images to the packets a sensor would send for them: a frame for the
//! driver's benchmarks and tests from any scan, simulated ones included.

use super::packet::{ColumnSpec, PacketFormat, PacketWriter, Pixel};
use super::SensorInfo;

/// A sensor configuration of `columns` x `beams` with evenly spread beams and no
/// stagger, for when only the packet and frame sizes matter.
pub fn plain_sensor(profile: super::LidarProfile, columns: usize, beams: usize) -> SensorInfo {
    SensorInfo {
        prod_line: format!("OS-0-{beams}"),
        prod_sn: "0".into(),
        firmware: "synthetic".into(),
        init_id: 1,
        lidar_mode: format!("{columns}x10"),
        frame_rate_hz: 10.0,
        profile,
        columns_per_frame: columns,
        columns_per_packet: 16,
        pixels_per_column: beams,
        column_window: (0, columns - 1),
        pixel_shift_by_row: vec![0; beams],
        beam_altitude_deg: (0..beams)
            .map(|b| 45.0 - 90.0 * b as f64 / (beams - 1).max(1) as f64)
            .collect(),
        beam_azimuth_deg: vec![0.0; beams],
        beam_to_lidar: nalgebra::Matrix4::identity(),
        lidar_to_sensor: nalgebra::Matrix4::identity(),
        udp_port_lidar: Some(7502),
    }
}

/// The packets of one frame whose staggered range image (row-major, beams x
/// columns, mm) is `range_mm`; reflectivity follows the range so it is not constant.
pub fn frame_packets(
    info: &SensorInfo,
    frame_id: u16,
    first_ns: u64,
    range_mm: &[u32],
) -> Vec<Vec<u8>> {
    let (w, h, cpp) = (
        info.columns_per_frame,
        info.pixels_per_column,
        info.columns_per_packet,
    );
    assert_eq!(range_mm.len(), w * h, "range image size");
    let writer = PacketWriter {
        format: PacketFormat::for_sensor(info),
        init_id: info.init_id,
        prod_sn: info.prod_sn.parse().unwrap_or(0),
    };
    let column_ns = info.frame_period_ns() / w as u64;
    let mut pixels = vec![vec![Pixel::default(); h]; cpp];
    (0..w / cpp)
        .map(|p| {
            for (i, column) in pixels.iter_mut().enumerate() {
                let c = p * cpp + i;
                for (row, px) in column.iter_mut().enumerate() {
                    let r = range_mm[row * w + c];
                    *px = Pixel {
                        range_mm: r,
                        reflectivity: (r / 100 % 256) as u16,
                        signal: (r % 1000) as u16,
                        near_ir: (r / 10 % 4096) as u16,
                    };
                }
            }
            let columns: Vec<ColumnSpec> = pixels
                .iter()
                .enumerate()
                .map(|(i, px)| ColumnSpec {
                    timestamp: first_ns + (p * cpp + i) as u64 * column_ns,
                    measurement_id: (p * cpp + i) as u16,
                    valid: true,
                    pixels: px,
                })
                .collect();
            let mut buf = Vec::new();
            writer.write(frame_id, &columns, &mut buf);
            buf
        })
        .collect()
}
