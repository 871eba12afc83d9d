//! pylonloc's own, exact form of a message in a recording, written beside its ROS
//! form. ROS types cannot carry what a bit-for-bit replay needs: the header's
//! sequence number, the sensor pose at capture, the cloud layout, NaN accuracies,
//! the tower fix's status and every bit of an f64 through a quaternion. This can:
//! the header and payload as they were in shared memory (postcard, little-endian
//! IEEE floats), with the recording pipeline's epoch so a replay can move the
//! stamps to its own clock exactly.
//!
//! In MCAP it travels as std_msgs/UInt8MultiArray on `<topic>/native`, its one
//! dimension labelled [`LABEL`], so every ROS tool reads and plays the file. The
//! label's number changes whenever a message type's fields change.

use crate::msg::{Estimate, Header, Odometry, TowerFix};
use crate::ros::msgs::LabelledBytes;
use crate::ros::Encoding;

/// The label of a native message's bytes; a replay ignores any other (2: the
/// odometry carries the gyro rate).
pub const LABEL: &str = "pylonloc-native-2";

/// The suffix of the topic that carries a topic's native form.
pub const TOPIC_SUFFIX: &str = "/native";

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum NativePayload {
    /// A cloud's points are in the PointCloud2 beside it (f32, exact); this is how
    /// many there were.
    Cloud {
        points: u32,
    },
    Odometry(Odometry),
    Estimate(Box<Estimate>),
    TowerFix(TowerFix),
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct NativeRecord {
    /// The recording pipeline's epoch (ns since the Unix epoch).
    pub epoch_ns: u64,
    pub header: Header,
    pub payload: NativePayload,
}

#[derive(Debug, thiserror::Error)]
#[error("pylonloc native record: {0}")]
pub struct NativeError(String);

impl NativeRecord {
    pub fn encode(&self) -> Result<Vec<u8>, NativeError> {
        postcard::to_allocvec(self).map_err(|e| NativeError(e.to_string()))
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, NativeError> {
        let (record, rest) =
            postcard::take_from_bytes(bytes).map_err(|e| NativeError(e.to_string()))?;
        if !rest.is_empty() {
            return Err(NativeError(format!(
                "{} bytes after the record (another version of pylonloc wrote it?)",
                rest.len()
            )));
        }
        Ok(record)
    }

    /// The CDR of the std_msgs/UInt8MultiArray that carries it in a recording.
    pub fn to_cdr(&self) -> Result<Vec<u8>, NativeError> {
        let bytes = self.encode()?;
        Ok(LabelledBytes {
            label: LABEL.into(),
            data: &bytes,
        }
        .encode())
    }

    /// A record from its recorded UInt8MultiArray; another label is refused.
    pub fn from_cdr(cdr: &[u8], encoding: Encoding) -> Result<Self, NativeError> {
        let bytes = LabelledBytes::decode(cdr, encoding).map_err(|e| NativeError(e.to_string()))?;
        if bytes.label != LABEL {
            return Err(NativeError(format!(
                "labelled `{}`, not `{LABEL}`: written by another version of pylonloc",
                bytes.label
            )));
        }
        Self::decode(bytes.data)
    }

    /// The header stamp moved from the recording's epoch to `epoch_ns`, exactly.
    pub fn stamp_on(&self, epoch_ns: u64) -> u64 {
        epoch_ns.wrapping_add(self.header.stamp_ns.wrapping_sub(self.epoch_ns))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{CloudLayout, FrameId, OdometrySource, Pose, TraceEntry};

    fn record() -> NativeRecord {
        let mut header = Header {
            seq: 42,
            stamp_ns: 1_797_000_000_123_456_789,
            frame_id: FrameId::new("uav1/os_sensor"),
            pose: Pose {
                x: 1.0,
                y: -2.5,
                z: 10.0,
                roll: 0.01,
                pitch: -0.02,
                yaw: 3.0,
            },
            layout: CloudLayout {
                width: 2048,
                height: 128,
                sweep_ns: 100_000_000,
            },
            ..Default::default()
        };
        header.trace.push(TraceEntry {
            stage_id: 3,
            received_ns: 5,
            done_ns: 7,
            ..Default::default()
        });
        NativeRecord {
            epoch_ns: 1_797_000_000_000_000_000,
            header,
            payload: NativePayload::Odometry(Odometry {
                source: OdometrySource::FlightController,
                x: 0.1 + 0.2,
                horizontal_sigma: f64::NAN,
                heading: -std::f64::consts::PI,
                ..Default::default()
            }),
        }
    }

    #[test]
    fn a_record_comes_back_bit_for_bit() {
        let r = record();
        let back = NativeRecord::decode(&r.encode().unwrap()).unwrap();
        assert_eq!(back.epoch_ns, r.epoch_ns);
        assert_eq!(back.header.seq, 42);
        assert_eq!(back.header.pose, r.header.pose);
        assert_eq!(back.header.layout, r.header.layout);
        assert_eq!(back.header.trace, r.header.trace);
        assert_eq!(back.header.frame_id, r.header.frame_id);
        let (NativePayload::Odometry(a), NativePayload::Odometry(b)) = (&back.payload, &r.payload)
        else {
            panic!("{back:?}");
        };
        assert_eq!(a.x.to_bits(), b.x.to_bits());
        assert!(a.horizontal_sigma.is_nan());
        assert_eq!(a.source, OdometrySource::FlightController);
        assert_eq!(back.stamp_on(r.epoch_ns + 7), r.header.stamp_ns + 7);
    }

    /// The bytes of a fixed record. A change here means a message type changed:
    /// bump the number in `LABEL`, so that a replay refuses the old files instead of
    /// reading them wrongly.
    #[test]
    fn the_encoding_is_the_one_the_label_names() {
        let bytes = record().encode().unwrap();
        let digest = bytes.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        assert_eq!(
            (bytes.len(), digest),
            (230, 15_242_618_485_270_662_149),
            "the native encoding changed: bump LABEL"
        );
    }

    #[test]
    fn damaged_records_are_errors() {
        let bytes = record().encode().unwrap();
        assert!(NativeRecord::decode(&bytes[..bytes.len() - 3]).is_err());
        let mut longer = bytes.clone();
        longer.push(0);
        assert!(NativeRecord::decode(&longer).is_err());
        let mut bad_enum = bytes;
        // The payload variant before the odometry (its source and 13 f64): a wild
        // variant is refused.
        let at = bad_enum.len() - 106;
        bad_enum[at] = 0x7f;
        assert!(NativeRecord::decode(&bad_enum).is_err());
    }
}
