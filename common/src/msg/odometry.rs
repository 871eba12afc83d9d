use iceoryx2::prelude::ZeroCopySend;

/// Where an odometry message came from.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("pylonloc::OdometrySource")]
#[repr(C)]
pub enum OdometrySource {
    #[default]
    Unknown,
    /// GNSS receiver position with its reported accuracy.
    Gps,
    /// The flight controller's own estimate (attitude, compass heading, velocity).
    FlightController,
}

/// GPS or flight-controller odometry in the local world frame (ENU, m; yaw from
/// east, counter-clockwise, rad). The capture time is in the header.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("pylonloc::Odometry")]
#[repr(C)]
pub struct Odometry {
    pub source: OdometrySource,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub vx: f64,
    pub vy: f64,
    pub vz: f64,
    pub roll: f64,
    pub pitch: f64,
    /// Compass heading, rad.
    pub heading: f64,
    /// Receiver-reported horizontal accuracy, 1 sigma per axis, m.
    pub horizontal_sigma: f64,
    pub vertical_sigma: f64,
    /// Compass heading accuracy, 1 sigma, rad.
    pub heading_sigma: f64,
    /// The gyro's turn rate about the vertical (ENU, counter-clockwise), rad/s;
    /// NaN when not reported.
    pub yaw_rate: f64,
}

impl Odometry {
    /// A GPS position with its claimed accuracy, nothing else known.
    pub fn gps_position([x, y, z]: [f64; 3], horizontal_sigma: f64, vertical_sigma: f64) -> Self {
        Self {
            source: OdometrySource::Gps,
            x,
            y,
            z,
            vx: f64::NAN,
            vy: f64::NAN,
            vz: f64::NAN,
            roll: f64::NAN,
            pitch: f64::NAN,
            heading: f64::NAN,
            horizontal_sigma,
            vertical_sigma,
            heading_sigma: f64::NAN,
            yaw_rate: f64::NAN,
        }
    }
}
