//! The flight controller's MAVLink telemetry (PX4, ArduPilot: NED world, FRD body)
//! as pylonloc's GPS and flight-controller odometry in the local ENU frame, and the
//! fused estimate as the flight controller's external-vision input. Plain functions
//! and state; `frames.rs` the MAVLink framing state, `link.rs` (feature `fcu-link`)
//! the byte transport, `endpoint.rs` the transport with its counts, `publisher.rs`
//! the odometry out on the stage's ports; the `fcu` stage wires them.

#[cfg(feature = "fcu-link")]
pub mod endpoint;
pub mod frames;
#[cfg(feature = "fcu-link")]
pub mod link;
#[cfg(feature = "fcu-link")]
pub mod publisher;

pub use mavlink::dialects::common::MavMessage;
use mavlink::dialects::common::{
    GpsFixType, MavEstimatorType, MavFrame, ODOMETRY_DATA, VISION_POSITION_ESTIMATE_DATA,
};

use crate::geo::{attitude_ned_to_enu, enu_to_ned, ned_to_enu, yaw_ned_to_enu, LocalFrame};
use crate::invalid::Invalid;
use crate::msg::{Estimate, Odometry, OdometrySource};

/// A single-frequency receiver's user range error, m: HDOP times this is the
/// horizontal 1-sigma when the receiver does not report `h_acc`.
const UERE_M: f64 = 2.5;

/// How long the last GLOBAL_POSITION_INT stands for the position (PX4 and
/// ArduPilot stream it at 5-50 Hz), ms of the flight controller's clock.
const GLOBAL_POSITION_HOLD_MS: u32 = 1000;

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FcuParams {
    /// Latitude, longitude (deg) and altitude (m AMSL) of the local frame's origin,
    /// the frame the tower map is in; empty: the first 3D fix.
    pub origin: Option<[f64; 3]>,
    /// Accuracy of the flight controller's heading (compass), 1 sigma, deg.
    pub heading_sigma_deg: f64,
}

impl Default for FcuParams {
    fn default() -> Self {
        Self {
            origin: None,
            heading_sigma_deg: 5.0,
        }
    }
}

impl FcuParams {
    pub fn validate(&self) -> Result<(), Invalid> {
        if let Some(origin) = self.origin {
            LocalFrame::from_param("origin", origin)?;
        }
        crate::invalid::positive("heading_sigma_deg", self.heading_sigma_deg)
    }
}

/// What the link delivered and what was set aside.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct FcuCounts {
    pub gps: u64,
    /// GPS_RAW_INT without a 3D fix (not published).
    pub gps_without_fix: u64,
    pub attitude: u64,
    pub local_position: u64,
    pub global_position: u64,
    /// GLOBAL_POSITION_INT before the local frame was known, or without a position
    /// (latitude and longitude 0: the flight controller's estimator has no origin).
    pub global_position_unused: u64,
    /// Messages pylonloc does not use (HEARTBEAT, SYS_STATUS, ...).
    pub other: u64,
}

/// One published measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Telemetry {
    Gps(Odometry),
    FlightController(Odometry),
}

#[derive(Debug, Clone)]
pub struct FcuLink {
    params: FcuParams,
    frame: Option<LocalFrame>,
    /// ENU position and velocity from LOCAL_POSITION_NED / ODOMETRY: the flight
    /// controller's local frame, whose origin is its estimator's, not the map's.
    local: Option<([f64; 3], [f64; 3])>,
    /// ENU position and velocity from GLOBAL_POSITION_INT, in the map's frame, and
    /// its time since the flight controller's boot, ms.
    global: Option<([f64; 3], [f64; 3], u32)>,
    pub counts: FcuCounts,
}

impl FcuLink {
    pub fn new(params: FcuParams) -> Self {
        Self {
            frame: params
                .origin
                .map(|[lat, lon, alt]| LocalFrame::new(lat, lon, alt)),
            params,
            local: None,
            global: None,
            counts: FcuCounts::default(),
        }
    }

    /// The local frame's origin, once known.
    pub fn origin(&self) -> Option<[f64; 3]> {
        self.frame.map(|f| f.origin)
    }

    pub fn ingest(&mut self, msg: &MavMessage) -> Option<Telemetry> {
        match msg {
            MavMessage::GPS_RAW_INT(g) => {
                if (g.fix_type as u8) < GpsFixType::GPS_FIX_TYPE_3D_FIX as u8 {
                    self.counts.gps_without_fix += 1;
                    return None;
                }
                self.counts.gps += 1;
                let [lat, lon, alt] = geodetic(g.lat, g.lon, g.alt);
                let frame = *self
                    .frame
                    .get_or_insert_with(|| LocalFrame::new(lat, lon, alt));
                let [x, y, z] = frame.enu(lat, lon, alt);
                let speed = f64::from(g.vel) * 0.01;
                let course = f64::from(g.cog) * 0.01_f64.to_radians();
                let sigma = |acc_mm: u32, dop: u16| match (acc_mm, dop) {
                    (a, _) if a > 0 => f64::from(a) * 1e-3,
                    (_, d) if d != u16::MAX && d > 0 => f64::from(d) * 0.01 * UERE_M,
                    _ => f64::INFINITY,
                };
                Some(Telemetry::Gps(Odometry {
                    source: OdometrySource::Gps,
                    x,
                    y,
                    z,
                    vx: speed * course.sin(),
                    vy: speed * course.cos(),
                    horizontal_sigma: sigma(g.h_acc, g.eph),
                    vertical_sigma: sigma(g.v_acc, g.epv),
                    heading_sigma: f64::INFINITY,
                    yaw_rate: f64::NAN,
                    ..Default::default()
                }))
            }
            MavMessage::LOCAL_POSITION_NED(l) => {
                self.counts.local_position += 1;
                self.local = Some((
                    ned_to_enu([l.x, l.y, l.z].map(f64::from)),
                    ned_to_enu([l.vx, l.vy, l.vz].map(f64::from)),
                ));
                None
            }
            MavMessage::ODOMETRY(o) if o.frame_id == MavFrame::MAV_FRAME_LOCAL_NED => {
                self.counts.local_position += 1;
                self.local = Some((
                    ned_to_enu([o.x, o.y, o.z].map(f64::from)),
                    ned_to_enu([o.vx, o.vy, o.vz].map(f64::from)),
                ));
                None
            }
            MavMessage::GLOBAL_POSITION_INT(g) => {
                let Some(frame) = self.frame.filter(|_| g.lat != 0 || g.lon != 0) else {
                    self.counts.global_position_unused += 1;
                    return None;
                };
                self.counts.global_position += 1;
                let [lat, lon, alt] = geodetic(g.lat, g.lon, g.alt);
                let position = frame.enu(lat, lon, alt);
                let velocity = ned_to_enu([g.vx, g.vy, g.vz].map(|v| f64::from(v) * 0.01));
                self.global = Some((position, velocity, g.time_boot_ms));
                None
            }
            MavMessage::ATTITUDE(a) => {
                self.counts.attitude += 1;
                let [roll, pitch, heading] =
                    attitude_ned_to_enu([a.roll, a.pitch, a.yaw].map(f64::from));
                // The geodetic position is in the map's frame whatever origin the
                // flight controller's estimator chose; its local position is in the
                // map's frame only if the two origins agree. A geodetic position
                // that stopped coming (the estimator lost it) is not held.
                let fresh = self
                    .global
                    .filter(|&(_, _, t)| a.time_boot_ms.abs_diff(t) <= GLOBAL_POSITION_HOLD_MS);
                let ([x, y, z], [vx, vy, vz]) = fresh
                    .map(|(p, v, _)| (p, v))
                    .or(self.local)
                    .unwrap_or_default();
                Some(Telemetry::FlightController(Odometry {
                    source: OdometrySource::FlightController,
                    x,
                    y,
                    z,
                    vx,
                    vy,
                    vz,
                    roll,
                    pitch,
                    heading,
                    horizontal_sigma: f64::INFINITY,
                    vertical_sigma: f64::INFINITY,
                    heading_sigma: self.params.heading_sigma_deg.to_radians(),
                    // NED's yaw turns clockwise, ENU's counter-clockwise.
                    yaw_rate: -f64::from(a.yawspeed),
                }))
            }
            _ => {
                self.counts.other += 1;
                None
            }
        }
    }
}

/// MAVLink's integer position (degE7, degE7, mm AMSL) in degrees and metres.
fn geodetic(lat: i32, lon: i32, alt_mm: i32) -> [f64; 3] {
    [
        f64::from(lat) * 1e-7,
        f64::from(lon) * 1e-7,
        f64::from(alt_mm) * 1e-3,
    ]
}

/// Which message carries the estimate to the flight controller.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VisionMessage {
    /// ODOMETRY in MAV_FRAME_LOCAL_NED with covariances (PX4 EKF2, ArduPilot EKF3).
    #[default]
    Odometry,
    /// VISION_POSITION_ESTIMATE with covariance (older firmware).
    VisionPositionEstimate,
}

/// The estimate in the flight controller's NED frame. Roll and pitch are left to the
/// flight controller (pylonloc estimates position and heading): zero, and their
/// variance marked unknown (NaN), as MAVLink asks.
pub fn vision_message(est: &Estimate, time_usec: u64, kind: VisionMessage) -> MavMessage {
    let [n, e, d] = enu_to_ned([est.x, est.y, est.z]);
    let yaw = yaw_ned_to_enu(est.heading);
    // ENU (x, y, z, roll, pitch, yaw) covariance to NED: x and y swap, z and yaw
    // change sign (their variances stay, their cross terms flip).
    let c = |r: usize, k: usize| est.pose_cov(r, k) as f32;
    let mut cov = [0f32; 21];
    // Upper triangle, row-major, of (x, y, z, roll, pitch, yaw).
    let ned = [1usize, 0, 2, 3, 4, 5];
    let mut i = 0;
    for r in 0..6 {
        for k in r..6 {
            cov[i] = match (r, k) {
                (3 | 4, _) | (_, 3 | 4) => f32::NAN,
                _ => {
                    let flip = |i: usize| if i == 2 || i == 5 { -1.0 } else { 1.0 };
                    flip(r) * flip(k) * c(ned[r], ned[k])
                }
            };
            i += 1;
        }
    }
    match kind {
        VisionMessage::Odometry => {
            let (s, c_) = ((yaw / 2.0).sin() as f32, (yaw / 2.0).cos() as f32);
            let [vn, ve, vd] = enu_to_ned([est.vx, est.vy, est.vz]);
            MavMessage::ODOMETRY(ODOMETRY_DATA {
                time_usec,
                x: n as f32,
                y: e as f32,
                z: d as f32,
                q: [c_, 0.0, 0.0, s],
                vx: vn as f32,
                vy: ve as f32,
                vz: vd as f32,
                rollspeed: f32::NAN,
                pitchspeed: f32::NAN,
                yawspeed: f32::NAN,
                pose_covariance: cov,
                velocity_covariance: [f32::NAN; 21],
                frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
                child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
                estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
                ..Default::default()
            })
        }
        VisionMessage::VisionPositionEstimate => {
            MavMessage::VISION_POSITION_ESTIMATE(VISION_POSITION_ESTIMATE_DATA {
                usec: time_usec,
                x: n as f32,
                y: e as f32,
                z: d as f32,
                roll: 0.0,
                pitch: 0.0,
                yaw: yaw as f32,
                covariance: cov,
                ..Default::default()
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use mavlink::dialects::common::{
        ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA, LOCAL_POSITION_NED_DATA,
    };

    use super::*;

    const ORIGIN: [f64; 3] = [50.08, 14.42, 300.0];

    fn link() -> FcuLink {
        FcuLink::new(FcuParams {
            origin: Some(ORIGIN),
            ..Default::default()
        })
    }

    fn odometry(link: &mut FcuLink) -> Odometry {
        match link.ingest(&MavMessage::ATTITUDE(ATTITUDE_DATA::default())) {
            Some(Telemetry::FlightController(o)) => o,
            other => panic!("ATTITUDE gave {other:?}"),
        }
    }

    /// The flight controller's estimator started 30 m south and 40 m west of the
    /// map's origin, so its local frame is offset from the map's.
    fn local_position(link: &mut FcuLink) {
        let l = LOCAL_POSITION_NED_DATA {
            x: 50.0,
            y: 50.0,
            z: -5.0,
            vx: 1.0,
            ..Default::default()
        };
        assert!(link.ingest(&MavMessage::LOCAL_POSITION_NED(l)).is_none());
    }

    #[test]
    fn the_geodetic_position_places_the_odometry_in_the_map_frame() {
        let mut link = link();
        local_position(&mut link);
        // Without GLOBAL_POSITION_INT, the local frame is all there is.
        let o = odometry(&mut link);
        assert_eq!([o.x, o.y, o.z], [50.0, 50.0, 5.0]);
        assert_eq!([o.vx, o.vy], [0.0, 1.0]);

        // 20 m north, 10 m east and 5 m above the origin, flying north at 1 m/s.
        let frame = LocalFrame::new(ORIGIN[0], ORIGIN[1], ORIGIN[2]);
        let (lat, lon) = (ORIGIN[0] + 20.0 / 111_250.0, ORIGIN[1] + 10.0 / 71_500.0);
        let [east, north, up] = frame.enu(
            (lat * 1e7).round() * 1e-7,
            (lon * 1e7).round() * 1e-7,
            305.0,
        );
        let g = GLOBAL_POSITION_INT_DATA {
            lat: (lat * 1e7).round() as i32,
            lon: (lon * 1e7).round() as i32,
            alt: 305_000,
            relative_alt: 5_000,
            vx: 100,
            ..Default::default()
        };
        assert!(link.ingest(&MavMessage::GLOBAL_POSITION_INT(g)).is_none());
        local_position(&mut link);
        let o = odometry(&mut link);
        assert!(
            (o.x - east).abs() < 1e-9 && (o.y - north).abs() < 1e-9,
            "{o:?}"
        );
        assert!((o.z - up).abs() < 1e-9 && (up - 5.0).abs() < 0.01, "{o:?}");
        assert!((east - 10.0).abs() < 0.2 && (north - 20.0).abs() < 0.2);
        assert_eq!([o.vx, o.vy, o.vz], [0.0, 1.0, 0.0]);
        assert_eq!(
            (link.counts.global_position, link.counts.local_position),
            (1, 2)
        );
    }

    #[test]
    fn a_geodetic_position_without_a_frame_or_a_fix_is_set_aside() {
        // No origin configured and no 3D GPS fix yet: no frame to put it in.
        let mut link = FcuLink::new(FcuParams::default());
        let g = GLOBAL_POSITION_INT_DATA {
            lat: 500_800_000,
            lon: 144_200_000,
            ..Default::default()
        };
        link.ingest(&MavMessage::GLOBAL_POSITION_INT(g));
        // Latitude and longitude 0: the estimator has no global position.
        let mut link2 = self::link();
        link2.ingest(&MavMessage::GLOBAL_POSITION_INT(
            GLOBAL_POSITION_INT_DATA::default(),
        ));
        local_position(&mut link2);
        let o = odometry(&mut link2);
        assert_eq!([o.x, o.y], [50.0, 50.0], "the local position stays in use");
        assert_eq!(link.counts.global_position_unused, 1);
        assert_eq!(link2.counts.global_position_unused, 1);
        assert_eq!(link2.counts.global_position, 0);
    }
}
