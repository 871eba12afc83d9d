//! The driver's work per frame, timed as the ouster stage does it: each packet
//! copied into a receive buffer (as recv() does, so it is read from cache) and
//! assembled, then the finished frame projected, and with `returns` connected its
//! per-pixel fields filled. For `pylonloc bench` and `cargo bench --bench ouster`.

use std::time::Instant;

use super::packet::LidarProfile;
use super::{returns, Field, FrameAssembler, Intensity, SensorInfo, XyzLut};
use crate::msg::{LidarReturn, PointXYZI};

/// Per frame: assembling ms, projecting ms, filling the returns ms (zero without),
/// heap allocations (from `allocations`).
#[derive(Debug, Clone, Default)]
pub struct DriverTimes {
    pub assemble_ms: Vec<f64>,
    pub project_ms: Vec<f64>,
    pub returns_ms: Vec<f64>,
    pub allocations: Vec<u64>,
}

impl DriverTimes {
    /// The whole work of each frame.
    pub fn total_ms(&self) -> impl Iterator<Item = f64> + '_ {
        self.assemble_ms
            .iter()
            .zip(&self.project_ms)
            .zip(&self.returns_ms)
            .map(|((a, p), r)| a + p + r)
    }
}

/// Sends one frame's `packets` `frames` times with the next frame id each time.
/// The first frame warms caches and is not recorded. `with_returns`: as the stage
/// with its `returns` output connected (every field decoded, and filled in).
pub fn time_frames(
    info: &SensorInfo,
    packets: &[Vec<u8>],
    frames: usize,
    with_returns: bool,
    allocations: &dyn Fn() -> u64,
) -> Result<DriverTimes, String> {
    let mut assembler = FrameAssembler::with_fields(info, &[Field::Reflectivity]);
    if with_returns {
        assembler.set_fields(&[Field::Reflectivity, Field::Signal, Field::NearIr]);
    }
    let lut = XyzLut::new(info);
    let mut cloud = vec![PointXYZI::default(); lut.points()];
    let mut pixels = vec![LidarReturn::default(); if with_returns { lut.points() } else { 0 }];
    let mut recv_buf = vec![0u8; 65_536];
    let mut times = DriverTimes::default();
    for k in 0..frames {
        let a = allocations();
        let t = Instant::now();
        let mut projected = None;
        for p in packets {
            let buf = recv_buf
                .get_mut(..p.len())
                .ok_or_else(|| format!("a packet of {} bytes", p.len()))?;
            buf.copy_from_slice(p);
            set_frame_id(info, buf, k as u16);
            assembler
                .push(buf, &mut |f| {
                    let assembled = t.elapsed();
                    lut.project(f, Intensity::Reflectivity, &mut cloud);
                    let both = t.elapsed();
                    if with_returns {
                        returns(f, &lut, f.timestamp[0], &mut pixels);
                    }
                    projected = Some((assembled, both - assembled, t.elapsed() - both));
                })
                .map_err(|e| e.to_string())?;
        }
        let (assembled, projecting, filling) =
            projected.ok_or("the packets did not make a frame")?;
        if k > 0 {
            times.assemble_ms.push(assembled.as_secs_f64() * 1e3);
            times.project_ms.push(projecting.as_secs_f64() * 1e3);
            times.returns_ms.push(filling.as_secs_f64() * 1e3);
            times.allocations.push(allocations() - a);
        }
    }
    Ok(times)
}

/// Where a packet carries its frame id: the packet header, or every column's header
/// in the legacy profile.
fn set_frame_id(info: &SensorInfo, buf: &mut [u8], id: u16) {
    if info.profile == LidarProfile::Legacy {
        let column_bytes = buf.len() / info.columns_per_packet;
        for c in 0..info.columns_per_packet {
            let at = c * column_bytes + 10;
            buf[at..at + 2].copy_from_slice(&id.to_le_bytes());
        }
    } else {
        buf[2..4].copy_from_slice(&id.to_le_bytes());
    }
}
