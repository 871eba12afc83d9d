//! Durations over a whole run, summarised as percentiles in fixed memory.

use hdrhistogram::Histogram;

/// Samples of a duration (ns) in an HDR histogram: three significant digits from 1 ns
/// to 1,000 s in about 120 KiB, however long the run, and a quantile without a sort.
/// Quantiles are nearest rank within 0.1 %; the maximum is exact.
#[derive(Debug, Clone)]
pub struct Percentiles {
    histogram: Histogram<u32>,
    max_ns: u64,
}

const HIGHEST_NS: u64 = 1_000_000_000_000;

impl Default for Percentiles {
    fn default() -> Self {
        Self {
            // The bounds are constants that hdrhistogram accepts.
            histogram: Histogram::new_with_bounds(1, HIGHEST_NS, 3)
                .expect("valid histogram bounds"),
            max_ns: 0,
        }
    }
}

impl Percentiles {
    pub fn record_ns(&mut self, ns: u64) {
        self.max_ns = self.max_ns.max(ns);
        // Saturates instead of failing: a 1,000 s "latency" is already a stalled stage.
        self.histogram.saturating_record(ns.clamp(1, HIGHEST_NS));
    }

    pub fn len(&self) -> usize {
        self.histogram.len() as usize
    }

    pub fn is_empty(&self) -> bool {
        self.histogram.is_empty()
    }

    pub fn max_us(&self) -> f64 {
        self.max_ns as f64 / 1e3
    }

    /// The q-quantile (0..=1) by nearest rank; 0 when there are no samples.
    pub fn quantile_us(&self, q: f64) -> f64 {
        self.quantiles_us([q])[0]
    }

    pub fn quantiles_us<const N: usize>(&self, qs: [f64; N]) -> [f64; N] {
        if self.histogram.is_empty() {
            return [0.0; N];
        }
        qs.map(|q| {
            // The bucket's representative value, never above the true maximum.
            let ns = self
                .histogram
                .median_equivalent(self.histogram.value_at_quantile(q.clamp(0.0, 1.0)));
            ns.min(self.max_ns) as f64 / 1e3
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles_within_a_thousandth() {
        let mut p = Percentiles::default();
        assert_eq!(p.quantile_us(0.5), 0.0);
        for i in 1..=100u64 {
            p.record_ns(i * 1000);
        }
        let close = |got: f64, want: f64| (got - want).abs() <= 1e-3 * want;
        assert!(close(p.quantile_us(0.5), 50.0), "{}", p.quantile_us(0.5));
        assert!(close(p.quantile_us(0.99), 99.0), "{}", p.quantile_us(0.99));
        assert_eq!(p.max_us(), 100.0);
        assert_eq!(p.len(), 100);
    }

    #[test]
    fn memory_does_not_grow_with_the_samples() {
        let mut p = Percentiles::default();
        let before = p.histogram.distinct_values();
        for i in 0..1_000_000u64 {
            p.record_ns(1000 + (i * 7919) % 50_000_000);
        }
        assert_eq!(p.histogram.distinct_values(), before);
        assert_eq!(p.len(), 1_000_000);
    }
}
