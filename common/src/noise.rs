//! Deterministic randomness (simulation noise, RANSAC sampling). Two kinds: a counter-based hash for
//! per-point noise (the same point gets the same noise whatever the thread count),
//! and a small sequential generator (xoshiro256++) for the sensor error processes.
//! Both are specified bit for bit here, so a seed means the same flight forever.

/// SplitMix64 finaliser: a well-mixed 64-bit hash of `x`.
pub fn mix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Uniform in [0, 1) from the key (seed, a, b, c).
pub fn uniform_at(seed: u64, a: u64, b: u64, c: u64) -> f64 {
    let h = mix64(seed ^ mix64(a ^ mix64(b ^ mix64(c))));
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Standard normal from the key, by Box-Muller on two hashed uniforms.
pub fn normal_at(seed: u64, a: u64, b: u64, c: u64) -> f64 {
    let u1 = uniform_at(seed, a, b, c.wrapping_mul(2)).max(1e-300);
    let u2 = uniform_at(seed, a, b, c.wrapping_mul(2) + 1);
    (-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()
}

/// xoshiro256++ seeded through SplitMix64.
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        let mut x = seed;
        let mut next = || {
            x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
            mix64(x)
        };
        Self {
            s: [next(), next(), next(), next()],
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        let result = (self.s[0].wrapping_add(self.s[3]))
            .rotate_left(23)
            .wrapping_add(self.s[0]);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    pub fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (core::f64::consts::TAU * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_have_unit_variance_and_hashes_are_reproducible() {
        let mut rng = Rng::new(7);
        let xs: Vec<f64> = (0..200_000).map(|_| rng.normal()).collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / xs.len() as f64;
        assert!(
            mean.abs() < 0.01 && (var - 1.0).abs() < 0.01,
            "{mean} {var}"
        );
        let hs: Vec<f64> = (0..200_000).map(|i| normal_at(3, i, 1, 2)).collect();
        let var = hs.iter().map(|x| x * x).sum::<f64>() / hs.len() as f64;
        assert!((var - 1.0).abs() < 0.01);
        assert_eq!(normal_at(3, 5, 1, 2), normal_at(3, 5, 1, 2));
        assert_ne!(normal_at(3, 5, 1, 2), normal_at(4, 5, 1, 2));
    }
}
