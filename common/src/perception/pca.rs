//! Principal component analysis of a cluster: is it a tall, vertical thing of a
//! tower's size? The eigen-decomposition runs on faer.

use faer::{Mat, Side};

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
    let m = Mat::<f64>::from_fn(3, 3, |r, c| cov[r][c] / n as f64);
    let eig = m.self_adjoint_eigen(Side::Lower).ok()?;
    // faer returns eigenvalues in non-decreasing order: the last one is the largest.
    let s = eig.S();
    let u = eig.U();
    let eigenvalues = [s[2] as f32, s[1] as f32, s[0] as f32];
    let mut axis = [u[(0, 2)] as f32, u[(1, 2)] as f32, u[(2, 2)] as f32];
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

#[cfg(test)]
mod tests {
    use super::*;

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
