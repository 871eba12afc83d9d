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

#[cfg(test)]
mod tests {
    use super::*;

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
