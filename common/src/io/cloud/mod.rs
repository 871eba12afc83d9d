//! A point cloud from whatever file a user has: PCD (ascii, binary,
//! binary_compressed), PLY (ascii, binary), LAS (ASPRS 1.0-1.4, as CloudCompare
//! exports it; the `las` crate), plain x y z text (any separator, CSV included) or
//! a numpy `.npy` array of rows x, y, z[, class, ...] (the `npyz` crate).
//!
//! Survey exports are georeferenced: x and y of 10^5-10^6 m, where an f32 keeps
//! only decimetres. Text and npy files are read in f64 and, when their points lie
//! farther than [`LOCAL_LIMIT_M`] from the origin, moved to a local origin (a round
//! point near their centre) that the file reports in `origin`.

pub mod mesh;
pub mod pcd;
pub mod ply;
pub mod pylons;

use std::path::Path;

use super::{extension, FileError};
use pcd::Viewpoint;

/// Coordinates beyond this are moved to a local origin on reading, m: an f32
/// there still resolves a tenth of a millimetre.
pub const LOCAL_LIMIT_M: f64 = 10_000.0;

#[derive(Debug, Clone, Default)]
pub struct CloudFile {
    /// x, y, z of every point relative to `origin`, NaN ones included.
    pub points: Vec<[f32; 3]>,
    /// The sensor pose stored with the cloud (PCD VIEWPOINT), if not the identity.
    pub viewpoint: Option<Viewpoint>,
    /// Where the file's own origin lies in `points`' frame, negated: file
    /// coordinates are `points + origin` (zero unless the file is georeferenced).
    pub origin: [f64; 3],
    /// Each point's class label, where the file has one (npy column 4).
    pub classes: Option<Vec<u32>>,
}

impl CloudFile {
    /// The points in the frame of another file's `origin` (the two files share a
    /// georeferenced frame, as a tower and its conductors do).
    pub fn points_at(&self, origin: [f64; 3]) -> Vec<[f32; 3]> {
        let d = [0, 1, 2].map(|i| self.origin[i] - origin[i]);
        self.points
            .iter()
            .map(|p| [0, 1, 2].map(|i| (p[i] as f64 + d[i]) as f32))
            .collect()
    }

    /// Keeps only the points labelled `class`; an error naming the file when it has
    /// no labels.
    pub fn retain_class(&mut self, class: u32, path: &Path) -> Result<(), FileError> {
        let Some(classes) = self.classes.take() else {
            return Err(FileError::new(
                path,
                format!("no class labels to select class {class} from (only .npy rows x, y, z, class carry them)"),
            ));
        };
        let mut keep = classes.iter().map(|&c| c == class);
        self.points.retain(|_| keep.next().unwrap_or(false));
        self.classes = Some(classes.into_iter().filter(|&c| c == class).collect());
        Ok(())
    }
}

pub fn read(path: &Path) -> Result<CloudFile, FileError> {
    let plain = |points| CloudFile {
        points,
        ..Default::default()
    };
    match extension(path).as_str() {
        "pcd" => {
            let (points, viewpoint) = pcd::read_xyz_with_viewpoint(path)?;
            Ok(CloudFile {
                points,
                viewpoint,
                ..Default::default()
            })
        }
        "ply" => Ok(plain(ply::read(path)?.vertices)),
        "las" => Ok(plain(read_las(path)?)),
        "xyz" | "txt" | "asc" | "csv" => Ok(localized(read_xyz_text(path)?, None)),
        "npy" => {
            let (xyz, classes) = read_npy(path)?;
            Ok(localized(xyz, classes))
        }
        other => Err(FileError::new(
            path,
            format!(
                "unknown point-cloud format `.{other}` (expected .pcd, .ply, .las, .xyz/.txt/.csv or .npy)"
            ),
        )),
    }
}

/// f64 points in f32 around a local origin when they are far from their own.
fn localized(xyz: Vec<[f64; 3]>, classes: Option<Vec<u32>>) -> CloudFile {
    let finite = || xyz.iter().filter(|p| p.iter().all(|v| v.is_finite()));
    let far = finite()
        .flat_map(|p| p.iter().map(|v| v.abs()))
        .fold(0.0, f64::max);
    let origin = if far > LOCAL_LIMIT_M {
        // The midpoint of the bounds, rounded to 10 m so that files cut from one
        // survey usually share it (and `points_at` covers those that do not).
        let (lo, hi) = finite().fold(
            ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |(lo, hi), p| {
                (
                    [0, 1, 2].map(|i| lo[i].min(p[i])),
                    [0, 1, 2].map(|i| hi[i].max(p[i])),
                )
            },
        );
        [0, 1, 2].map(|i| ((lo[i] + hi[i]) / 20.0).round() * 10.0)
    } else {
        [0.0; 3]
    };
    CloudFile {
        points: xyz
            .iter()
            .map(|p| [0, 1, 2].map(|i| (p[i] - origin[i]) as f32))
            .collect(),
        viewpoint: None,
        origin,
        classes,
    }
}

/// LAS points in the file's own coordinates (scale and offset applied). A tower
/// model is small and local, so f32 keeps millimetres; a georeferenced file (UTM
/// offsets of 10^5-10^6 m) would lose them and is refused with the reason.
fn read_las(path: &Path) -> Result<Vec<[f32; 3]>, FileError> {
    check_evlrs(path)?;
    let mut reader = las::Reader::from_path(path).map_err(|e| FileError::new(path, e))?;
    let bounds = reader.header().bounds();
    let far = [bounds.min.x, bounds.min.y, bounds.max.x, bounds.max.y]
        .iter()
        .map(|v| v.abs())
        .fold(0.0, f64::max);
    if far > 100_000.0 {
        return Err(FileError::new(
            path,
            format!(
                "points up to {far:.0} m from the origin (georeferenced?): move the model's origin to its base first"
            ),
        ));
    }
    // The count is the header's word: a damaged one must not reserve gigabytes.
    let mut points = Vec::with_capacity(reader.header().number_of_points().min(1 << 22) as usize);
    for (i, point) in reader.points().enumerate() {
        let p = point.map_err(|e| FileError::new(path, format!("point {i}: {e}")))?;
        points.push([p.x as f32, p.y as f32, p.z as f32]);
    }
    Ok(points)
}

/// The las crate sizes each extended VLR (LAS 1.4) by the 64-bit length in its
/// header before reading it, so a damaged length panics or reserves gigabytes
/// (found by the fuzzer): every EVLR the header announces must lie in the file.
fn check_evlrs(path: &Path) -> Result<(), FileError> {
    use std::io::{Read, Seek, SeekFrom};
    let io = |e: std::io::Error| FileError::new(path, e);
    let mut file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    let mut header = [0u8; 247];
    // A file too short for them, or older than 1.4, has no EVLRs to check.
    if file.read_exact(&mut header).is_err() || (header[24], header[25]) < (1, 4) {
        return Ok(());
    }
    let start = u64::from_le_bytes(std::array::from_fn(|k| header[235 + k]));
    let count = u32::from_le_bytes(std::array::from_fn(|k| header[243 + k]));
    if start == 0 {
        return Ok(());
    }
    let mut at = start;
    for i in 0..count {
        let mut record = [0u8; 60];
        let read = at.checked_add(60).is_some_and(|end| end <= len)
            && file.seek(SeekFrom::Start(at)).is_ok()
            && file.read_exact(&mut record).is_ok();
        if !read {
            return Err(FileError::new(
                path,
                format!("extended VLR {i} of {count} at byte {at} lies beyond the end of the file ({len} bytes)"),
            ));
        }
        let size = u64::from_le_bytes(std::array::from_fn(|k| record[20 + k]));
        at = match (at + 60).checked_add(size) {
            Some(end) if end <= len => end,
            _ => {
                return Err(FileError::new(
                    path,
                    format!("extended VLR {i} at byte {at} claims {size} bytes, beyond the end of the file ({len} bytes)"),
                ))
            }
        };
    }
    Ok(())
}

/// CloudCompare's ASCII export: x y z first on each line, then anything.
fn read_xyz_text(path: &Path) -> Result<Vec<[f64; 3]>, FileError> {
    let text = std::fs::read_to_string(path).map_err(|e| FileError::new(path, e))?;
    let mut points = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("//") {
            continue;
        }
        let mut values = line
            .split(|c: char| c == ',' || c == ';' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map(str::parse::<f64>);
        match (values.next(), values.next(), values.next()) {
            (Some(Ok(x)), Some(Ok(y)), Some(Ok(z))) => points.push([x, y, z]),
            _ => {
                return Err(FileError::new(
                    path,
                    format!("line {}: expected x y z numbers", n + 1),
                ))
            }
        }
    }
    Ok(points)
}

/// Points in f64 and, where the file has them, their class labels.
type Labelled = (Vec<[f64; 3]>, Option<Vec<u32>>);

/// A numpy array of rows x, y, z[, class, ...] (float32 or float64, C order).
fn read_npy(path: &Path) -> Result<Labelled, FileError> {
    use npyz::{DType, TypeChar};
    let bytes = std::fs::read(path).map_err(|e| FileError::new(path, e))?;
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| FileError::new(path, e))?;
    let shape = npy.shape().to_vec();
    let (rows, cols) = match shape.as_slice() {
        [n, c] if *c >= 3 => (*n as usize, *c as usize),
        _ => {
            return Err(FileError::new(
                path,
                format!(
                    "array of shape {shape:?}; expected (N, 3) or (N, 4+) rows x, y, z[, class]"
                ),
            ))
        }
    };
    if npy.order() != npyz::Order::C {
        return Err(FileError::new(
            path,
            "Fortran-ordered array; expected C order",
        ));
    }
    let values: Vec<f64> = match npy.dtype() {
        DType::Plain(t) if t.type_char() == TypeChar::Float && t.size_field() == 8 => {
            npy.into_vec::<f64>().map_err(|e| FileError::new(path, e))?
        }
        DType::Plain(t) if t.type_char() == TypeChar::Float && t.size_field() == 4 => npy
            .into_vec::<f32>()
            .map_err(|e| FileError::new(path, e))?
            .into_iter()
            .map(f64::from)
            .collect(),
        other => {
            return Err(FileError::new(
                path,
                format!("dtype {}; expected float32 or float64", other.descr()),
            ))
        }
    };
    if values.len() != rows * cols {
        return Err(FileError::new(
            path,
            format!("{} values for shape ({rows}, {cols})", values.len()),
        ));
    }
    let xyz = values
        .chunks_exact(cols)
        .map(|r| [r[0], r[1], r[2]])
        .collect();
    let classes = (cols >= 4).then(|| {
        values
            .chunks_exact(cols)
            .map(|r| {
                let c = r[3];
                if c.is_finite() && c >= 0.0 && c.fract() == 0.0 && c <= u32::MAX as f64 {
                    c as u32
                } else {
                    u32::MAX
                }
            })
            .collect()
    });
    Ok((xyz, classes))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A LAS 1.4 file with one point, written by the las crate.
    fn las_1_4(path: &Path) -> Vec<u8> {
        let mut builder = las::Builder::from((1, 4));
        builder.point_format = las::point::Format::new(6).expect("format 6 exists");
        let header = builder.into_header().expect("a valid header");
        let mut writer = las::Writer::from_path(path, header).expect("writable");
        let point = las::Point {
            x: 1.0,
            y: 2.0,
            z: 3.0,
            gps_time: Some(0.0),
            ..Default::default()
        };
        writer.write_point(point).expect("written");
        drop(writer);
        std::fs::read(path).expect("readable")
    }

    #[test]
    fn an_extended_vlr_longer_than_the_file_is_an_error_naming_it() {
        let dir = std::env::temp_dir().join(format!("pylonloc-evlr-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("model.las");
        let mut bytes = las_1_4(&path);
        assert_eq!(read(&path).unwrap().points, [[1.0, 2.0, 3.0]]);
        // One EVLR after the points, whose length no file could hold.
        let start = bytes.len() as u64;
        bytes[235..243].copy_from_slice(&start.to_le_bytes());
        bytes[243..247].copy_from_slice(&1u32.to_le_bytes());
        let mut evlr = [0u8; 60];
        evlr[20..28].copy_from_slice(&u64::MAX.to_le_bytes());
        bytes.extend_from_slice(&evlr);
        std::fs::write(&path, &bytes).unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(
            e.contains("model.las") && e.contains("extended VLR 0"),
            "{e}"
        );
        // And one that starts beyond the end.
        bytes[235..243].copy_from_slice(&(start * 8).to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains("beyond the end of the file"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
