//! A scan thinned for people to look at: a coarse voxel grid at a low rate, at most
//! so many points. What a radio link carries (the bridge stage) and what a viewer
//! draws without falling behind (the viz stage); never what the localiser uses.

use crate::invalid::{self, Invalid, Rule};
use crate::msg::PointXYZI;
use crate::perception::voxel::{voxel_downsample_into, VoxelParams, VoxelScratch};

/// How much of a scan to show.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThinParams {
    pub leaf_m: f32,
    /// Clouds per second at most.
    pub max_hz: f64,
    /// Points per cloud at most (evenly thinned beyond).
    pub max_points: usize,
}

impl Default for ThinParams {
    fn default() -> Self {
        Self {
            leaf_m: 1.0,
            max_hz: 1.0,
            max_points: 20_000,
        }
    }
}

impl ThinParams {
    pub fn validate(&self) -> Result<(), Invalid> {
        // Infinite is no leaf and no rate either.
        invalid::positive("leaf_m", self.leaf_m)?;
        if !self.leaf_m.is_finite() {
            return Err(Invalid::new("leaf_m", self.leaf_m, Rule::Positive));
        }
        invalid::positive("max_hz", self.max_hz)?;
        if !self.max_hz.is_finite() {
            return Err(Invalid::new("max_hz", self.max_hz, Rule::Positive));
        }
        invalid::at_least("max_points", self.max_points, 1)
    }
}

/// The rate limit's memory and the buffers, reused scan after scan.
#[derive(Debug, Default)]
pub struct Thinner {
    params: ThinParams,
    last_ns: Option<u64>,
    voxel: VoxelScratch,
    /// The last thinned cloud.
    pub points: Vec<PointXYZI>,
}

impl Thinner {
    pub fn new(params: ThinParams) -> Self {
        Self {
            params,
            ..Self::default()
        }
    }

    /// Thins `points` (stamped `stamp_ns`) into `self.points`; false, and nothing
    /// done, when it is not yet time for another cloud.
    pub fn thin(&mut self, stamp_ns: u64, points: &[PointXYZI]) -> bool {
        let period_ns = (1e9 / self.params.max_hz) as u64;
        // A little slack, so 10 Hz scans give 1 Hz and not every 11th scan.
        if self
            .last_ns
            .is_some_and(|last| stamp_ns < last + period_ns - period_ns / 20)
        {
            return false;
        }
        self.last_ns = Some(stamp_ns);
        // The voxel grid leaves NaN points out itself.
        let voxel = VoxelParams {
            leaf_m: self.params.leaf_m,
            min_points: 1,
        };
        voxel_downsample_into(points, &voxel, &mut self.voxel, &mut self.points);
        let (n, max) = (self.points.len(), self.params.max_points);
        if n > max {
            // Evenly over the cloud, in place: index i * n / max >= i.
            for i in 0..max {
                self.points[i] = self.points[i * n / max];
            }
            self.points.truncate(max);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> Vec<PointXYZI> {
        (0..n)
            .map(|i| PointXYZI::new(i as f32 * 2.0, 0.0, 0.0, 1.0))
            .collect()
    }

    #[test]
    fn clouds_come_at_the_rate_and_size_asked_and_nan_points_never() {
        let mut t = Thinner::new(ThinParams {
            leaf_m: 1.0,
            max_hz: 1.0,
            max_points: 50,
        });
        let mut cloud = grid(200);
        cloud.push(PointXYZI::new(f32::NAN, 0.0, 0.0, 0.0));
        let sent: Vec<u64> = (0..25u64)
            .map(|k| k * 100_000_000)
            .filter(|&stamp| t.thin(stamp, &cloud))
            .collect();
        // 10 Hz in, 1 Hz out: the scans at 0, 1 and 2 s.
        assert_eq!(sent, [0, 1_000_000_000, 2_000_000_000]);
        assert_eq!(t.points.len(), 50);
        assert!(t.points.iter().all(PointXYZI::is_finite));
        // Spread over the whole cloud, not its first 50 points.
        let far = t.points.iter().map(|p| p.x).fold(0.0, f32::max);
        assert!(far > 390.0, "{far}");
    }

    #[test]
    fn a_bad_parameter_is_named_with_its_value() {
        let p = ThinParams {
            max_hz: 0.0,
            ..ThinParams::default()
        };
        assert_eq!(
            p.validate().unwrap_err().to_string(),
            "max_hz = 0 must be above 0"
        );
    }
}
