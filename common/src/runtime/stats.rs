/// Samples of a duration over a whole run, summarised as percentiles.
/// At 10 Hz an hour is 36,000 samples: keeping them all is cheaper than being wrong.
#[derive(Debug, Default, Clone)]
pub struct Percentiles {
    samples_us: Vec<f32>,
    max_us: f32,
}

const MAX_SAMPLES: usize = 1 << 20;

impl Percentiles {
    pub fn record_ns(&mut self, ns: u64) {
        let us = ns as f32 / 1000.0;
        self.max_us = self.max_us.max(us);
        if self.samples_us.len() < MAX_SAMPLES {
            self.samples_us.push(us);
        }
    }

    pub fn len(&self) -> usize {
        self.samples_us.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples_us.is_empty()
    }

    pub fn max_us(&self) -> f64 {
        self.max_us as f64
    }

    /// The q-quantile (0..=1) by nearest rank; 0 when there are no samples.
    pub fn quantile_us(&self, q: f64) -> f64 {
        self.quantiles_us([q])[0]
    }

    /// Several quantiles from one sort (the runtime reports p50 and p99 every second).
    pub fn quantiles_us<const N: usize>(&self, qs: [f64; N]) -> [f64; N] {
        if self.samples_us.is_empty() {
            return [0.0; N];
        }
        let mut sorted = self.samples_us.clone();
        sorted.sort_unstable_by(f32::total_cmp);
        qs.map(|q| {
            let rank =
                ((q.clamp(0.0, 1.0) * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
            sorted[rank - 1] as f64
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles() {
        let mut p = Percentiles::default();
        assert_eq!(p.quantile_us(0.5), 0.0);
        for i in 1..=100u64 {
            p.record_ns(i * 1000);
        }
        assert_eq!(p.quantile_us(0.5), 50.0);
        assert_eq!(p.quantile_us(0.99), 99.0);
        assert_eq!(p.max_us(), 100.0);
    }
}
