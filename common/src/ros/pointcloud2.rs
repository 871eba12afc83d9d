//! Points out of a `sensor_msgs/PointCloud2`, found through its `fields[]` (name,
//! offset, datatype) and never through a fixed layout: Ouster's driver changed the
//! type of `ring` between releases, and other drivers order the fields differently.

use super::msgs::{Header, PointCloud2, PointField};
use crate::msg::{LidarReturn, PointXYZI};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudError {
    #[error("no `{0}` field (the cloud has {1})")]
    MissingField(&'static str, String),
    #[error("field `{name}` has datatype {datatype}, which is not a number type (1-8)")]
    BadDatatype { name: String, datatype: u8 },
    #[error("field `{name}` (bytes {offset}..{end}) does not fit in point_step {point_step}")]
    FieldOutsidePoint {
        name: String,
        offset: u32,
        end: u32,
        point_step: u32,
    },
    #[error("{width} x {height} points of {point_step} bytes need {need} bytes of data (row_step {row_step}), the message has {have}")]
    ShortData {
        width: u32,
        height: u32,
        point_step: u32,
        row_step: u32,
        need: u64,
        have: usize,
    },
    #[error("{points} points, more than the {capacity} a cloud topic holds")]
    TooLarge { points: u64, capacity: usize },
}

#[derive(Debug, Clone, Copy)]
struct Field {
    offset: usize,
    datatype: u8,
}

fn size_of(datatype: u8) -> Option<usize> {
    match datatype {
        1 | 2 => Some(1),
        3 | 4 => Some(2),
        5..=7 => Some(4),
        8 => Some(8),
        _ => None,
    }
}

impl Field {
    fn find(
        fields: &[PointField],
        names: &[&'static str],
        point_step: u32,
    ) -> Result<Option<Self>, CloudError> {
        let Some(f) = fields.iter().find(|f| names.contains(&f.name.as_str())) else {
            return Ok(None);
        };
        let size = size_of(f.datatype).ok_or_else(|| CloudError::BadDatatype {
            name: f.name.clone(),
            datatype: f.datatype,
        })?;
        let end = u64::from(f.offset) + size as u64;
        if end > u64::from(point_step) {
            return Err(CloudError::FieldOutsidePoint {
                name: f.name.clone(),
                offset: f.offset,
                end: end as u32,
                point_step,
            });
        }
        Ok(Some(Self {
            offset: f.offset as usize,
            datatype: f.datatype,
        }))
    }

    fn read(&self, point: &[u8], big_endian: bool) -> f32 {
        let b = &point[self.offset..];
        macro_rules! num {
            ($t:ty, $n:literal) => {{
                let mut a = [0u8; $n];
                a.copy_from_slice(&b[..$n]);
                if big_endian {
                    <$t>::from_be_bytes(a) as f32
                } else {
                    <$t>::from_le_bytes(a) as f32
                }
            }};
        }
        match self.datatype {
            1 => b[0] as i8 as f32,
            2 => b[0] as f32,
            3 => num!(i16, 2),
            4 => num!(u16, 2),
            5 => num!(i32, 4),
            6 => num!(u32, 4),
            7 => num!(f32, 4),
            _ => num!(f64, 8),
        }
    }
}

/// What a decoded cloud looked like.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CloudShape {
    pub width: u32,
    pub height: u32,
    /// Points with a NaN or infinite coordinate (missing returns), kept in place so an
    /// organised cloud stays organised; the filter stage drops and counts them.
    pub non_finite: usize,
}

/// Decodes x, y, z and an intensity (`intensity`, else `reflectivity`, else 0) into
/// `out`, which is cleared first. Refuses clouds above `capacity` points.
pub fn decode_points(
    cloud: &PointCloud2<'_>,
    capacity: usize,
    out: &mut Vec<PointXYZI>,
) -> Result<CloudShape, CloudError> {
    out.clear();
    let step = cloud.point_step;
    let field = |name: &'static str| -> Result<Field, CloudError> {
        Field::find(&cloud.fields, &[name], step)?.ok_or_else(|| {
            let have: Vec<_> = cloud.fields.iter().map(|f| f.name.as_str()).collect();
            CloudError::MissingField(name, format!("[{}]", have.join(", ")))
        })
    };
    let (x, y, z) = (field("x")?, field("y")?, field("z")?);
    let intensity = Field::find(&cloud.fields, &["intensity", "reflectivity"], step)?;
    let points = u64::from(cloud.width) * u64::from(cloud.height);
    if points > capacity as u64 {
        return Err(CloudError::TooLarge { points, capacity });
    }
    let short = |need| CloudError::ShortData {
        width: cloud.width,
        height: cloud.height,
        point_step: step,
        row_step: cloud.row_step,
        need,
        have: cloud.data.len(),
    };
    let row_bytes = u64::from(cloud.width) * u64::from(step);
    if points > 0 && u64::from(cloud.row_step) < row_bytes {
        return Err(short(row_bytes * u64::from(cloud.height)));
    }
    let need = match cloud.height {
        0 => 0,
        h => u64::from(cloud.row_step) * u64::from(h - 1) + row_bytes,
    };
    if need > cloud.data.len() as u64 {
        return Err(short(need));
    }
    out.reserve(points as usize);
    let mut non_finite = 0;
    let big = cloud.is_bigendian;
    for row in 0..cloud.height as usize {
        let row_start = row * cloud.row_step as usize;
        for col in 0..cloud.width as usize {
            let start = row_start + col * step as usize;
            let p = &cloud.data[start..start + step as usize];
            let point = PointXYZI::new(
                x.read(p, big),
                y.read(p, big),
                z.read(p, big),
                intensity.map_or(0.0, |f| f.read(p, big)),
            );
            non_finite += usize::from(!point.is_finite());
            out.push(point);
        }
    }
    Ok(CloudShape {
        width: cloud.width,
        height: cloud.height,
        non_finite,
    })
}

/// The fields pylonloc writes: x, y, z, intensity as FLOAT32, 16 bytes a point.
pub fn xyzi_fields() -> Vec<PointField> {
    ["x", "y", "z", "intensity"]
        .iter()
        .enumerate()
        .map(|(i, name)| PointField {
            name: (*name).into(),
            offset: 4 * i as u32,
            datatype: 7,
            count: 1,
        })
        .collect()
}

/// `points` as an x, y, z, intensity PointCloud2 over `bytes` (filled here):
/// `width x height` when `shape` says so and the count fits, else one row.
pub fn xyzi_cloud<'a>(
    header: Header,
    points: &[PointXYZI],
    shape: Option<(u32, u32)>,
    bytes: &'a mut Vec<u8>,
) -> PointCloud2<'a> {
    xyzi_bytes(points, bytes);
    let dense = points.iter().all(|p| p.is_finite());
    organised(header, xyzi_fields(), points.len(), shape, bytes, dense)
}

/// A scan's per-pixel returns as a PointCloud2 beside its x, y, z one, with the
/// field names of ouster-ros's `PointOS` where it has them: `range` (mm) and `t`
/// (ns after the stamp) u32, `reflectivity`, `signal`, `near_ir` and `ring` u16.
pub fn returns_cloud<'a>(
    header: Header,
    returns: &[LidarReturn],
    shape: Option<(u32, u32)>,
    bytes: &'a mut Vec<u8>,
) -> PointCloud2<'a> {
    bytes.clear();
    bytes.reserve(returns.len() * 16);
    for r in returns {
        bytes.extend_from_slice(&r.range_mm.to_le_bytes());
        bytes.extend_from_slice(&r.t_ns.to_le_bytes());
        for v in [r.reflectivity, r.signal, r.near_ir, r.ring] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    let field = |name: &str, offset, datatype| PointField {
        name: name.into(),
        offset,
        datatype,
        count: 1,
    };
    let fields = vec![
        field("range", 0, UINT32),
        field("t", 4, UINT32),
        field("reflectivity", 8, UINT16),
        field("signal", 10, UINT16),
        field("near_ir", 12, UINT16),
        field("ring", 14, UINT16),
    ];
    organised(header, fields, returns.len(), shape, bytes, true)
}

/// sensor_msgs/PointField datatypes.
const UINT16: u8 = 4;
const UINT32: u8 = 6;

/// 16-byte points over `bytes`: `width x height` when `shape` fits `len`, else one row.
fn organised<'a>(
    header: Header,
    fields: Vec<PointField>,
    len: usize,
    shape: Option<(u32, u32)>,
    bytes: &'a [u8],
    is_dense: bool,
) -> PointCloud2<'a> {
    let (width, height) = match shape {
        Some((w, h)) if h > 0 && w as usize * h as usize == len => (w, h),
        _ => (len as u32, 1),
    };
    PointCloud2 {
        header,
        height,
        width,
        fields,
        is_bigendian: false,
        point_step: 16,
        row_step: 16 * width,
        data: bytes,
        is_dense,
    }
}

/// The bytes of `points` in the layout of [`xyzi_fields`].
pub fn xyzi_bytes(points: &[PointXYZI], out: &mut Vec<u8>) {
    out.clear();
    out.reserve(points.len() * 16);
    for p in points {
        for v in [p.x, p.y, p.z, p.intensity] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::msgs::Header;

    /// Ouster's 2022 layout (ring uint8) with padding, 48 bytes a point.
    fn ouster_cloud(data: &mut Vec<u8>, width: u32, height: u32) -> PointCloud2<'_> {
        let f = |name: &str, offset, datatype| PointField {
            name: name.into(),
            offset,
            datatype,
            count: 1,
        };
        data.clear();
        for i in 0..width * height {
            let mut p = [0u8; 48];
            let x = if i == 3 { f32::NAN } else { i as f32 };
            p[0..4].copy_from_slice(&x.to_le_bytes());
            p[4..8].copy_from_slice(&(-(i as f32)).to_le_bytes());
            p[8..12].copy_from_slice(&0.5f32.to_le_bytes());
            p[16..20].copy_from_slice(&(10.0f32 + i as f32).to_le_bytes());
            p[26] = (i / width) as u8;
            data.extend_from_slice(&p);
        }
        PointCloud2 {
            header: Header::default(),
            height,
            width,
            fields: vec![
                f("x", 0, 7),
                f("y", 4, 7),
                f("z", 8, 7),
                f("intensity", 16, 7),
                f("t", 20, 6),
                f("reflectivity", 24, 4),
                f("ring", 26, 2),
                f("ambient", 28, 4),
                f("range", 32, 6),
            ],
            is_bigendian: false,
            point_step: 48,
            row_step: 48 * width,
            data,
            is_dense: false,
        }
    }

    #[test]
    fn ouster_points_come_out_by_their_fields_with_nan_kept_in_place() {
        let mut data = Vec::new();
        let cloud = ouster_cloud(&mut data, 4, 2);
        let mut out = Vec::new();
        let shape = decode_points(&cloud, 100, &mut out).unwrap();
        assert_eq!(
            shape,
            CloudShape {
                width: 4,
                height: 2,
                non_finite: 1
            }
        );
        assert_eq!(out.len(), 8);
        assert!(out[3].x.is_nan());
        assert_eq!(out[5], PointXYZI::new(5.0, -5.0, 0.5, 15.0));
    }

    #[test]
    fn broken_clouds_are_refused_with_the_reason() {
        let mut data = Vec::new();
        let mut cloud = ouster_cloud(&mut data, 4, 2);
        let mut out = Vec::new();
        assert_eq!(
            decode_points(&cloud, 7, &mut out),
            Err(CloudError::TooLarge {
                points: 8,
                capacity: 7
            })
        );
        cloud.data = &cloud.data[..cloud.data.len() - 1];
        assert!(matches!(
            decode_points(&cloud, 100, &mut out),
            Err(CloudError::ShortData { need: 384, .. })
        ));
        cloud.fields[0].offset = 46;
        assert!(matches!(
            decode_points(&cloud, 100, &mut out),
            Err(CloudError::FieldOutsidePoint { .. })
        ));
        cloud.fields[0].offset = 0;
        cloud.fields.retain(|f| f.name != "z");
        let e = decode_points(&cloud, 100, &mut out).unwrap_err();
        assert!(e.to_string().starts_with("no `z` field"), "{e}");
    }

    #[test]
    fn written_points_decode_back() {
        let points = vec![PointXYZI::new(1.0, 2.0, 3.0, 4.0); 3];
        let mut data = Vec::new();
        xyzi_bytes(&points, &mut data);
        let cloud = PointCloud2 {
            header: Header::default(),
            height: 1,
            width: 3,
            fields: xyzi_fields(),
            is_bigendian: false,
            point_step: 16,
            row_step: 48,
            data: &data,
            is_dense: true,
        };
        let bytes = cloud.encode();
        let back = PointCloud2::decode(&bytes, crate::ros::Encoding::Cdr).unwrap();
        let mut out = Vec::new();
        decode_points(&back, 10, &mut out).unwrap();
        assert_eq!(out, points);
    }
}
