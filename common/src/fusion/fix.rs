//! A tower fix as the position filter takes it: where the UAV stands seen from
//! the tower, turned to the fused heading.
//!
//! ICP measures the tower in the sensor's frame, so a fix knows the UAV's range
//! and bearing from the tower to a few centimetres, and its world position only
//! as well as its own heading: a heading error δψ turns the UAV about the tower's
//! axis by δψ, r·δψ sideways at range r (0.7 m per degree at 40 m). The fix's
//! covariance says so: the position's cross-covariance with the heading is about
//! `c = perp(p - tower)·σψ²`. Between fixes the gyro holds the fused heading to a
//! fraction of a degree, so the position filter takes the fix's range and
//! bearing with the fused heading ψ̂ (variance V), not with the fix's own:
//!
//! ```text
//! p'  = tower + R(ψ̂ - ψ) (p - tower)                     exact for any turn
//! C'  = s · R C_r Rᵀ + k kᵀ V,   k = perp(p' - tower)     C_r = C_pp - c cᵀ / σψ²
//! ```
//!
//! `C_r` is the position's covariance at a known heading (what range and bearing
//! leave), `s` the fix covariance scale of [`FusionParams`](super::models::FusionParams).
//! The turn is exact, so a fix whose heading ICP resolved to the wrong branch of a
//! symmetric tower (a compass 50° off) comes back to the right one. ψ̂ is best the
//! heading filter's estimate after this fix's own heading was applied: it then
//! holds both, and `V` is never worse than the fix's own `σψ²`, so a fix taken
//! this way is never less certain than as ICP gave it (when it would be, the fix
//! is taken as it is).

use crate::angle::wrap;

/// A tower fix: the UAV's position and heading as ICP gave them, their joint
/// covariance, and where the tower stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixPose {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    /// Row-major covariance of (x, y, heading).
    pub cov: [f64; 9],
    /// The tower's horizontal position (world).
    pub tower: [f64; 2],
}

/// The position the filter takes from a fix, and its 2x2 covariance (row-major).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixPosition {
    pub x: f64,
    pub y: f64,
    pub cov: [f64; 4],
    /// The turn about the tower that took the fix to the fused heading, rad (0 when
    /// the fix was taken as ICP gave it).
    pub turned_rad: f64,
}

impl FixPose {
    /// The fix's position covariance at a known heading: what its range and
    /// bearing from the tower leave (`C_r` above), row-major 2x2.
    pub fn range_bearing_cov(&self) -> [f64; 4] {
        let c = &self.cov;
        let var = c[8];
        if var.is_nan() || var <= 0.0 {
            return [c[0], c[1], c[3], c[4]];
        }
        let (cx, cy) = (c[2], c[5]);
        // Conditioning never leaves a variance below zero; rounding may.
        let xx = (c[0] - cx * cx / var).max(c[0] * 1e-6);
        let yy = (c[4] - cy * cy / var).max(c[4] * 1e-6);
        let xy = c[1] - cx * cy / var;
        let xy = xy.clamp(-(xx * yy).sqrt(), (xx * yy).sqrt());
        [xx, xy, xy, yy]
    }

    /// The fix's position covariance as ICP gave it (its own heading's error in it).
    pub fn position_cov(&self) -> [f64; 4] {
        let c = &self.cov;
        [c[0], c[1], c[3], c[4]]
    }

    /// The position at heading `heading` known to variance `heading_var` (rad²),
    /// the range-and-bearing covariance scaled by `cov_scale`; the fix as it is
    /// (its covariance scaled) when that heading knows no more than its own.
    pub fn at_heading(&self, heading: f64, heading_var: f64, cov_scale: f64) -> FixPosition {
        let own = self.position_cov().map(|v| v * cov_scale);
        let as_given = FixPosition {
            x: self.x,
            y: self.y,
            cov: own,
            turned_rad: 0.0,
        };
        let tower_known = self.tower.iter().all(|v| v.is_finite());
        if !(tower_known && heading.is_finite() && heading_var >= 0.0) {
            return as_given;
        }
        let turn = wrap(heading - self.heading);
        let (s, c) = turn.sin_cos();
        let d = [self.x - self.tower[0], self.y - self.tower[1]];
        let d = [c * d[0] - s * d[1], s * d[0] + c * d[1]];
        let r = self.range_bearing_cov();
        // R C_r R^T
        let rc = [
            c * r[0] - s * r[2],
            c * r[1] - s * r[3],
            s * r[0] + c * r[2],
            s * r[1] + c * r[3],
        ];
        let rot = [
            rc[0] * c - rc[1] * s,
            rc[0] * s + rc[1] * c,
            rc[2] * c - rc[3] * s,
            rc[2] * s + rc[3] * c,
        ];
        let k = [-d[1], d[0]];
        let cov = [
            rot[0] * cov_scale + k[0] * k[0] * heading_var,
            rot[1] * cov_scale + k[0] * k[1] * heading_var,
            rot[2] * cov_scale + k[1] * k[0] * heading_var,
            rot[3] * cov_scale + k[1] * k[1] * heading_var,
        ];
        // Never less certain than the fix as given (a heading worse than its own):
        // compared by the larger variance, the direction the lever arm spreads.
        if largest_eigenvalue(&cov) > largest_eigenvalue(&own) {
            return as_given;
        }
        FixPosition {
            x: self.tower[0] + d[0],
            y: self.tower[1] + d[1],
            cov,
            turned_rad: turn,
        }
    }
}

/// The larger eigenvalue of a symmetric 2x2 matrix (row-major).
pub fn largest_eigenvalue(m: &[f64; 4]) -> f64 {
    let (a, b, d) = (m[0], 0.5 * (m[1] + m[2]), m[3]);
    let mean = 0.5 * (a + d);
    mean + (0.25 * (a - d).powi(2) + b * b).sqrt()
}

/// Fixes as a fit gives them, for the tests of the fusion.
#[cfg(test)]
pub(crate) mod testing {
    use super::FixPose;

    /// A fix of a UAV `r` m due east of `tower` with true heading `heading`,
    /// whose heading is `heading_error` off and known to `sigma_deg`, range and
    /// bearing to 5 cm: the error turns it about the tower, and the covariance
    /// says so (lever arm along y).
    pub fn east_of(
        tower: [f64; 2],
        r: f64,
        heading: f64,
        heading_error: f64,
        sigma_deg: f64,
    ) -> FixPose {
        let var = sigma_deg.to_radians().powi(2);
        let rb = 0.05f64.powi(2);
        let (s, c) = heading_error.sin_cos();
        FixPose {
            x: tower[0] + c * r,
            y: tower[1] + s * r,
            heading: heading + heading_error,
            cov: [
                rb,
                0.0,
                0.0,
                0.0,
                rb + r * r * var,
                r * var,
                0.0,
                r * var,
                var,
            ],
            tower,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testing::east_of;
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// A fix 40 m east of a tower at (10, 20), true heading 0.3.
    fn fix_at_40_m(heading_error: f64, sigma_deg: f64) -> FixPose {
        east_of([10.0, 20.0], 40.0, 0.3, heading_error, sigma_deg)
    }

    #[test]
    fn a_fix_two_degrees_off_comes_back_to_its_range_and_bearing() {
        let f = fix_at_40_m(2f64.to_radians(), 2.0);
        // As ICP gave it: 1.4 m off, and its covariance says so.
        assert!((f.y - 20.0 - 1.396).abs() < 0.01, "{}", f.y);
        assert!(f.position_cov()[3].sqrt() > 1.3);
        let rb = f.range_bearing_cov();
        assert!(
            (rb[0] - 0.0025).abs() < 1e-9 && (rb[3] - 0.0025).abs() < 1e-9,
            "{rb:?}"
        );
        // At the true heading (0.3), known to 0.2 deg.
        let p = f.at_heading(0.3, 0.2f64.to_radians().powi(2), 1.0);
        assert!(
            (p.x - 50.0).abs() < 1e-9 && (p.y - 20.0).abs() < 1e-9,
            "{p:?}"
        );
        assert!((p.turned_rad + 2f64.to_radians()).abs() < 1e-12);
        // Sideways: range-bearing plus 40 m times 0.2 deg, about 0.15 m.
        let side = p.cov[3].sqrt();
        assert!((side - (0.0025 + (40.0 * 0.2f64.to_radians()).powi(2)).sqrt()).abs() < 1e-9);
        assert!(p.cov[0].sqrt() < 0.051);
    }

    #[test]
    fn the_wrong_branch_of_a_four_fold_tower_is_turned_back_exactly() {
        // ICP resolved towards a compass 60 deg off: the fix stands a quarter turn
        // round the tower, its heading 90 deg off. The fused heading knows better.
        let f = fix_at_40_m(FRAC_PI_2, 0.5);
        assert!((f.x - 10.0).abs() < 1e-9 && (f.y - 60.0).abs() < 1e-9);
        let p = f.at_heading(0.3, 1e-6, 1.0);
        assert!(
            (p.x - 50.0).abs() < 1e-9 && (p.y - 20.0).abs() < 1e-9,
            "{p:?}"
        );
        // Turned by 90 deg, the covariance turns with it: lever arm along y again.
        assert!(p.cov[3] > p.cov[0]);
    }

    #[test]
    fn a_heading_no_better_than_the_fix_takes_the_fix_as_it_is() {
        let f = fix_at_40_m(0.0, 0.5);
        let p = f.at_heading(0.3 + 0.05, 1f64.to_radians().powi(2), 2.0);
        assert_eq!((p.x, p.y, p.turned_rad), (f.x, f.y, 0.0));
        assert_eq!(p.cov, f.position_cov().map(|v| v * 2.0));
        // No heading at all: the same.
        let q = f.at_heading(f64::NAN, 0.0, 2.0);
        assert_eq!((q.x, q.y, q.cov), (f.x, f.y, p.cov));
    }

    #[test]
    fn the_largest_eigenvalue_of_a_rotated_diagonal_is_its_largest_entry() {
        let (s, c) = 0.7f64.sin_cos();
        let (a, d) = (4.0, 1.0);
        let m = [
            a * c * c + d * s * s,
            (a - d) * s * c,
            (a - d) * s * c,
            a * s * s + d * c * c,
        ];
        assert!((largest_eigenvalue(&m) - 4.0).abs() < 1e-12);
    }
}
