use iceoryx2::prelude::ZeroCopySend;

use super::FrameId;

/// The fused state for the flight controller, with nav_msgs/Odometry semantics:
/// the pose is in `header.frame_id`, the twist in `child_frame_id`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize)]
#[type_name("pylonloc::Estimate")]
#[repr(C)]
pub struct Estimate {
    pub child_frame_id: FrameId,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub heading: f64,
    pub vx: f64,
    pub vy: f64,
    pub vz: f64,
    /// Row-major 6x6 covariance of (x, y, z, roll, pitch, yaw), as in ROS.
    #[serde(serialize_with = "as_seq", deserialize_with = "from_seq")]
    pub pose_covariance: [f64; 36],
    /// Row-major 6x6 covariance of (vx, vy, vz, wx, wy, wz).
    #[serde(serialize_with = "as_seq", deserialize_with = "from_seq")]
    pub twist_covariance: [f64; 36],
    /// Tower fixes fused so far, and rejected by the innovation gate.
    pub fixes_used: u32,
    pub fixes_rejected: u32,
    pub gps_rejected: u32,
    /// Compass readings rejected as jumps; GPS and compass offsets that persisted
    /// past the re-acquisition time and were taken as the new bias.
    pub compass_rejected: u32,
    pub gps_reacquired: u32,
    pub compass_reacquired: u32,
    /// True when only GPS and the compass went into this estimate.
    pub gps_only: bool,
}

impl Default for Estimate {
    fn default() -> Self {
        Self {
            child_frame_id: FrameId::default(),
            x: 0.0,
            y: 0.0,
            z: 0.0,
            heading: 0.0,
            vx: 0.0,
            vy: 0.0,
            vz: 0.0,
            pose_covariance: [0.0; 36],
            twist_covariance: [0.0; 36],
            fixes_used: 0,
            fixes_rejected: 0,
            gps_rejected: 0,
            compass_rejected: 0,
            gps_reacquired: 0,
            compass_reacquired: 0,
            gps_only: true,
        }
    }
}

/// Where a horizontal estimator's figures go in the 6x6 covariances, ROS's order:
/// (x, y, z, roll, pitch, yaw) for the pose, (vx, vy, vz, wx, wy, wz) for the
/// twist, row-major.
impl Estimate {
    /// Entry (`row`, `col`) of the pose covariance.
    pub fn pose_cov(&self, row: usize, col: usize) -> f64 {
        self.pose_covariance[row * 6 + col]
    }

    /// Entry (`row`, `col`) of the twist covariance.
    pub fn twist_cov(&self, row: usize, col: usize) -> f64 {
        self.twist_covariance[row * 6 + col]
    }

    /// Both covariances from what a filter of horizontal position, velocity and
    /// heading knows: the (x, y) and (vx, vy) blocks (2x2, row-major), the
    /// variances of z and the heading; every other entry zero.
    pub fn set_covariances(
        &mut self,
        position: [f64; 4],
        z_var: f64,
        heading_var: f64,
        velocity: [f64; 4],
    ) {
        self.pose_covariance = [0.0; 36];
        self.twist_covariance = [0.0; 36];
        for (r, c) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
            self.pose_covariance[r * 6 + c] = position[r * 2 + c];
            self.twist_covariance[r * 6 + c] = velocity[r * 2 + c];
        }
        self.pose_covariance[2 * 6 + 2] = z_var;
        self.pose_covariance[5 * 6 + 5] = heading_var;
    }
}

/// serde derives arrays only up to 32 elements.
fn as_seq<S: serde::Serializer>(v: &[f64; 36], s: S) -> Result<S::Ok, S::Error> {
    s.collect_seq(v.iter())
}

fn from_seq<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 36], D::Error> {
    let v: Vec<f64> = serde::Deserialize::deserialize(d)?;
    let n = v.len();
    v.try_into()
        .map_err(|_| serde::de::Error::invalid_length(n, &"a 6x6 covariance (36 numbers)"))
}
