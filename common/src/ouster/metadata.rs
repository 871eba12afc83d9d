//! The sensor's metadata JSON, as the sensor reports it (`GET /api/v1/sensor/metadata`)
//! and ouster-sdk / ouster-ros store it beside every recording. Two layouts exist:
//! the flat one of firmware 2.0-2.3 (`beam_altitude_angles`, `data_format`, ... at the
//! top) and the nested one of firmware 2.4+ (`beam_intrinsics`, `lidar_data_format`,
//! `config_params`, `sensor_info`, `lidar_intrinsics`). Both are read; every error
//! names the file and the field.

use std::path::Path;

use nalgebra::Matrix4;
use serde_json::Value;

use super::packet::LidarProfile;
use crate::invalid::Invalid;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {reason}")]
pub struct MetadataError {
    pub file: String,
    pub reason: String,
}

/// What decoding and projecting a sensor's packets needs.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorInfo {
    pub prod_line: String,
    pub prod_sn: String,
    pub firmware: String,
    /// Changes on every sensor restart; eUDP packets carry it.
    pub init_id: u32,
    /// e.g. "1024x10": columns per frame x frames per second.
    pub lidar_mode: String,
    pub frame_rate_hz: f64,
    pub profile: LidarProfile,
    pub columns_per_frame: usize,
    pub columns_per_packet: usize,
    pub pixels_per_column: usize,
    /// First and last measurement id the sensor sends (inclusive; wraps when first > last).
    pub column_window: (usize, usize),
    /// Destaggering: row u of the staggered image moves right by this many columns.
    pub pixel_shift_by_row: Vec<i32>,
    pub beam_altitude_deg: Vec<f64>,
    pub beam_azimuth_deg: Vec<f64>,
    /// Beam origin relative to the lidar origin (translation in mm).
    pub beam_to_lidar: Matrix4<f64>,
    /// Lidar frame to the sensor frame of the housing (translation in mm).
    pub lidar_to_sensor: Matrix4<f64>,
    pub udp_port_lidar: Option<u16>,
}

impl SensorInfo {
    /// The metadata file a launch file names under `key`, or the refusal.
    pub fn from_param(key: &str, path: &str) -> Result<Self, Invalid> {
        if path.is_empty() {
            let why = "the sensor's metadata JSON is required";
            return Err(Invalid::other(key, "", why));
        }
        Self::from_file(Path::new(path)).map_err(|e| Invalid::other(key, "", e))
    }

    pub fn from_file(path: &Path) -> Result<Self, MetadataError> {
        let text = std::fs::read_to_string(path).map_err(|e| MetadataError {
            file: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// `origin` names the source in errors (a file name).
    pub fn from_json(text: &str, origin: &str) -> Result<Self, MetadataError> {
        let err = |reason: String| MetadataError {
            file: origin.to_string(),
            reason,
        };
        let root: Value = serde_json::from_str(text)
            .map_err(|e| err(format!("line {}, column {}: {e}", e.line(), e.column())))?;
        let doc = Doc { root: &root };
        let info = doc.read().map_err(err)?;
        info.validate().map_err(err)?;
        Ok(info)
    }

    /// Measurement ids the sensor sends per frame.
    pub fn columns_in_window(&self) -> usize {
        let (first, last) = self.column_window;
        if first <= last {
            last - first + 1
        } else {
            self.columns_per_frame - first + last + 1
        }
    }

    pub fn in_window(&self, measurement_id: usize) -> bool {
        let (first, last) = self.column_window;
        if first <= last {
            (first..=last).contains(&measurement_id)
        } else {
            measurement_id >= first || measurement_id <= last
        }
    }

    /// Nominal time of one frame, ns.
    pub fn frame_period_ns(&self) -> u64 {
        (1e9 / self.frame_rate_hz).round() as u64
    }

    fn validate(&self) -> Result<(), String> {
        let (w, h) = (self.columns_per_frame, self.pixels_per_column);
        if ![512, 1024, 2048, 4096].contains(&w) {
            return Err(format!(
                "columns_per_frame: {w} is not 512, 1024, 2048 or 4096"
            ));
        }
        if !(1..=256).contains(&h) {
            return Err(format!("pixels_per_column: {h} is not in 1..=256"));
        }
        if self.columns_per_packet == 0
            || self.columns_per_packet > super::frame::MAX_COLUMNS_PER_PACKET
            || !w.is_multiple_of(self.columns_per_packet)
        {
            return Err(format!(
                "columns_per_packet: {} is not a divisor of columns_per_frame {w} in 1..={}",
                self.columns_per_packet,
                super::frame::MAX_COLUMNS_PER_PACKET
            ));
        }
        for (name, len) in [
            ("beam_altitude_angles", self.beam_altitude_deg.len()),
            ("beam_azimuth_angles", self.beam_azimuth_deg.len()),
            ("pixel_shift_by_row", self.pixel_shift_by_row.len()),
        ] {
            if len != h {
                return Err(format!("{name}: {len} values for {h} pixels per column"));
            }
        }
        let (first, last) = self.column_window;
        if first >= w || last >= w {
            return Err(format!("column_window: [{first}, {last}] outside 0..{w}"));
        }
        if !(self.frame_rate_hz > 0.0 && self.frame_rate_hz <= 100.0) {
            return Err(format!("lidar_mode: frame rate {} Hz", self.frame_rate_hz));
        }
        Ok(())
    }
}

/// Looks each field up where either layout keeps it.
struct Doc<'a> {
    root: &'a Value,
}

impl Doc<'_> {
    fn find<P: AsRef<str>>(&self, paths: &[P]) -> Option<&Value> {
        paths.iter().find_map(|p| self.root.pointer(p.as_ref()))
    }

    fn required<P: AsRef<str>>(&self, name: &str, paths: &[P]) -> Result<&Value, String> {
        self.find(paths).ok_or_else(|| {
            let places: Vec<&str> = paths.iter().map(AsRef::as_ref).collect();
            format!("missing field `{name}` (looked at {})", places.join(", "))
        })
    }

    fn usize<P: AsRef<str>>(&self, name: &str, paths: &[P]) -> Result<usize, String> {
        let v = self.required(name, paths)?;
        v.as_u64()
            .map(|n| n as usize)
            .ok_or_else(|| format!("field `{name}`: expected a non-negative integer, got {v}"))
    }

    fn numbers<P: AsRef<str>>(&self, name: &str, paths: &[P]) -> Result<Vec<f64>, String> {
        let v = self.required(name, paths)?;
        let list = v
            .as_array()
            .ok_or_else(|| format!("field `{name}`: expected a list of numbers"))?;
        list.iter()
            .enumerate()
            .map(|(i, x)| {
                x.as_f64()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| format!("field `{name}`[{i}]: {x} is not a finite number"))
            })
            .collect()
    }

    fn string<P: AsRef<str>>(&self, paths: &[P]) -> String {
        match self.find(paths) {
            Some(Value::String(s)) => s.clone(),
            Some(Value::Number(n)) => n.to_string(),
            _ => String::new(),
        }
    }

    fn matrix<P: AsRef<str>>(
        &self,
        name: &str,
        paths: &[P],
    ) -> Result<Option<Matrix4<f64>>, String> {
        if self.find(paths).is_none() {
            return Ok(None);
        }
        let values = self.numbers(name, paths)?;
        if values.len() != 16 {
            return Err(format!(
                "field `{name}`: {} values, expected 16 (row-major 4x4)",
                values.len()
            ));
        }
        Ok(Some(Matrix4::from_row_slice(&values)))
    }

    fn read(&self) -> Result<SensorInfo, String> {
        const FMT: [&str; 2] = ["/lidar_data_format", "/data_format"];
        let fmt = |key: &str| FMT.map(|p| format!("{p}/{key}"));

        let profile_name = match self.find(&[
            "/lidar_data_format/udp_profile_lidar",
            "/data_format/udp_profile_lidar",
            "/config_params/udp_profile_lidar",
        ]) {
            Some(Value::String(s)) => s.clone(),
            Some(other) => return Err(format!("field `udp_profile_lidar`: {other} is not a name")),
            // Firmware before 2.2 knew only the legacy format and did not name it.
            None => "LEGACY".into(),
        };
        let profile: LidarProfile = profile_name
            .parse()
            .map_err(|e| format!("field `udp_profile_lidar`: {e}"))?;

        let columns_per_frame = self.usize("columns_per_frame", &fmt("columns_per_frame"))?;
        let columns_per_packet = self.usize("columns_per_packet", &fmt("columns_per_packet"))?;
        let pixels_per_column = self.usize("pixels_per_column", &fmt("pixels_per_column"))?;
        let window = self.numbers("column_window", &fmt("column_window"));
        let column_window = match window {
            Ok(w) if w.len() == 2 && w.iter().all(|x| *x >= 0.0 && x.fract() == 0.0) => {
                (w[0] as usize, w[1] as usize)
            }
            Ok(w) => {
                return Err(format!(
                    "field `column_window`: {w:?} is not two column indices"
                ))
            }
            // Older metadata without a window: the whole frame.
            Err(_) if self.find(&fmt("column_window")).is_none() => {
                (0, columns_per_frame.saturating_sub(1))
            }
            Err(e) => return Err(e),
        };
        let shifts = self.numbers("pixel_shift_by_row", &fmt("pixel_shift_by_row"))?;
        let pixel_shift_by_row = shifts
            .iter()
            .enumerate()
            .map(|(i, s)| {
                if s.fract() == 0.0 && s.abs() <= columns_per_frame as f64 {
                    Ok(*s as i32)
                } else {
                    Err(format!(
                        "field `pixel_shift_by_row`[{i}]: {s} is not a column shift"
                    ))
                }
            })
            .collect::<Result<Vec<_>, _>>()?;

        let beam_altitude_deg = self.numbers(
            "beam_altitude_angles",
            &[
                "/beam_intrinsics/beam_altitude_angles",
                "/beam_altitude_angles",
            ],
        )?;
        let beam_azimuth_deg = self.numbers(
            "beam_azimuth_angles",
            &[
                "/beam_intrinsics/beam_azimuth_angles",
                "/beam_azimuth_angles",
            ],
        )?;
        let beam_to_lidar = match self.matrix(
            "beam_to_lidar_transform",
            &[
                "/beam_intrinsics/beam_to_lidar_transform",
                "/beam_to_lidar_transform",
            ],
        )? {
            Some(m) => m,
            None => {
                // Before firmware 2.4 only the radial offset was given.
                let n = self.required(
                    "lidar_origin_to_beam_origin_mm",
                    &[
                        "/beam_intrinsics/lidar_origin_to_beam_origin_mm",
                        "/lidar_origin_to_beam_origin_mm",
                    ],
                )?;
                let n = n
                    .as_f64()
                    .filter(|n| n.is_finite())
                    .ok_or_else(|| format!("field `lidar_origin_to_beam_origin_mm`: {n}"))?;
                let mut m = Matrix4::identity();
                m[(0, 3)] = n;
                m
            }
        };
        let lidar_to_sensor = self
            .matrix(
                "lidar_to_sensor_transform",
                &[
                    "/lidar_intrinsics/lidar_to_sensor_transform",
                    "/lidar_to_sensor_transform",
                ],
            )?
            .ok_or("missing field `lidar_to_sensor_transform`")?;

        let lidar_mode = self.string(&["/config_params/lidar_mode", "/lidar_mode"]);
        let frame_rate_hz = match lidar_mode.split_once('x') {
            Some((cols, hz)) => {
                let cols: usize = cols
                    .parse()
                    .map_err(|_| format!("field `lidar_mode`: `{lidar_mode}` is not COLSxHZ"))?;
                if cols != columns_per_frame {
                    return Err(format!(
                        "field `lidar_mode`: `{lidar_mode}` disagrees with columns_per_frame {columns_per_frame}"
                    ));
                }
                hz.parse::<f64>()
                    .map_err(|_| format!("field `lidar_mode`: `{lidar_mode}` is not COLSxHZ"))?
            }
            None if lidar_mode.is_empty() => 10.0,
            None => return Err(format!("field `lidar_mode`: `{lidar_mode}` is not COLSxHZ")),
        };
        let init_id = self
            .find(&["/sensor_info/initialization_id", "/initialization_id"])
            .and_then(Value::as_u64)
            .unwrap_or(0) as u32;
        let udp_port_lidar = self
            .find(&["/config_params/udp_port_lidar", "/udp_port_lidar"])
            .and_then(Value::as_u64)
            .and_then(|p| u16::try_from(p).ok());

        Ok(SensorInfo {
            prod_line: self.string(&["/sensor_info/prod_line", "/prod_line"]),
            prod_sn: self.string(&["/sensor_info/prod_sn", "/prod_sn"]),
            firmware: self.string(&["/sensor_info/build_rev", "/build_rev"]),
            init_id,
            lidar_mode,
            frame_rate_hz,
            profile,
            columns_per_frame,
            columns_per_packet,
            pixels_per_column,
            column_window,
            pixel_shift_by_row,
            beam_altitude_deg,
            beam_azimuth_deg,
            beam_to_lidar,
            lidar_to_sensor,
            udp_port_lidar,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(h: usize, extra: &str) -> String {
        let angles = vec!["0.5"; h].join(",");
        let shifts = vec!["3"; h].join(",");
        format!(
            r#"{{"beam_altitude_angles":[{angles}],"beam_azimuth_angles":[{angles}],
            "lidar_origin_to_beam_origin_mm":27.67,
            "lidar_to_sensor_transform":[-1,0,0,0,0,-1,0,0,0,0,1,36.18,0,0,0,1],
            "lidar_mode":"1024x10",
            "data_format":{{"columns_per_frame":1024,"columns_per_packet":16,"pixels_per_column":{h},
            "pixel_shift_by_row":[{shifts}],"column_window":[0,1023]{extra}}}}}"#
        )
    }

    #[test]
    fn flat_layout_without_a_profile_is_legacy() {
        let info = SensorInfo::from_json(&flat(32, ""), "m.json").unwrap();
        assert_eq!(info.profile, LidarProfile::Legacy);
        assert_eq!(info.beam_to_lidar[(0, 3)], 27.67);
        assert_eq!(info.frame_rate_hz, 10.0);
        assert_eq!(info.columns_in_window(), 1024);
    }

    #[test]
    fn errors_name_the_file_and_the_field() {
        let bad = flat(32, "").replace("\"pixels_per_column\":32", "\"pixels_per_column\":64");
        let e = SensorInfo::from_json(&bad, "os.json").unwrap_err();
        assert_eq!(e.file, "os.json");
        assert!(
            e.reason.contains("beam_altitude_angles: 32 values for 64"),
            "{e}"
        );

        let e = SensorInfo::from_json(&flat(32, r#","udp_profile_lidar":"RNG99""#), "os.json")
            .unwrap_err();
        assert!(
            e.reason.contains("udp_profile_lidar") && e.reason.contains("RNG99"),
            "{e}"
        );

        let e = SensorInfo::from_json("{\"data_format\": [1,", "os.json").unwrap_err();
        assert!(e.reason.starts_with("line 1, column"), "{e}");
    }

    #[test]
    fn a_launch_file_key_without_a_readable_file_is_refused_under_its_name() {
        let e = SensorInfo::from_param("metadata", "")
            .unwrap_err()
            .to_string();
        assert_eq!(e, "metadata: the sensor's metadata JSON is required");
        let e = SensorInfo::from_param("metadata", "/nonexistent/os.json").unwrap_err();
        let e = e.to_string();
        assert!(
            e.starts_with("metadata: ") && e.contains("/nonexistent/os.json"),
            "{e}"
        );
    }

    #[test]
    fn wrapped_column_window() {
        let mut info = SensorInfo::from_json(&flat(32, ""), "m.json").unwrap();
        info.column_window = (1000, 23);
        assert_eq!(info.columns_in_window(), 48);
        assert!(info.in_window(1010) && info.in_window(5) && !info.in_window(500));
    }
}
