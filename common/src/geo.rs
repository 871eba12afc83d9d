//! Geodetic positions in a local east-north-up frame (WGS84), and the NED/FRD
//! conventions of flight controllers turned into pylonloc's ENU/FLU.

use nalgebra::{Matrix3, Vector3};

const A: f64 = 6_378_137.0;
const F: f64 = 1.0 / 298.257_223_563;
const E2: f64 = F * (2.0 - F);

/// A tangent plane at `origin`: x east, y north, z up, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalFrame {
    /// Latitude, longitude (deg), height (m) of the origin.
    pub origin: [f64; 3],
    ecef: Vector3<f64>,
    to_enu: Matrix3<f64>,
}

fn ecef(lat_deg: f64, lon_deg: f64, h: f64) -> Vector3<f64> {
    let (lat, lon) = (lat_deg.to_radians(), lon_deg.to_radians());
    let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
    Vector3::new(
        (n + h) * lat.cos() * lon.cos(),
        (n + h) * lat.cos() * lon.sin(),
        (n * (1.0 - E2) + h) * lat.sin(),
    )
}

impl LocalFrame {
    /// The frame at `origin` as a parameter `key` gives it (latitude, longitude in
    /// degrees, height in metres); refused when it is no place on the globe.
    pub fn from_param(key: &str, [lat, lon, h]: [f64; 3]) -> Result<Self, crate::invalid::Invalid> {
        if lat.abs() <= 90.0 && lon.abs() <= 180.0 && h.is_finite() {
            Ok(Self::new(lat, lon, h))
        } else {
            Err(crate::invalid::Invalid::other(
                key,
                format!("[{lat}, {lon}, {h}]"),
                "is not a latitude, longitude (deg) and height (m)",
            ))
        }
    }

    pub fn new(lat_deg: f64, lon_deg: f64, height_m: f64) -> Self {
        let (lat, lon) = (lat_deg.to_radians(), lon_deg.to_radians());
        let (sl, cl, so, co) = (lat.sin(), lat.cos(), lon.sin(), lon.cos());
        #[rustfmt::skip]
        let to_enu = Matrix3::new(
            -so,       co,      0.0,
            -sl * co, -sl * so, cl,
             cl * co,  cl * so, sl,
        );
        Self {
            origin: [lat_deg, lon_deg, height_m],
            ecef: ecef(lat_deg, lon_deg, height_m),
            to_enu,
        }
    }

    /// East, north, up of a geodetic position, m.
    pub fn enu(&self, lat_deg: f64, lon_deg: f64, height_m: f64) -> [f64; 3] {
        let d = self.to_enu * (ecef(lat_deg, lon_deg, height_m) - self.ecef);
        [d.x, d.y, d.z]
    }

    /// Latitude, longitude (deg) and height (m) of a local position: the inverse of
    /// `enu`, by fixed-point iteration on the latitude (converges to well below a
    /// millimetre in a few steps anywhere a UAV flies).
    pub fn geodetic(&self, [e, n, u]: [f64; 3]) -> [f64; 3] {
        let p = self.ecef + self.to_enu.transpose() * Vector3::new(e, n, u);
        let lon = p.y.atan2(p.x);
        let r = p.x.hypot(p.y);
        let mut lat = p.z.atan2(r * (1.0 - E2));
        let mut h = 0.0;
        for _ in 0..5 {
            let nr = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
            h = r / lat.cos() - nr;
            lat = p.z.atan2(r * (1.0 - E2 * nr / (nr + h)));
        }
        [lat.to_degrees(), lon.to_degrees(), h]
    }
}

/// North-east-down to east-north-up.
pub fn ned_to_enu([n, e, d]: [f64; 3]) -> [f64; 3] {
    [e, n, -d]
}

/// East-north-up to north-east-down (the same swap).
pub fn enu_to_ned(enu: [f64; 3]) -> [f64; 3] {
    ned_to_enu(enu)
}

/// A yaw measured clockwise from north (NED, compass) as ENU yaw (counter-clockwise
/// from east), and back: the map is its own inverse.
pub fn yaw_ned_to_enu(yaw: f64) -> f64 {
    crate::angle::wrap(core::f64::consts::FRAC_PI_2 - yaw)
}

/// Roll, pitch, yaw of a body FRD in NED as roll, pitch, yaw of a body FLU in ENU.
pub fn attitude_ned_to_enu([roll, pitch, yaw]: [f64; 3]) -> [f64; 3] {
    [roll, -pitch, yaw_ned_to_enu(yaw)]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn geodetic_undoes_enu() {
        let frame = LocalFrame::new(49.2, 16.6, 250.0);
        for (lat, lon, h) in [
            (49.2, 16.6, 250.0),
            (49.2031, 16.5952, 312.5),
            (49.17, 16.64, 180.0),
        ] {
            let back = frame.geodetic(frame.enu(lat, lon, h));
            // 1e-9 deg is 0.1 mm.
            assert!(
                (back[0] - lat).abs() < 1e-9
                    && (back[1] - lon).abs() < 1e-9
                    && (back[2] - h).abs() < 1e-4,
                "{back:?} from {lat} {lon} {h}"
            );
        }
    }

    #[test]
    fn a_surveyed_offset_comes_out_east_and_north() {
        // 0.001 deg of latitude is 111.2 m north near 50 deg; of longitude 71.7 m east.
        let frame = LocalFrame::new(50.0, 14.0, 300.0);
        let [e, n, u] = frame.enu(50.001, 14.0, 300.0);
        assert!(
            e.abs() < 1e-6 && (n - 111.25).abs() < 0.05 && u.abs() < 0.01,
            "{e} {n} {u}"
        );
        let [e, n, _] = frame.enu(50.0, 14.001, 300.0);
        assert!((e - 71.69).abs() < 0.05 && n.abs() < 0.01, "{e} {n}");
        let [_, _, u] = frame.enu(50.0, 14.0, 310.0);
        assert!((u - 10.0).abs() < 1e-6);
    }

    #[test]
    fn ned_conventions() {
        assert_eq!(ned_to_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0]);
        // Facing east: NED yaw +90 deg, ENU yaw 0.
        assert!(yaw_ned_to_enu(90f64.to_radians()).abs() < 1e-12);
        // Facing north: ENU yaw +90 deg.
        assert!((yaw_ned_to_enu(0.0) - 90f64.to_radians()).abs() < 1e-12);
    }
}
