//! A linear Kalman filter on faer: predict with (F, Q), update with (H, z, R)
//! behind a chi-square innovation gate. The fuse stage's two filters (horizontal
//! position, heading) are instances of it; the models live in their own files.

use faer::linalg::solvers::{DenseSolveCore, Solve};
use faer::{Mat, Side};

#[derive(Debug, Clone, PartialEq)]
pub struct Kalman {
    pub x: Mat<f64>,
    pub p: Mat<f64>,
}

/// What an update did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Update {
    /// Applied; the normalised innovation squared (chi-square with dim(z) dof).
    Applied { nis: f64 },
    /// Rejected by the gate; the state is unchanged.
    Gated { nis: f64 },
    /// The innovation covariance was not positive definite.
    Singular,
}

impl Kalman {
    pub fn new(x: &[f64], p_diag: &[f64]) -> Self {
        let n = x.len();
        Self {
            x: Mat::from_fn(n, 1, |r, _| x[r]),
            p: Mat::from_fn(n, n, |r, c| if r == c { p_diag[r] } else { 0.0 }),
        }
    }

    pub fn dim(&self) -> usize {
        self.x.nrows()
    }

    pub fn state(&self, i: usize) -> f64 {
        self.x[(i, 0)]
    }

    pub fn cov(&self, r: usize, c: usize) -> f64 {
        self.p[(r, c)]
    }

    /// x <- F x, P <- F P F^T + Q.
    pub fn predict(&mut self, f: &Mat<f64>, q: &Mat<f64>) {
        self.x = f * &self.x;
        self.p = f * &self.p * f.transpose() + q;
    }

    /// Innovation `z - H x` (with `wrap` applied, e.g. for angles) gated at
    /// `gate` (a chi-square quantile; infinity disables the gate).
    pub fn update(
        &mut self,
        h: &Mat<f64>,
        z: &[f64],
        r: &Mat<f64>,
        gate: f64,
        wrap: impl Fn(usize, f64) -> f64,
    ) -> Update {
        let hx = h * &self.x;
        let y = Mat::from_fn(z.len(), 1, |i, _| wrap(i, z[i] - hx[(i, 0)]));
        let s = h * &self.p * h.transpose() + r;
        let Ok(llt) = s.llt(Side::Lower) else {
            return Update::Singular;
        };
        let s_inv_y = llt.solve(&y);
        let nis = (y.transpose() * &s_inv_y)[(0, 0)];
        if !nis.is_finite() || nis > gate {
            return Update::Gated { nis };
        }
        // K = P H^T S^-1; Joseph form keeps P symmetric positive definite.
        let k = &self.p * h.transpose() * llt.inverse();
        self.x = &self.x + &k * &y;
        let n = self.dim();
        let i_kh = Mat::<f64>::identity(n, n) - &k * h;
        self.p = &i_kh * &self.p * i_kh.transpose() + &k * r * k.transpose();
        Update::Applied { nis }
    }
}

/// Chi-square quantiles at 99.7 % (3 sigma) for 1 to 3 degrees of freedom.
pub fn chi2_gate(dof: usize) -> f64 {
    match dof {
        1 => 8.81,
        2 => 11.62,
        _ => 14.16,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mat(rows: usize, cols: usize, v: &[f64]) -> Mat<f64> {
        Mat::from_fn(rows, cols, |r, c| v[r * cols + c])
    }

    #[test]
    fn a_constant_is_estimated_and_an_outlier_is_gated() {
        let mut kf = Kalman::new(&[0.0], &[100.0]);
        let (h, r) = (mat(1, 1, &[1.0]), mat(1, 1, &[1.0]));
        for _ in 0..50 {
            let u = kf.update(&h, &[5.0], &r, chi2_gate(1), |_, v| v);
            assert!(matches!(u, Update::Applied { .. }));
        }
        assert!((kf.state(0) - 5.0).abs() < 1e-3);
        assert!(kf.cov(0, 0) < 0.03);
        let before = kf.clone();
        assert!(matches!(
            kf.update(&h, &[50.0], &r, chi2_gate(1), |_, v| v),
            Update::Gated { .. }
        ));
        assert_eq!(kf, before);
    }

    #[test]
    fn prediction_grows_the_covariance_and_moves_with_velocity() {
        let mut kf = Kalman::new(&[0.0, 2.0], &[1.0, 1.0]);
        let f = mat(2, 2, &[1.0, 0.5, 0.0, 1.0]);
        let q = mat(2, 2, &[0.01, 0.0, 0.0, 0.01]);
        kf.predict(&f, &q);
        assert!((kf.state(0) - 1.0).abs() < 1e-12);
        assert!(kf.cov(0, 0) > 1.0 && (kf.cov(0, 1) - kf.cov(1, 0)).abs() < 1e-12);
    }
}
