//! What a replay plays, as a stage's parameters say it: the log, which recorded
//! topic is which input, the frame and sweep of its scans and its speed. A value
//! that cannot be played is refused with the value, before anything is read.

use std::path::Path;

use super::headers::Headers;
use super::playback::Playback;
use super::replay::{ReplaySource, ReplayTopics};
use crate::geo::LocalFrame;
use crate::invalid::Invalid;
use crate::msg::FrameId;

/// Recorded scans decoded ahead of the stage at most (their points).
const DECODED_POINTS: usize = crate::msg::CLOUD_CAPACITY * 64;

#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayParams {
    /// The log: `.bag` (ROS 1), `.mcap`, or a ROS 2 bag directory with one `.mcap`.
    pub file: String,
    pub cloud_topic: String,
    /// nav_msgs/Odometry of the flight controller (attitude and heading for the scans
    /// and the heading filter).
    pub odometry_topic: String,
    /// nav_msgs/Odometry of GPS positions in the local frame ("" for none).
    pub gps_odometry_topic: String,
    /// sensor_msgs/NavSatFix ("" for none); needs `origin`.
    pub navsat_topic: String,
    /// Latitude, longitude (deg) and height (m) of the local frame's origin.
    pub origin: Option<[f64; 3]>,
    /// Frame id of the published scans ("" keeps the recorded one).
    pub frame_id: String,
    /// One rotation of the lidar, s, for clouds stamped when their sweep began with
    /// column 0 along -x of the cloud's frame, turning clockwise (an Ouster cloud in
    /// its sensor frame, as ouster-ros stamps it): icp then stamps a fix when the
    /// sweep passed the tower. 0: unknown, fixes keep the scan's stamp. A ROS cloud
    /// does not say it, and a recording of pylonloc's own carries its live value.
    pub sweep_s: f64,
    /// Real-time speed factor (2 = twice as fast).
    pub rate: f64,
}

impl Default for ReplayParams {
    fn default() -> Self {
        Self {
            file: String::new(),
            cloud_topic: "/uav1/os_cloud_nodelet/points".into(),
            odometry_topic: "/uav1/hw_api/odometry".into(),
            gps_odometry_topic: String::new(),
            navsat_topic: "/uav1/hw_api/gnss".into(),
            origin: None,
            frame_id: String::new(),
            sweep_s: 0.0,
            rate: 1.0,
        }
    }
}

impl ReplayParams {
    /// The log opened for playback (in real time at `rate`, or in `lockstep` at the
    /// pipeline's pace), and the headers its messages go out with.
    pub fn open(self, lockstep: bool) -> Result<(Playback, Headers), Invalid> {
        if self.file.is_empty() {
            return Err(Invalid::other("file", "", "no log file given"));
        }
        crate::invalid::finite("rate", self.rate)?;
        crate::invalid::positive("rate", self.rate)?;
        if !(0.0..1.0).contains(&self.sweep_s) {
            return Err(Invalid::other(
                "sweep_s",
                self.sweep_s,
                "is not a lidar's rotation time in s (0 for unknown, else below 1)",
            ));
        }
        let origin = match self.origin {
            Some(origin) => Some(LocalFrame::from_param("origin", origin)?),
            None if !self.navsat_topic.is_empty() => {
                return Err(Invalid::other(
                    "origin",
                    "",
                    format!(
                        "NavSatFix on `{}` needs the local frame's origin [lat, lon, height]",
                        self.navsat_topic
                    ),
                ))
            }
            None => None,
        };
        let topics = ReplayTopics {
            cloud: self.cloud_topic,
            odometry: self.odometry_topic,
            gps_odometry: self.gps_odometry_topic,
            navsat: self.navsat_topic,
        };
        let source = ReplaySource::open(Path::new(&self.file), topics, origin, DECODED_POINTS)
            .map_err(|e| Invalid::other("file", "", e))?;
        let rate = if lockstep { 1.0 } else { self.rate };
        let headers = Headers::new(
            (!self.frame_id.is_empty()).then(|| FrameId::new(&self.frame_id)),
            (self.sweep_s * 1e9).round() as u64,
        );
        Ok((Playback::new(source, rate), headers))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_replay_that_cannot_be_played_is_refused_with_its_value() {
        let refusal = |p: ReplayParams| p.open(false).err().map(|e| e.to_string());
        let log = |p: ReplayParams| ReplayParams {
            file: "flight.bag".into(),
            ..p
        };
        assert_eq!(
            refusal(ReplayParams::default()).as_deref(),
            Some("file: no log file given")
        );
        assert_eq!(
            refusal(log(ReplayParams {
                rate: 0.0,
                ..Default::default()
            }))
            .as_deref(),
            Some("rate = 0 must be above 0")
        );
        assert_eq!(
            refusal(log(ReplayParams {
                sweep_s: 1.5,
                ..Default::default()
            }))
            .as_deref(),
            Some("sweep_s = 1.5 is not a lidar's rotation time in s (0 for unknown, else below 1)")
        );
        let no_origin = refusal(log(ReplayParams::default())).unwrap();
        assert!(
            no_origin.starts_with("origin: NavSatFix on `/uav1/hw_api/gnss`"),
            "{no_origin}"
        );
        // Everything valid: the file itself is what is missing, named.
        let missing = refusal(log(ReplayParams {
            navsat_topic: String::new(),
            ..Default::default()
        }))
        .unwrap();
        assert!(
            missing.starts_with("file: ") && missing.contains("flight.bag"),
            "{missing}"
        );
    }
}
