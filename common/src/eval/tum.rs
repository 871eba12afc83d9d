//! TUM trajectory files (`timestamp tx ty tz qx qy qz qw`, seconds, quaternion w
//! last), as evo and rpg_trajectory_evaluation read them.

use std::io::Write;
use std::path::Path;

/// One pose: time (s), position (m), roll, pitch, yaw (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stamped {
    pub t: f64,
    pub p: [f64; 3],
    pub rpy: [f64; 3],
}

impl Stamped {
    pub fn isometry(&self) -> nalgebra::Isometry3<f64> {
        nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(self.p[0], self.p[1], self.p[2]),
            nalgebra::UnitQuaternion::from_euler_angles(self.rpy[0], self.rpy[1], self.rpy[2]),
        )
    }
}

pub fn write(path: &Path, poses: &[Stamped]) -> std::io::Result<()> {
    let mut w = TumWriter::create(path)?;
    for s in poses {
        w.push(s)?;
    }
    w.flush()
}

/// A TUM file written row by row as the poses come.
pub struct TumWriter(std::io::BufWriter<std::fs::File>);

impl TumWriter {
    pub fn create(path: &Path) -> std::io::Result<Self> {
        let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
        writeln!(f, "# timestamp tx ty tz qx qy qz qw")?;
        Ok(Self(f))
    }

    pub fn push(&mut self, s: &Stamped) -> std::io::Result<()> {
        let q = nalgebra::UnitQuaternion::from_euler_angles(s.rpy[0], s.rpy[1], s.rpy[2]);
        writeln!(
            self.0,
            "{:.9} {:.6} {:.6} {:.6} {:.9} {:.9} {:.9} {:.9}",
            s.t, s.p[0], s.p[1], s.p[2], q.i, q.j, q.k, q.w
        )
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}

/// The rows of `width` numbers of a text trajectory (blank and `#` lines skipped);
/// errors name the line.
fn rows(path: &Path, width: usize) -> Result<Vec<Vec<f64>>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .map_err(|e| format!("{}:{}: {e}", path.display(), n + 1))?;
        if v.len() != width {
            return Err(format!(
                "{}:{}: expected {width} numbers, found {}",
                path.display(),
                n + 1,
                v.len()
            ));
        }
        out.push(v);
    }
    Ok(out)
}

/// Reads a TUM file; errors name the line.
pub fn read(path: &Path) -> Result<Vec<Stamped>, String> {
    Ok(rows(path, 8)?
        .into_iter()
        .map(|v| {
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                v[7], v[4], v[5], v[6],
            ));
            let (r, p, y) = q.euler_angles();
            Stamped {
                t: v[0],
                p: [v[1], v[2], v[3]],
                rpy: [r, p, y],
            }
        })
        .collect())
}

/// A KITTI odometry pose file: 12 numbers per line, the row-major 3x4 [R|t].
pub fn read_kitti(path: &Path) -> Result<Vec<nalgebra::Isometry3<f64>>, String> {
    Ok(rows(path, 12)?
        .into_iter()
        .map(|v| {
            let r = nalgebra::Matrix3::new(v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10]);
            let rot = nalgebra::UnitQuaternion::from_rotation_matrix(
                &nalgebra::Rotation3::from_matrix_unchecked(r),
            );
            nalgebra::Isometry3::from_parts(nalgebra::Translation3::new(v[3], v[7], v[11]), rot)
        })
        .collect())
}

/// Pairs of indices (estimate, reference) whose stamps differ by less than
/// `max_diff` s, each pose used once, closest first (TUM's and rpg's associate).
pub fn associate(
    estimate: &[Stamped],
    reference: &[Stamped],
    max_diff: f64,
) -> Vec<(usize, usize)> {
    let mut candidates = Vec::new();
    for (i, e) in estimate.iter().enumerate() {
        let lo = reference.partition_point(|r| r.t < e.t - max_diff);
        for (j, r) in reference.iter().enumerate().skip(lo) {
            if r.t > e.t + max_diff {
                break;
            }
            let d = (r.t - e.t).abs();
            if d < max_diff {
                candidates.push((d, i, j));
            }
        }
    }
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut used_e, mut used_r) = (vec![false; estimate.len()], vec![false; reference.len()]);
    let mut pairs = Vec::new();
    for (_, i, j) in candidates {
        if !used_e[i] && !used_r[j] {
            used_e[i] = true;
            used_r[j] = true;
            pairs.push((i, j));
        }
    }
    pairs.sort();
    pairs
}
