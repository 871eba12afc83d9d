//! PCD files through the pcd-rs crate: reading x, y, z of any PCL layout, writing
//! organised x, y, z, intensity clouds with the sensor pose as VIEWPOINT.

use std::path::Path;

use pcd_rs::{DataKind, DynReader, DynRecord, DynWriter, Field, ValueKind, ViewPoint, WriterInit};

use crate::msg::PointXYZI;

use crate::io::FileError;

fn invalid(path: &Path, reason: impl ToString) -> FileError {
    FileError::new(path, reason)
}

/// The x, y, z of every point (NaN ones included), whatever the other fields.
pub fn read_xyz(path: &Path) -> Result<Vec<[f32; 3]>, FileError> {
    read_xyz_with_viewpoint(path).map(|(points, _)| points)
}

/// The points and the VIEWPOINT (`None` when it is the identity).
pub fn read_xyz_with_viewpoint(
    path: &Path,
) -> Result<(Vec<[f32; 3]>, Option<Viewpoint>), FileError> {
    let file_bytes = check_compressed_size(path)?;
    let reader = DynReader::open(path).map_err(|e| invalid(path, e))?;
    let vp = &reader.meta().viewpoint;
    let viewpoint = Viewpoint {
        translation: [vp.tx, vp.ty, vp.tz],
        rotation_wxyz: [vp.qw, vp.qx, vp.qy, vp.qz],
    };
    let identity = Viewpoint {
        translation: [0.0; 3],
        rotation_wxyz: [1.0, 0.0, 0.0, 0.0],
    };
    let viewpoint = (viewpoint != identity).then_some(viewpoint);
    let fields: Vec<String> = reader
        .meta()
        .field_defs
        .iter()
        .filter(|f| !f.is_padding())
        .map(|f| f.name.clone())
        .collect();
    let index = |name: &str| {
        fields
            .iter()
            .position(|f| f == name)
            .ok_or_else(|| invalid(path, format!("no `{name}` field (fields: {fields:?})")))
    };
    let (ix, iy, iz) = (index("x")?, index("y")?, index("z")?);
    let value = |record: &DynRecord, i: usize| -> Option<f32> {
        match record.0.get(i)? {
            Field::F32(v) => v.first().copied(),
            Field::F64(v) => v.first().map(|&x| x as f32),
            _ => None,
        }
    };
    // The header's POINTS is only a claim: reserve no more than the file can hold
    // (a point takes at least two bytes, even as text).
    let claimed = reader.meta().num_points as usize;
    let mut points = Vec::with_capacity(claimed.min(file_bytes as usize / 2));
    for (n, record) in reader.enumerate() {
        let record = record.map_err(|e| invalid(path, format!("point {n}: {e}")))?;
        match (value(&record, ix), value(&record, iy), value(&record, iz)) {
            (Some(x), Some(y), Some(z)) => points.push([x, y, z]),
            _ => {
                return Err(invalid(
                    path,
                    format!("point {n}: x, y, z must be F 4 or F 8"),
                ))
            }
        }
    }
    Ok((points, viewpoint))
}

/// LZF expands by at most about 100x; a binary_compressed block that claims more
/// is damaged, and pcd-rs would allocate whatever it claims before finding out.
const MAX_LZF_RATIO: u64 = 128;

/// Checks the sizes a binary_compressed block claims against the file; returns
/// the file's length.
fn check_compressed_size(path: &Path) -> Result<u64, FileError> {
    let bytes = std::fs::read(path).map_err(|e| invalid(path, e))?;
    let len = bytes.len() as u64;
    // The data begin after the first line whose first word is DATA, as pcd-rs
    // reads the header (a "DATA" inside another line is not it).
    let mut at = 0;
    let mut header_end = None;
    for line in bytes.split(|&b| b == b'\n') {
        let next = at + line.len() + 1;
        let mut words = line
            .split(|b| b.is_ascii_whitespace())
            .filter(|w| !w.is_empty());
        if words.next() == Some(b"DATA".as_slice()) {
            header_end = Some((words.next() == Some(b"binary_compressed".as_slice()), next));
            break;
        }
        at = next;
    }
    let Some((true, data_start)) = header_end else {
        return Ok(len);
    };
    let word = |at: usize| {
        bytes
            .get(at..at + 4)
            .map(|b| u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])))
    };
    let (Some(compressed), Some(uncompressed)) = (word(data_start), word(data_start + 4)) else {
        return Err(invalid(
            path,
            "binary_compressed data block cut short (no sizes)",
        ));
    };
    let available = len.saturating_sub(data_start as u64 + 8);
    if compressed > available {
        return Err(invalid(
            path,
            format!("binary_compressed block of {compressed} bytes, but only {available} follow the header"),
        ));
    }
    if uncompressed > compressed.max(1) * MAX_LZF_RATIO {
        return Err(invalid(
            path,
            format!("binary_compressed block claims {uncompressed} bytes from {compressed} compressed: damaged"),
        ));
    }
    Ok(len)
}

/// The sensor pose of a PCD VIEWPOINT: translation and unit quaternion (w first).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Viewpoint {
    pub translation: [f64; 3],
    pub rotation_wxyz: [f64; 4],
}

impl Viewpoint {
    pub fn from_isometry<T>(iso: &nalgebra::Isometry3<T>) -> Self
    where
        T: nalgebra::RealField + Copy + Into<f64>,
    {
        let (t, q) = (iso.translation.vector, iso.rotation);
        Self {
            translation: [t.x.into(), t.y.into(), t.z.into()],
            rotation_wxyz: [q.w.into(), q.i.into(), q.j.into(), q.k.into()],
        }
    }

    /// A message header's sensor pose.
    pub fn from_pose(pose: &crate::msg::Pose) -> Self {
        Self::from_isometry(&nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(pose.x, pose.y, pose.z),
            nalgebra::UnitQuaternion::from_euler_angles(pose.roll, pose.pitch, pose.yaw),
        ))
    }

    /// The sensor pose this viewpoint stores, as a transform (sensor -> world).
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        let [w, x, y, z] = self.rotation_wxyz;
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::from(self.translation),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
        )
    }

    /// The sensor pose this viewpoint stores.
    pub fn pose(&self) -> crate::msg::Pose {
        crate::msg::Pose::from_isometry(&self.isometry())
    }
}

/// Writes a binary PCD: x y z intensity, `width` x `height` (organised when height > 1).
pub fn write_xyzi(
    path: &Path,
    points: &[PointXYZI],
    width: usize,
    viewpoint: Viewpoint,
) -> Result<(), FileError> {
    if width == 0 || !points.len().is_multiple_of(width) {
        return Err(invalid(
            path,
            format!("{} points are not rows of {width}", points.len()),
        ));
    }
    let [tx, ty, tz] = viewpoint.translation;
    let [qw, qx, qy, qz] = viewpoint.rotation_wxyz;
    let schema = [
        ("x", ValueKind::F32, 1),
        ("y", ValueKind::F32, 1),
        ("z", ValueKind::F32, 1),
        ("intensity", ValueKind::F32, 1),
    ];
    let mut writer: DynWriter<_> = WriterInit {
        width: width as u64,
        height: (points.len() / width) as u64,
        viewpoint: ViewPoint {
            tx,
            ty,
            tz,
            qw,
            qx,
            qy,
            qz,
        },
        data_kind: DataKind::Binary,
        schema: Some(schema.into_iter().collect()),
        version: None,
    }
    .create(path)
    .map_err(|e| invalid(path, e))?;
    for p in points {
        let record = DynRecord(vec![
            Field::F32(vec![p.x]),
            Field::F32(vec![p.y]),
            Field::F32(vec![p.z]),
            Field::F32(vec![p.intensity]),
        ]);
        writer.push(&record).map_err(|e| invalid(path, e))?;
    }
    writer.finish().map_err(|e| invalid(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by the `pcd` fuzz target: a binary_compressed block whose size words
    /// claim 2.2 GB uncompressed made pcd-rs allocate them before decompressing.
    #[test]
    fn a_compressed_block_claiming_gigabytes_is_refused_without_allocating_them() {
        let mut file = b"# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z\n\
SIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 10031\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n\
POINTS 10031\nDATA binary_compressed\n"
            .to_vec();
        file.extend_from_slice(&40u32.to_le_bytes());
        file.extend_from_slice(&2_214_712_884u32.to_le_bytes());
        file.extend_from_slice(&[0x1f; 40]);
        let path = std::env::temp_dir().join(format!("pylonloc-lzf-{}.pcd", std::process::id()));
        std::fs::write(&path, &file).unwrap();
        let err = read_xyz(&path).unwrap_err().to_string();
        std::fs::remove_file(&path).unwrap();
        assert!(
            err.contains("claims 2214712884 bytes from 40 compressed"),
            "{err}"
        );
        assert!(err.contains("pylonloc-lzf-"), "names the file: {err}");
    }

    /// Found by the `pcd` fuzz target after the fix above: "DATA" inside an earlier
    /// line hid the real DATA line from the size check.
    #[test]
    fn the_size_check_finds_the_data_line_as_the_reader_does() {
        let mut file = b"# .PCD v0.7\nVERSION 0.7 DATA binary_compressed\nFIELDS x y z\n\
SIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 10031\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n\
POINTS 10031\nDATA binary_compressed\n"
            .to_vec();
        file.extend_from_slice(&40u32.to_le_bytes());
        file.extend_from_slice(&4_294_963_712u32.to_le_bytes());
        file.extend_from_slice(&[0x1f; 40]);
        let path = std::env::temp_dir().join(format!("pylonloc-lzf2-{}.pcd", std::process::id()));
        std::fs::write(&path, &file).unwrap();
        let err = read_xyz(&path).unwrap_err().to_string();
        std::fs::remove_file(&path).unwrap();
        assert!(
            err.contains("claims 4294963712 bytes from 40 compressed"),
            "{err}"
        );
    }
}
