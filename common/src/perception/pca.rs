//! Principal component analysis of a cluster: is it a tall, vertical thing of a
//! tower's size? The eigen-decomposition runs on faer.

use std::mem::MaybeUninit;

use faer::diag::DiagMut;
use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::linalg::evd::{self_adjoint_evd, self_adjoint_evd_scratch, ComputeEigenvectors};
use faer::{MatMut, MatRef, Par};

use crate::msg::PointXYZI;

/// Shape of a cluster.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pca {
    pub centroid: [f32; 3],
    /// Eigenvalues of the covariance, largest first, m².
    pub eigenvalues: [f32; 3],
    /// Unit main axis (largest eigenvalue), pointing up.
    pub main_axis: [f32; 3],
    /// Angle between the main axis and the vertical, rad.
    pub tilt_rad: f32,
    pub min: [f32; 3],
    pub max: [f32; 3],
}

/// PCA of `points[indices]`; `None` for fewer than three points.
pub fn pca(points: &[PointXYZI], indices: &[u32]) -> Option<Pca> {
    let n = indices.len();
    if n < 3 {
        return None;
    }
    let (mut mean, mut min, mut max) = ([0.0f64; 3], [f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for &i in indices {
        let p = &points[i as usize];
        for (a, v) in [p.x, p.y, p.z].into_iter().enumerate() {
            mean[a] += v as f64;
            min[a] = min[a].min(v);
            max[a] = max[a].max(v);
        }
    }
    mean.iter_mut().for_each(|m| *m /= n as f64);
    let mut cov = [[0.0f64; 3]; 3];
    for &i in indices {
        let p = &points[i as usize];
        let d = [
            p.x as f64 - mean[0],
            p.y as f64 - mean[1],
            p.z as f64 - mean[2],
        ];
        for r in 0..3 {
            for c in 0..3 {
                cov[r][c] += d[r] * d[c];
            }
        }
    }
    let (s, u) = eigen(cov.map(|row| row.map(|v| v / n as f64)))?;
    // faer returns eigenvalues in non-decreasing order: the last one is the largest.
    let eigenvalues = [s[2] as f32, s[1] as f32, s[0] as f32];
    let mut axis = [u[6] as f32, u[7] as f32, u[8] as f32];
    if axis[2] < 0.0 {
        axis = axis.map(|v| -v);
    }
    Some(Pca {
        centroid: [mean[0] as f32, mean[1] as f32, mean[2] as f32],
        eigenvalues,
        main_axis: axis,
        tilt_rad: axis[2].clamp(-1.0, 1.0).acos(),
        min,
        max,
    })
}

/// Workspace of a 3x3 eigen-decomposition, on the stack: PCA runs for every
/// cluster of every scan, and faer's convenience API would allocate for each.
const EVD_STACK_BYTES: usize = 2048;

fn evd_scratch() -> StackReq {
    self_adjoint_evd_scratch::<f64>(3, ComputeEigenvectors::Yes, Par::Seq, Default::default())
}

/// Eigenvalues (non-decreasing) and eigenvectors (column-major, one per column) of
/// a symmetric 3x3 matrix.
fn eigen(m: [[f64; 3]; 3]) -> Option<([f64; 3], [f64; 9])> {
    let a: [f64; 9] = std::array::from_fn(|k| m[k % 3][k / 3]);
    let (mut s, mut u) = ([0.0; 3], [0.0; 9]);
    let mut run = |stack: &mut MemStack| {
        self_adjoint_evd(
            MatRef::from_column_major_slice(&a, 3, 3),
            DiagMut::from_slice_mut(&mut s),
            Some(MatMut::from_column_major_slice_mut(&mut u, 3, 3)),
            Par::Seq,
            stack,
            Default::default(),
        )
    };
    let req = evd_scratch();
    let result = if req.size_bytes() + req.align_bytes() <= EVD_STACK_BYTES {
        let mut bytes = [MaybeUninit::<u8>::uninit(); EVD_STACK_BYTES];
        run(MemStack::new(&mut bytes))
    } else {
        // A faer that needs more than it did when this was written: still correct.
        run(MemStack::new(&mut MemBuffer::new(req)))
    };
    result.ok().map(|()| (s, u))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_eigen_decomposition_fits_its_stack_buffer_and_is_right() {
        let req = evd_scratch();
        assert!(
            req.size_bytes() + req.align_bytes() <= EVD_STACK_BYTES,
            "{} + {} bytes",
            req.size_bytes(),
            req.align_bytes()
        );
        let (s, u) = eigen([[2.0, 1.0, 0.0], [1.0, 2.0, 0.0], [0.0, 0.0, 5.0]]).unwrap();
        for (got, want) in s.iter().zip([1.0, 3.0, 5.0]) {
            assert!((got - want).abs() < 1e-12, "{s:?}");
        }
        // The largest eigenvalue's vector is z, the middle one's the x = y diagonal.
        assert!((u[8].abs() - 1.0).abs() < 1e-12, "{u:?}");
        assert!(
            (u[3].abs() - u[4].abs()).abs() < 1e-12 && u[3].abs() > 0.7,
            "{u:?}"
        );
    }

    #[test]
    fn a_leaning_pole_has_its_tilt() {
        let lean = 0.2f32;
        let pts: Vec<PointXYZI> = (0..200)
            .map(|i| {
                let t = i as f32 * 0.05;
                PointXYZI::new(
                    t * lean.sin() + 0.01 * (i % 3) as f32,
                    0.01 * (i % 5) as f32,
                    t * lean.cos(),
                    0.0,
                )
            })
            .collect();
        let idx: Vec<u32> = (0..200).collect();
        let p = pca(&pts, &idx).unwrap();
        assert!((p.tilt_rad - lean).abs() < 0.01, "{}", p.tilt_rad);
        assert!(p.eigenvalues[0] > 10.0 * p.eigenvalues[1]);
        assert!(p.main_axis[2] > 0.0);
        assert!(pca(&pts, &idx[..2]).is_none());
    }
}
