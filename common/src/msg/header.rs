use iceoryx2::prelude::ZeroCopySend;

use super::FrameId;

/// Stages a message can pass before its trace is full; later stages are not recorded.
pub const TRACE_CAPACITY: usize = 8;

/// The user header every topic carries, clouds and small messages alike, so that
/// any stage can copy it forward and `pylonloc echo` can print any topic.
#[derive(Debug, Clone, Copy, Default, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("pylonloc::Header")]
#[repr(C)]
pub struct Header {
    /// Scan index since the pipeline epoch, assigned by the source from the capture
    /// time, so a restarted or swapped source continues the sequence instead of
    /// restarting at 0, and lost scans show up as gaps.
    pub seq: u64,
    /// Capture time on the sensor clock (ns since the Unix epoch).
    pub stamp_ns: u64,
    pub frame_id: FrameId,
    /// Sensor pose at capture as the flight controller reported it.
    pub pose: Pose,
    /// How an organised cloud is laid out (zero for other messages).
    pub layout: CloudLayout,
    pub trace: Trace,
}

impl Header {
    /// A new message's header: level at the origin, no layout, and not the trace of
    /// whatever released it.
    pub fn new(seq: u64, stamp_ns: u64, frame_id: FrameId) -> Self {
        Self {
            seq,
            stamp_ns,
            frame_id,
            ..Self::default()
        }
    }
}

/// Organised clouds are `height` rows (beams) of `width` columns, row-major, with
/// NaN for missing returns, as ouster-ros publishes them. Column c was captured at
/// `stamp_ns + c * sweep_ns / width`. Clouds cut from a sweep (filtered, clusters)
/// keep `sweep_ns` with zero width and height.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("pylonloc::CloudLayout")]
#[repr(C)]
pub struct CloudLayout {
    pub width: u32,
    pub height: u32,
    pub sweep_ns: u64,
}

impl CloudLayout {
    /// Capture time offset of point `index` from the header stamp, ns.
    pub fn point_time_ns(&self, index: usize) -> u64 {
        if self.width == 0 {
            return 0;
        }
        let col = (index % self.width as usize) as u64;
        col * self.sweep_ns / self.width as u64
    }

    /// When the sweep looked along the sensor-frame direction `(x, y)`: ns after the
    /// stamp, 0 when the sweep time is unknown. A spinning lidar's point knows its
    /// time by its azimuth, also after voxels and clusters have lost its column. In
    /// Ouster's convention (ouster-sdk, and the simulated OS0) column 0 looks along
    /// -x of the sensor frame and the columns turn clockwise seen from above, so the
    /// sweep reaches azimuth a at the fraction (pi - a) / 2pi of its turn.
    pub fn direction_time_ns(&self, x: f32, y: f32) -> u64 {
        if self.sweep_ns == 0 || !(x.is_finite() && y.is_finite()) || (x == 0.0 && y == 0.0) {
            return 0;
        }
        let turn =
            (core::f64::consts::PI - f64::from(y).atan2(f64::from(x))) / core::f64::consts::TAU;
        // rem_euclid of 1.0 itself is 0: the last column stays inside the sweep.
        (turn.rem_euclid(1.0) * self.sweep_ns as f64) as u64
    }
}

/// Position (m, world frame) and attitude (rad, intrinsic roll-pitch-yaw).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("pylonloc::Pose")]
#[repr(C)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

impl Pose {
    /// Position and intrinsic roll-pitch-yaw of a rigid transform.
    pub fn from_isometry<T>(iso: &nalgebra::Isometry3<T>) -> Self
    where
        T: nalgebra::RealField + Copy + Into<f64>,
    {
        let (roll, pitch, yaw) = iso.rotation.euler_angles();
        let t = iso.translation.vector;
        Self {
            x: t.x.into(),
            y: t.y.into(),
            z: t.z.into(),
            roll: roll.into(),
            pitch: pitch.into(),
            yaw: yaw.into(),
        }
    }
}

/// One stage's passage, on CLOCK_MONOTONIC (shared by all processes of the machine).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("pylonloc::TraceEntry")]
#[repr(C)]
pub struct TraceEntry {
    /// Index of the stage in the launch file.
    pub stage_id: u32,
    pub _reserved: u32,
    pub received_ns: u64,
    pub done_ns: u64,
}

#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("pylonloc::Trace")]
#[repr(C)]
pub struct Trace {
    len: u32,
    /// Entries that did not fit; non-zero means the pipeline is deeper than the trace.
    overflow: u32,
    entries: [TraceEntry; TRACE_CAPACITY],
}

impl Trace {
    pub fn push(&mut self, entry: TraceEntry) {
        match self.entries.get_mut(self.len as usize) {
            Some(slot) => {
                *slot = entry;
                self.len += 1;
            }
            None => self.overflow += 1,
        }
    }

    pub fn entries(&self) -> &[TraceEntry] {
        &self.entries[..(self.len as usize).min(TRACE_CAPACITY)]
    }

    pub fn overflow(&self) -> u32 {
        self.overflow
    }

    /// When the first stage (the source) finished: the start of the pipeline latency.
    pub fn origin_ns(&self) -> Option<u64> {
        self.entries().first().map(|e| e.done_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_time_of_a_direction_is_the_time_of_the_simulated_column_looking_there() {
        use crate::sim::beams::BeamTable;
        use crate::sim::lidar::{Lidar, LidarConfig};
        let lidar = Lidar::new(LidarConfig::default(), BeamTable::nominal());
        let w = lidar.width();
        let layout = CloudLayout {
            width: 0,
            height: 0,
            sweep_ns: 100_000_000,
        };
        let column_ns = layout.sweep_ns / w as u64;
        // Beam 64 looks near the horizon; its azimuth offset (a few columns at most)
        // is the only difference allowed.
        for col in (0..w).step_by(w / 16).chain([w - 1]) {
            let (_, dir) = lidar.ray_in_sensor(64, col);
            let t = layout.direction_time_ns(dir.x, dir.y) as i64;
            let expected = (col as u64 * column_ns) as i64;
            let wrapped = (t - expected).rem_euclid(layout.sweep_ns as i64);
            let off = wrapped.min(layout.sweep_ns as i64 - wrapped);
            assert!(
                off <= 8 * column_ns as i64,
                "column {col}: {t} ns, expected {expected}"
            );
        }
        assert_eq!(
            CloudLayout::default().direction_time_ns(1.0, 0.0),
            0,
            "unknown sweep"
        );
        assert_eq!(layout.direction_time_ns(f32::NAN, 0.0), 0);
        // Straight behind (-x) is the start, +y a quarter turn later, +x half.
        for ((x, y), ns) in [
            ((-1.0, 0.0), 0),
            ((-1.0, -0.0), 0),
            ((0.0, 1.0), 25_000_000),
            ((1.0, 0.0), 50_000_000),
            ((0.0, -1.0), 75_000_000),
        ] {
            let t = layout.direction_time_ns(x, y);
            assert!(t.abs_diff(ns) <= 1, "({x}, {y}): {t} ns, expected {ns}");
        }
    }

    #[test]
    fn trace_keeps_capacity_entries_and_counts_the_rest() {
        let mut trace = Trace::default();
        for i in 0..(TRACE_CAPACITY as u32 + 3) {
            trace.push(TraceEntry {
                stage_id: i,
                received_ns: i as u64,
                done_ns: i as u64 + 1,
                ..Default::default()
            });
        }
        assert_eq!(trace.entries().len(), TRACE_CAPACITY);
        assert_eq!(trace.overflow(), 3);
        assert_eq!(trace.origin_ns(), Some(1));
        assert_eq!(trace.entries()[7].stage_id, 7);
    }
}
