//! What the bridge puts on the wire (pylonloc wire format, version 1; the
//! reference is docs/wire.md): every topic of a UAV under the key
//! `<prefix>/<uav>/<topic>`, its payload a ROS 2 message in CDR (so any ROS 2 or
//! zenoh client decodes it with the standard definitions), and beside it, as the
//! sample's attachment, a fixed 40-byte header with what ROS messages do not carry:
//! the pipeline's sequence number and the times to measure the link by.

use crate::invalid::Invalid;
use crate::msg::{Estimate, Header, PointXYZI, TowerFix};
use crate::ros::convert;
use crate::ros::msgs::{self, Odometry, PointCloud2, PoseWithCovarianceStamped};
use crate::ros::pointcloud2::{decode_points, xyzi_cloud};
use crate::ros::wire::Encoding;

pub const VERSION: u8 = 1;
const MAGIC: [u8; 3] = *b"PYL";
pub const ATTACHMENT_LEN: usize = 40;

/// The payload types on the wire, one per topic; the sample's encoding says which
/// (`application/cdr;<schema>` or `application/json;<schema>`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WireType {
    /// nav_msgs/msg/Odometry: `estimate`, `gps_only`.
    Odometry,
    /// geometry_msgs/msg/PoseWithCovarianceStamped: `fix` (valid fixes only).
    TowerFix,
    /// sensor_msgs/msg/PointCloud2 (x, y, z, intensity): `scan`, downsampled.
    Cloud,
    /// The launcher's status report as JSON (`pylonloc status --json`): `status`.
    Status,
}

impl WireType {
    pub const ALL: [WireType; 4] = [
        WireType::Odometry,
        WireType::TowerFix,
        WireType::Cloud,
        WireType::Status,
    ];

    /// The schema part of the encoding.
    pub fn schema(self) -> &'static str {
        match self {
            WireType::Odometry => crate::ros::msgs::ODOMETRY,
            WireType::TowerFix => crate::ros::msgs::POSE_WITH_COVARIANCE_STAMPED,
            WireType::Cloud => crate::ros::msgs::POINT_CLOUD2,
            WireType::Status => "pylonloc/status",
        }
    }

    pub fn is_json(self) -> bool {
        self == WireType::Status
    }

    /// From the schema of a received sample's encoding.
    pub fn from_schema(schema: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.schema() == schema)
    }
}

/// The key of `topic` of UAV `uav` under `prefix`.
pub fn key(prefix: &str, uav: &str, topic: &str) -> String {
    format!("{prefix}/{uav}/{topic}")
}

/// A UAV name or key prefix must be one plain key chunk path: no wildcards, no
/// empty chunks, nothing a key expression treats specially.
pub fn check_name(what: &str, name: &str, slashes: bool) -> Result<(), Invalid> {
    let chunk_ok = |c: &str| {
        !c.is_empty()
            && c.bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
    };
    let ok = if slashes {
        name.split('/').all(chunk_ok)
    } else {
        chunk_ok(name)
    };
    if ok {
        return Ok(());
    }
    let shape = if slashes {
        "non-empty chunks, separated by `/`, of "
    } else {
        "a non-empty run of "
    };
    let why = format!("must be {shape}[A-Za-z0-9_.-]");
    Err(Invalid::other(what, format!("`{name}`"), why))
}

/// The attachment of every sample, little-endian:
/// bytes 0..3 `PYL`, 3 version, 4..8 zero, 8..16 `seq`, 16..24 `stamp_ns`,
/// 24..32 `published_ns`, 32..40 `sent_ns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WireHeader {
    /// The pipeline's sequence number of the message (`Header::seq`).
    pub seq: u64,
    /// Capture time, ns since the Unix epoch (also in the ROS header's stamp).
    pub stamp_ns: u64,
    /// CLOCK_MONOTONIC when the producing stage published it on the UAV (0: not
    /// known). Comparable with a receiver's clock only on the same machine.
    pub published_ns: u64,
    /// CLOCK_MONOTONIC when the bridge handed it to zenoh.
    pub sent_ns: u64,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error("attachment of {0} bytes, not {ATTACHMENT_LEN}")]
    Length(usize),
    #[error("attachment does not start with `PYL` (not pylonloc's wire format)")]
    Magic,
    #[error("wire format version {0}, this pylonloc reads version {VERSION}")]
    Version(u8),
}

impl WireHeader {
    /// The wire header of a pipeline message: its seq and stamp, and when the last
    /// stage of its trace finished it.
    pub fn of(header: &Header, sent_ns: u64) -> Self {
        Self {
            seq: header.seq,
            stamp_ns: header.stamp_ns,
            published_ns: header.trace.entries().last().map_or(0, |e| e.done_ns),
            sent_ns,
        }
    }

    pub fn encode(&self) -> [u8; ATTACHMENT_LEN] {
        let mut b = [0u8; ATTACHMENT_LEN];
        b[..3].copy_from_slice(&MAGIC);
        b[3] = VERSION;
        for (i, v) in [self.seq, self.stamp_ns, self.published_ns, self.sent_ns]
            .into_iter()
            .enumerate()
        {
            b[8 + 8 * i..16 + 8 * i].copy_from_slice(&v.to_le_bytes());
        }
        b
    }

    pub fn decode(b: &[u8]) -> Result<Self, WireError> {
        if b.len() != ATTACHMENT_LEN {
            return Err(WireError::Length(b.len()));
        }
        if b[..3] != MAGIC {
            return Err(WireError::Magic);
        }
        if b[3] != VERSION {
            return Err(WireError::Version(b[3]));
        }
        let word = |i: usize| {
            let mut w = [0u8; 8];
            w.copy_from_slice(&b[8 + 8 * i..16 + 8 * i]);
            u64::from_le_bytes(w)
        };
        Ok(Self {
            seq: word(0),
            stamp_ns: word(1),
            published_ns: word(2),
            sent_ns: word(3),
        })
    }
}

fn ros_header(stamp_ns: u64, frame_id: &str) -> msgs::Header {
    msgs::Header {
        stamp_ns,
        frame_id: frame_id.to_owned(),
    }
}

/// `estimate` and `gps_only`: nav_msgs/Odometry, the pose in `frame_id`.
pub fn estimate_payload(est: &Estimate, stamp_ns: u64, frame_id: &str) -> Vec<u8> {
    convert::estimate(est, ros_header(stamp_ns, frame_id)).encode()
}

/// `fix`: a valid tower fix as geometry_msgs/PoseWithCovarianceStamped; None for
/// a scan without one (nothing is sent).
pub fn fix_payload(fix: &TowerFix, stamp_ns: u64, frame_id: &str) -> Option<Vec<u8>> {
    convert::tower_fix(fix, ros_header(stamp_ns, frame_id)).map(|p| p.encode())
}

/// `scan`: sensor_msgs/PointCloud2, one row of x, y, z, intensity; `bytes` is
/// the caller's scratch for the point data.
pub fn cloud_payload(
    points: &[PointXYZI],
    stamp_ns: u64,
    frame_id: &str,
    bytes: &mut Vec<u8>,
) -> Vec<u8> {
    xyzi_cloud(ros_header(stamp_ns, frame_id), points, None, bytes).encode()
}

/// An `estimate` or `gps_only` payload back as an estimate, with its ROS header.
pub fn estimate_of(payload: &[u8], gps_only: bool) -> Result<(msgs::Header, Estimate), String> {
    let ros = Odometry::decode(payload, Encoding::Cdr).map_err(|e| e.to_string())?;
    let est = convert::estimate_from_ros(&ros, gps_only)
        .ok_or("the pose is not finite or the orientation not a rotation")?;
    Ok((ros.header, est))
}

/// Any payload as JSON (`pylonloc echo --remote --json`): the ROS message's
/// fields; clouds as their point count; the status report as it is.
pub fn to_json(kind: WireType, payload: &[u8]) -> Result<serde_json::Value, String> {
    let header =
        |h: &msgs::Header| serde_json::json!({"stamp_ns": h.stamp_ns, "frame_id": h.frame_id});
    Ok(match kind {
        WireType::Odometry => {
            let m = Odometry::decode(payload, Encoding::Cdr).map_err(|e| e.to_string())?;
            serde_json::json!({
                "header": header(&m.header),
                "child_frame_id": m.child_frame_id,
                "position": m.position,
                "orientation": m.orientation,
                "pose_covariance": m.pose_covariance,
                "linear": m.linear,
                "twist_covariance": m.twist_covariance,
            })
        }
        WireType::TowerFix => {
            let m = PoseWithCovarianceStamped::decode(payload, Encoding::Cdr)
                .map_err(|e| e.to_string())?;
            serde_json::json!({
                "header": header(&m.header),
                "position": m.position,
                "orientation": m.orientation,
                "covariance": m.covariance.to_vec(),
            })
        }
        WireType::Cloud => {
            let m = PointCloud2::decode(payload, Encoding::Cdr).map_err(|e| e.to_string())?;
            let mut points = Vec::new();
            decode_points(&m, usize::MAX, &mut points).map_err(|e| e.to_string())?;
            serde_json::json!({"header": header(&m.header), "points": points.len()})
        }
        WireType::Status => serde_json::from_slice(payload).map_err(|e| e.to_string())?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_attachment_round_trips_and_refuses_what_is_not_version_1() {
        let h = WireHeader {
            seq: 7,
            stamp_ns: 1_700_000_000_123_456_789,
            published_ns: 42,
            sent_ns: 43,
        };
        let b = h.encode();
        assert_eq!(&b[..4], b"PYL\x01");
        assert_eq!(u64::from_le_bytes(b[8..16].try_into().unwrap()), 7);
        assert_eq!(WireHeader::decode(&b), Ok(h));
        assert_eq!(WireHeader::decode(&b[..39]), Err(WireError::Length(39)));
        let mut other = b;
        other[3] = 2;
        assert_eq!(WireHeader::decode(&other), Err(WireError::Version(2)));
        other[0] = b'X';
        assert_eq!(WireHeader::decode(&other), Err(WireError::Magic));
    }

    #[test]
    fn names_with_wildcards_or_empty_chunks_are_refused() {
        assert!(check_name("uav", "uav1", false).is_ok());
        assert!(check_name("prefix", "pylonloc/team-a", true).is_ok());
        for bad in ["", "uav*", "a/b", "$x", "uav 1"] {
            assert!(check_name("uav", bad, false).is_err(), "{bad}");
        }
        for bad in ["", "a//b", "/a", "a/**", "a/"] {
            assert!(check_name("prefix", bad, true).is_err(), "{bad}");
        }
        assert_eq!(
            check_name("uav", "uav 1", false).unwrap_err().to_string(),
            "uav = `uav 1` must be a non-empty run of [A-Za-z0-9_.-]"
        );
        for t in WireType::ALL {
            assert_eq!(WireType::from_schema(t.schema()), Some(t));
        }
    }
}
