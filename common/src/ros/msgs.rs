//! The ROS message types pylonloc reads and writes, each decoded by one function for
//! both wire encodings (ROS 1 and CDR) and written as CDR (ROS 2).

use super::wire::{CdrWriter, Encoding, WireError, WireReader};

pub const POINT_CLOUD2: &str = "sensor_msgs/msg/PointCloud2";
pub const ODOMETRY: &str = "nav_msgs/msg/Odometry";
pub const NAV_SAT_FIX: &str = "sensor_msgs/msg/NavSatFix";
pub const POSE_WITH_COVARIANCE_STAMPED: &str = "geometry_msgs/msg/PoseWithCovarianceStamped";
pub const UINT8_MULTI_ARRAY: &str = "std_msgs/msg/UInt8MultiArray";

/// `sensor_msgs/PointCloud2` in ROS 1 spelling, `sensor_msgs/msg/PointCloud2` in ROS 2:
/// the same type.
pub fn normalize_type(name: &str) -> String {
    match name.split_once('/') {
        Some((pkg, rest)) if !rest.starts_with("msg/") => format!("{pkg}/msg/{rest}"),
        _ => name.to_owned(),
    }
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct Header {
    pub stamp_ns: u64,
    pub frame_id: String,
}

impl Header {
    fn read(r: &mut WireReader<'_>, encoding: Encoding) -> Result<Self, WireError> {
        let (sec, nsec) = match encoding {
            Encoding::Ros1 => {
                let _seq = r.u32()?;
                (i64::from(r.u32()?), r.u32()?)
            }
            Encoding::Cdr => (i64::from(r.i32()?), r.u32()?),
        };
        let stamp_ns = u64::try_from(sec)
            .ok()
            .and_then(|s| s.checked_mul(1_000_000_000))
            .and_then(|s| s.checked_add(u64::from(nsec)))
            .ok_or_else(|| r.error(format!("stamp {sec} s {nsec} ns is before 1970")))?;
        Ok(Self {
            stamp_ns,
            frame_id: r.string()?,
        })
    }

    fn write(&self, w: &mut CdrWriter) {
        w.i32((self.stamp_ns / 1_000_000_000) as i32);
        w.u32((self.stamp_ns % 1_000_000_000) as u32);
        w.string(&self.frame_id);
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct PointField {
    pub name: String,
    pub offset: u32,
    pub datatype: u8,
    pub count: u32,
}

#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud2<'a> {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub fields: Vec<PointField>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    pub data: &'a [u8],
    pub is_dense: bool,
}

impl<'a> PointCloud2<'a> {
    pub fn decode(buf: &'a [u8], encoding: Encoding) -> Result<Self, WireError> {
        let mut r = WireReader::new(buf, encoding)?;
        let header = Header::read(&mut r, encoding)?;
        let height = r.u32()?;
        let width = r.u32()?;
        // name (4 + 1), offset, datatype, count: at least 14 bytes each.
        let n = r.len(14)?;
        let mut fields = Vec::with_capacity(n);
        for _ in 0..n {
            fields.push(PointField {
                name: r.string()?,
                offset: r.u32()?,
                datatype: r.u8()?,
                count: r.u32()?,
            });
        }
        let is_bigendian = r.u8()? != 0;
        let point_step = r.u32()?;
        let row_step = r.u32()?;
        let len = r.len(1)?;
        let data = r.bytes(len)?;
        let is_dense = r.u8()? != 0;
        Ok(Self {
            header,
            height,
            width,
            fields,
            is_bigendian,
            point_step,
            row_step,
            data,
            is_dense,
        })
    }

    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.header.write(&mut w);
        w.u32(self.height);
        w.u32(self.width);
        w.u32(self.fields.len() as u32);
        for f in &self.fields {
            w.string(&f.name);
            w.u32(f.offset);
            w.u8(f.datatype);
            w.u32(f.count);
        }
        w.u8(self.is_bigendian.into());
        w.u32(self.point_step);
        w.u32(self.row_step);
        w.byte_seq(self.data.len(), |b| b.extend_from_slice(self.data));
        w.u8(self.is_dense.into());
        w.into_bytes()
    }
}

/// `nav_msgs/Odometry`; the quaternion is x, y, z, w as on the wire.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub position: [f64; 3],
    pub orientation: [f64; 4],
    pub pose_covariance: Vec<f64>,
    pub linear: [f64; 3],
    pub angular: [f64; 3],
    pub twist_covariance: Vec<f64>,
}

impl Odometry {
    pub fn decode(buf: &[u8], encoding: Encoding) -> Result<Self, WireError> {
        let mut r = WireReader::new(buf, encoding)?;
        Ok(Self {
            header: Header::read(&mut r, encoding)?,
            child_frame_id: r.string()?,
            position: r.f64s()?,
            orientation: r.f64s()?,
            pose_covariance: r.f64s::<36>()?.to_vec(),
            linear: r.f64s()?,
            angular: r.f64s()?,
            twist_covariance: r.f64s::<36>()?.to_vec(),
        })
    }

    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.header.write(&mut w);
        w.string(&self.child_frame_id);
        w.f64s(&self.position);
        w.f64s(&self.orientation);
        w.f64s(&padded::<36>(&self.pose_covariance));
        w.f64s(&self.linear);
        w.f64s(&self.angular);
        w.f64s(&padded::<36>(&self.twist_covariance));
        w.into_bytes()
    }
}

fn padded<const N: usize>(v: &[f64]) -> [f64; N] {
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(v) {
        *o = *x;
    }
    out
}

/// `sensor_msgs/NavSatFix`.
#[derive(Debug, Clone, PartialEq)]
pub struct NavSatFix {
    pub header: Header,
    /// -1 no fix, 0 fix, 1 SBAS, 2 GBAS (RTK).
    pub status: i8,
    pub latitude: f64,
    pub longitude: f64,
    pub altitude: f64,
    pub position_covariance: [f64; 9],
    /// 0 unknown, 1 approximated, 2 diagonal known, 3 known.
    pub covariance_type: u8,
}

impl NavSatFix {
    pub fn decode(buf: &[u8], encoding: Encoding) -> Result<Self, WireError> {
        let mut r = WireReader::new(buf, encoding)?;
        let header = Header::read(&mut r, encoding)?;
        let status = r.u8()? as i8;
        let _service = r.u16()?;
        Ok(Self {
            header,
            status,
            latitude: r.f64()?,
            longitude: r.f64()?,
            altitude: r.f64()?,
            position_covariance: r.f64s()?,
            covariance_type: r.u8()?,
        })
    }
}

/// geometry_msgs/PoseWithCovarianceStamped: a tower fix as ROS tools show it.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseWithCovarianceStamped {
    pub header: Header,
    pub position: [f64; 3],
    pub orientation: [f64; 4],
    pub covariance: [f64; 36],
}

impl PoseWithCovarianceStamped {
    pub fn decode(buf: &[u8], encoding: Encoding) -> Result<Self, WireError> {
        let mut r = WireReader::new(buf, encoding)?;
        Ok(Self {
            header: Header::read(&mut r, encoding)?,
            position: r.f64s()?,
            orientation: r.f64s()?,
            covariance: r.f64s()?,
        })
    }

    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.header.write(&mut w);
        w.f64s(&self.position);
        w.f64s(&self.orientation);
        w.f64s(&self.covariance);
        w.into_bytes()
    }
}

/// std_msgs/UInt8MultiArray with one dimension, whose label names what the bytes
/// are: how pylonloc's own encoding of a message travels in a ROS 2 recording
/// (every ROS tool can read and play it, and passes it on untouched).
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledBytes<'a> {
    pub label: String,
    pub data: &'a [u8],
}

impl<'a> LabelledBytes<'a> {
    pub fn decode(buf: &'a [u8], encoding: Encoding) -> Result<Self, WireError> {
        let mut r = WireReader::new(buf, encoding)?;
        let dims = r.len(12)?;
        let mut label = String::new();
        for i in 0..dims {
            let name = r.string()?;
            let _size = r.u32()?;
            let _stride = r.u32()?;
            if i == 0 {
                label = name;
            }
        }
        let _data_offset = r.u32()?;
        let len = r.len(1)?;
        Ok(Self {
            label,
            data: r.bytes(len)?,
        })
    }

    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        let len = self.data.len() as u32;
        w.u32(1);
        w.string(&self.label);
        w.u32(len);
        w.u32(len);
        w.u32(0);
        w.byte_seq(self.data.len(), |b| b.extend_from_slice(self.data));
        w.into_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ros1_and_ros2_type_names_are_one_type() {
        assert_eq!(normalize_type("sensor_msgs/PointCloud2"), POINT_CLOUD2);
        assert_eq!(normalize_type(POINT_CLOUD2), POINT_CLOUD2);
        assert_eq!(normalize_type("nav_msgs/Odometry"), ODOMETRY);
    }

    #[test]
    fn odometry_survives_a_cdr_round_trip() {
        let odom = Odometry {
            header: Header {
                stamp_ns: 1_700_000_000_123_456_789,
                frame_id: "uav1/pylonloc_origin".into(),
            },
            child_frame_id: "uav1/fcu".into(),
            position: [1.0, -2.0, 3.5],
            orientation: [0.0, 0.0, 0.38268343, 0.92387953],
            pose_covariance: (0..36).map(f64::from).collect(),
            linear: [0.1, 0.2, 0.3],
            angular: [0.0, 0.0, 0.5],
            twist_covariance: vec![0.0; 36],
        };
        assert_eq!(
            Odometry::decode(&odom.encode(), Encoding::Cdr).unwrap(),
            odom
        );
    }

    #[test]
    fn pose_with_covariance_and_labelled_bytes_survive_a_cdr_round_trip() {
        let pose = PoseWithCovarianceStamped {
            header: Header {
                stamp_ns: 1_700_000_000_000_000_001,
                frame_id: "uav1/pylonloc_origin".into(),
            },
            position: [1.0, 2.0, 3.0],
            orientation: [0.0, 0.0, 0.0, 1.0],
            covariance: std::array::from_fn(|i| i as f64),
        };
        let cdr = pose.encode();
        assert_eq!(
            PoseWithCovarianceStamped::decode(&cdr, Encoding::Cdr).unwrap(),
            pose
        );
        // Odd lengths: the array's padding must not leak into the bytes.
        let bytes = LabelledBytes {
            label: "pylonloc-native-1".into(),
            data: &[1, 2, 3, 4, 5],
        };
        let cdr = bytes.encode();
        assert_eq!(LabelledBytes::decode(&cdr, Encoding::Cdr).unwrap(), bytes);
    }
}
