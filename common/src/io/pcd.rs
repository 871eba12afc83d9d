//! PCD files through the pcd-rs crate: reading x, y, z of any PCL layout, writing
//! organised x, y, z, intensity clouds with the sensor pose as VIEWPOINT.

use std::path::Path;

use pcd_rs::{DataKind, DynReader, DynRecord, DynWriter, Field, ValueKind, ViewPoint, WriterInit};

use crate::msg::PointXYZI;

use super::FileError;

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
    let mut points = Vec::with_capacity(reader.meta().num_points as usize);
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
