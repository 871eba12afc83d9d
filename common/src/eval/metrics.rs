//! Error statistics of an estimate against ground truth, paired sample by sample.

/// RMSE, mean, median, standard deviation (population, as numpy's), min and max
/// of a set of errors.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Stats {
    pub rmse: f64,
    pub mean: f64,
    pub median: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
    pub count: usize,
}

impl Stats {
    pub fn of(errors: &[f64]) -> Self {
        if errors.is_empty() {
            return Self::default();
        }
        let n = errors.len() as f64;
        let mut sorted = errors.to_vec();
        sorted.sort_by(f64::total_cmp);
        let mid = sorted.len() / 2;
        let median = if sorted.len().is_multiple_of(2) {
            0.5 * (sorted[mid - 1] + sorted[mid])
        } else {
            sorted[mid]
        };
        let mean = errors.iter().sum::<f64>() / n;
        Self {
            rmse: (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
            mean,
            median,
            std: (errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n).sqrt(),
            min: sorted[0],
            max: sorted[sorted.len() - 1],
            count: errors.len(),
        }
    }
}

/// χ²(2) at 95 %: a consistent 2-D estimate has 95 % of its NEES below it.
pub const CHI2_2_95: f64 = 5.991;

/// Whether a horizontal covariance tells the truth about the error (the normalised
/// estimation error squared, as Bar-Shalom defines it): mean 2 for a consistent
/// filter, above it for an overconfident one.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Consistency {
    pub mean_nees: f64,
    pub median_nees: f64,
    /// Share of samples with NEES below the χ²(2) 95 % bound (0.95 when consistent).
    pub within_95: f64,
    pub count: usize,
}

/// NEES of a horizontal error `e` (m) under the covariance `[xx, xy, yy]` (m²);
/// NaN when the covariance is not positive definite.
pub fn nees_2d(e: [f64; 2], cov: [f64; 3]) -> f64 {
    let [a, b, c] = cov;
    let det = a * c - b * b;
    if !(a > 0.0 && det > 0.0) {
        return f64::NAN;
    }
    (c * e[0] * e[0] - 2.0 * b * e[0] * e[1] + a * e[1] * e[1]) / det
}

impl Consistency {
    /// From NEES values; NaN ones (no covariance) are left out.
    pub fn of(nees: &[f64]) -> Self {
        let finite: Vec<f64> = nees.iter().copied().filter(|v| v.is_finite()).collect();
        if finite.is_empty() {
            return Self::default();
        }
        let s = Stats::of(&finite);
        Self {
            mean_nees: s.mean,
            median_nees: s.median,
            within_95: finite.iter().filter(|v| **v <= CHI2_2_95).count() as f64
                / finite.len() as f64,
            count: finite.len(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nees_of_gaussian_errors_under_their_own_covariance_is_two() {
        // A deterministic spread of errors with covariance [4, 1; 1, 2]: the NEES
        // of samples drawn from it averages 2, and of twice those errors 8.
        let cov = [4.0, 1.0, 2.0];
        let (l11, l21) = (2.0f64, 0.5f64);
        let l22 = (2.0f64 - l21 * l21).sqrt();
        let mut nees = Vec::new();
        let mut doubled = Vec::new();
        let mut rng = crate::noise::Rng::new(7);
        for _ in 0..20000 {
            let (z1, z2) = (rng.normal(), rng.normal());
            let e = [l11 * z1, l21 * z1 + l22 * z2];
            nees.push(nees_2d(e, cov));
            doubled.push(nees_2d([2.0 * e[0], 2.0 * e[1]], cov));
        }
        let c = Consistency::of(&nees);
        assert!((c.mean_nees - 2.0).abs() < 0.1, "{c:?}");
        assert!((c.within_95 - 0.95).abs() < 0.01, "{c:?}");
        assert!((Consistency::of(&doubled).mean_nees - 8.0).abs() < 0.4);
        assert!(
            nees_2d([1.0, 0.0], [1.0, 2.0, 1.0]).is_nan(),
            "not positive definite"
        );
    }

    #[test]
    fn stats_of_known_errors() {
        let s = Stats::of(&[3.0, 4.0, 0.0, 5.0]);
        assert_eq!(s.max, 5.0);
        assert_eq!(s.median, 3.5);
        assert_eq!(s.min, 0.0);
        // mean 3, squared deviations 0, 1, 9, 4
        assert!((s.std - 3.5f64.sqrt()).abs() < 1e-12);
        assert!((s.rmse - (50.0f64 / 4.0).sqrt()).abs() < 1e-12);
        assert_eq!(Stats::of(&[]).count, 0);
    }
}
