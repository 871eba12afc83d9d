//! TUM trajectory files (`timestamp tx ty tz qx qy qz qw`, seconds, quaternion w
//! last), as evo and rpg_trajectory_evaluation read them.

use std::io::Write;
use std::path::{Path, PathBuf};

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

/// Why a trajectory file could not be read: each names the file, and the line
/// (from 1) where one is to blame.
#[derive(Debug, thiserror::Error)]
pub enum TrajectoryError {
    #[error("{}: {source}", .path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}:{line}: `{word}` is not a number", .path.display())]
    NotANumber {
        path: PathBuf,
        line: usize,
        word: String,
    },
    #[error("{}:{line}: expected {expected} numbers, found {found}", .path.display())]
    Width {
        path: PathBuf,
        line: usize,
        expected: usize,
        found: usize,
    },
}

/// The rows of `width` numbers of a text trajectory (blank and `#` lines skipped).
fn rows(path: &Path, width: usize) -> Result<Vec<Vec<f64>>, TrajectoryError> {
    let text = std::fs::read_to_string(path).map_err(|source| TrajectoryError::Io {
        path: path.to_owned(),
        source,
    })?;
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|word| {
                word.parse().map_err(|_| TrajectoryError::NotANumber {
                    path: path.to_owned(),
                    line: n + 1,
                    word: word.to_owned(),
                })
            })
            .collect::<Result<_, _>>()?;
        if v.len() != width {
            return Err(TrajectoryError::Width {
                path: path.to_owned(),
                line: n + 1,
                expected: width,
                found: v.len(),
            });
        }
        out.push(v);
    }
    Ok(out)
}

/// Reads a TUM file.
pub fn read(path: &Path) -> Result<Vec<Stamped>, TrajectoryError> {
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
pub fn read_kitti(path: &Path) -> Result<Vec<nalgebra::Isometry3<f64>>, TrajectoryError> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_row_is_named_by_its_file_line_and_value() {
        let path = std::env::temp_dir().join(format!("pyl-tum-{}.txt", std::process::id()));
        let poses = [Stamped {
            t: 1.5,
            p: [1.0, 2.0, 3.0],
            rpy: [0.0, 0.0, 0.5],
        }];
        write(&path, &poses).unwrap();
        let back = read(&path).unwrap();
        assert_eq!(back.len(), 1);
        assert!((back[0].rpy[2] - 0.5).abs() < 1e-6 && back[0].p == [1.0, 2.0, 3.0]);
        let text = std::fs::read_to_string(&path).unwrap();
        std::fs::write(&path, format!("{text}2.0 1 2 3 0 0 0\n")).unwrap();
        let short = read(&path).unwrap_err();
        std::fs::write(&path, format!("{text}2.0 1 2 x 0 0 0 1\n")).unwrap();
        let word = read(&path).unwrap_err();
        std::fs::remove_file(&path).unwrap();
        assert!(
            matches!(
                &short,
                TrajectoryError::Width {
                    line: 3,
                    expected: 8,
                    found: 7,
                    ..
                }
            ),
            "{short:?}"
        );
        assert!(
            matches!(&word, TrajectoryError::NotANumber { line: 3, word, .. } if word == "x"),
            "{word:?}"
        );
        assert!(
            word.to_string().contains(&format!("{}:3:", path.display())),
            "{word}"
        );
        assert!(matches!(read(&path), Err(TrajectoryError::Io { .. })));
    }
}
