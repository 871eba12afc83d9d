//! Sensor faults scheduled in a scenario (`[[faults]]`): the LiDAR or GPS going
//! silent, GPS jumping, the compass flipping. They change what the sensors
//! report, never the ground truth.

use super::trajectory::V3d;
use crate::invalid::{self, Invalid};

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Fault {
    /// No scans.
    LidarOutage { from_s: f64, duration_s: f64 },
    /// No GPS fixes.
    GpsOutage { from_s: f64, duration_s: f64 },
    /// GPS positions off by `offset_m` (east, north).
    GpsJump {
        from_s: f64,
        duration_s: f64,
        offset_m: [f64; 2],
    },
    /// The flight controller's heading (its compass) off by `offset_deg`.
    CompassJump {
        from_s: f64,
        duration_s: f64,
        offset_deg: f64,
    },
}

impl Fault {
    fn window(&self) -> (f64, f64) {
        match *self {
            Fault::LidarOutage {
                from_s, duration_s, ..
            }
            | Fault::GpsOutage {
                from_s, duration_s, ..
            }
            | Fault::GpsJump {
                from_s, duration_s, ..
            }
            | Fault::CompassJump {
                from_s, duration_s, ..
            } => (from_s, from_s + duration_s),
        }
    }

    fn active(&self, t: f64) -> bool {
        let (from, to) = self.window();
        (from..to).contains(&t)
    }

    /// Refuses a window that starts before the flight or lasts no time, and an
    /// offset that is not a number.
    pub fn validate(&self) -> Result<(), Invalid> {
        let (from, to) = self.window();
        invalid::finite("from_s", from)?;
        invalid::non_negative("from_s", from)?;
        invalid::finite("duration_s", to - from)?;
        invalid::positive("duration_s", to - from)?;
        match *self {
            Fault::GpsJump { offset_m, .. } => {
                for v in offset_m {
                    invalid::finite("offset_m", v)?;
                }
            }
            Fault::CompassJump { offset_deg, .. } => invalid::finite("offset_deg", offset_deg)?,
            _ => {}
        }
        Ok(())
    }
}

/// The faults of one flight.
#[derive(Debug, Clone, Copy, Default)]
pub struct Faults<'a>(pub &'a [Fault]);

impl Faults<'_> {
    pub fn lidar_silent(&self, t: f64) -> bool {
        self.0
            .iter()
            .any(|f| matches!(f, Fault::LidarOutage { .. }) && f.active(t))
    }

    pub fn gps_silent(&self, t: f64) -> bool {
        self.0
            .iter()
            .any(|f| matches!(f, Fault::GpsOutage { .. }) && f.active(t))
    }

    pub fn gps_offset(&self, t: f64) -> V3d {
        self.0
            .iter()
            .filter(|f| f.active(t))
            .filter_map(|f| match f {
                Fault::GpsJump { offset_m, .. } => Some(V3d::new(offset_m[0], offset_m[1], 0.0)),
                _ => None,
            })
            .sum()
    }

    /// rad
    pub fn compass_offset(&self, t: f64) -> f64 {
        self.0
            .iter()
            .filter(|f| f.active(t))
            .filter_map(|f| match f {
                Fault::CompassJump { offset_deg, .. } => Some(offset_deg.to_radians()),
                _ => None,
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_fault_acts_only_inside_its_window() {
        let faults = [
            Fault::LidarOutage {
                from_s: 10.0,
                duration_s: 5.0,
            },
            Fault::GpsJump {
                from_s: 20.0,
                duration_s: 3.0,
                offset_m: [20.0, 0.0],
            },
            Fault::CompassJump {
                from_s: 30.0,
                duration_s: 2.0,
                offset_deg: 90.0,
            },
        ];
        let faults = Faults(&faults);
        assert!(!faults.lidar_silent(9.99) && faults.lidar_silent(10.0));
        assert!(faults.lidar_silent(14.99) && !faults.lidar_silent(15.0));
        assert!(!faults.gps_silent(12.0));
        assert_eq!(faults.gps_offset(21.0).x, 20.0);
        assert_eq!(faults.gps_offset(23.5).x, 0.0);
        assert!((faults.compass_offset(31.0) - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        assert_eq!(faults.compass_offset(29.0), 0.0);
    }

    #[test]
    fn faults_are_read_from_a_scenario_table_and_checked() {
        let f: Fault = toml::from_str(
            "kind = \"gps_jump\"\nfrom_s = 5.0\nduration_s = 2.0\noffset_m = [20.0, 0.0]",
        )
        .unwrap();
        assert!(f.validate().is_ok());
        let bad: Result<Fault, _> = toml::from_str("kind = \"gps_jump\"\nfrom_s = 5.0");
        assert!(bad.is_err());
        let backwards = Fault::GpsOutage {
            from_s: 5.0,
            duration_s: -1.0,
        };
        assert_eq!(
            backwards.validate().unwrap_err().to_string(),
            "duration_s = -1 must be above 0"
        );
        let no_number = Fault::CompassJump {
            from_s: 5.0,
            duration_s: 1.0,
            offset_deg: f64::NAN,
        };
        assert_eq!(no_number.validate().unwrap_err().key, "offset_deg");
    }
}
