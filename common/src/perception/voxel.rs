//! Voxel-grid downsampling: every occupied cubic voxel becomes the centroid of its
//! points (PCL's VoxelGrid). Voxel indices are 64-bit, so no extent or leaf size
//! overflows (PCL refuses to filter when dx*dy*dz exceeds i32).

use std::collections::HashMap;

use super::preallocated;
use crate::invalid::{self, Invalid};
use crate::msg::PointXYZI;

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct VoxelParams {
    /// Edge of a voxel, m.
    pub leaf_m: f32,
    /// Voxels with fewer points are dropped (1 keeps all: thin tower members are
    /// often one point per voxel).
    pub min_points: u32,
}

/// The filter's leaf: about the spacing of an OS0-128's beams on a tower 15 m
/// away. Tower models are sampled at it too (`tower_map::model_points`).
pub const DEFAULT_LEAF_M: f32 = 0.25;

impl VoxelParams {
    pub fn validate(&self) -> Result<(), Invalid> {
        invalid::positive("leaf_m", self.leaf_m)?;
        invalid::at_least("min_points", self.min_points, 1)
    }
}

impl Default for VoxelParams {
    fn default() -> Self {
        Self {
            leaf_m: DEFAULT_LEAF_M,
            min_points: 1,
        }
    }
}

#[derive(Debug, Clone, Copy, Default)]
struct Acc {
    sum: [f64; 4],
    n: u32,
    /// The packed voxel key (packed path only).
    key: u64,
}

impl Acc {
    fn add(&mut self, p: &PointXYZI) {
        self.sum[0] += p.x as f64;
        self.sum[1] += p.y as f64;
        self.sum[2] += p.z as f64;
        self.sum[3] += p.intensity as f64;
        self.n += 1;
    }

    fn centroid(&self) -> PointXYZI {
        let n = self.n as f64;
        PointXYZI::new(
            (self.sum[0] / n) as f32,
            (self.sum[1] / n) as f32,
            (self.sum[2] / n) as f32,
            (self.sum[3] / n) as f32,
        )
    }
}

/// floor() without the libm call (small_gicp's `fast_floor`): this runs three times
/// per point. Saturates outside the i64 range, which no real coordinate reaches.
#[inline(always)]
fn fast_floor(x: f64) -> i64 {
    let t = x as i64;
    t - ((t as f64) > x) as i64
}

/// Buffers of the voxel grid, kept from scan to scan: the open-addressing table
/// is only reset where it was used, so a scan costs its points, not the table.
#[derive(Debug, Default)]
pub struct VoxelScratch {
    /// Open-addressing table of indices into `accs`, which hold the keys: a probe
    /// that hits reads the voxel it then adds to, one cache miss fewer than a
    /// table of keys beside a table of indices.
    slots: Vec<u32>,
    accs: Vec<Acc>,
    used: Vec<u32>,
    /// Per finite point: its packed voxel key.
    keys: Vec<u64>,
}

impl VoxelScratch {
    /// Allocates (and touches) the buffers for clouds of up to `points` points, so
    /// that a stage pays for its memory at start and never in the steady state.
    pub fn with_capacity(points: usize) -> Self {
        let mut s = Self {
            accs: preallocated(points, Acc::default()),
            used: preallocated(points, 0),
            keys: preallocated(points, 0),
            ..Self::default()
        };
        s.reserve(slots_for(points));
        s
    }

    fn reserve(&mut self, slots: usize) {
        if self.slots.len() < slots {
            self.slots = vec![VACANT; slots];
        }
    }
}

/// Table slots for `points` points: always more slots than points, so probing
/// ends; no more than needed, since every probe is a likely cache miss and a
/// smaller table misses less.
fn slots_for(points: usize) -> usize {
    (points + 1).next_power_of_two().max(16)
}

const VACANT: u32 = u32::MAX;
/// Voxel indices within +-2^20 of the origin pack into 21 bits per axis (at a
/// 0.25 m leaf, 262 km around the sensor); anything farther takes the exact path.
const BIAS: i64 = 1 << 20;

/// Centroids of the occupied voxels, in order of first occupation. Non-finite
/// points are skipped; an empty input or a non-positive leaf gives an empty output.
///
/// ```
/// use pylonloc_common::msg::PointXYZI;
/// use pylonloc_common::perception::voxel::{voxel_downsample, VoxelParams};
/// let pts = [PointXYZI::new(0.1, 0.1, 0.1, 1.0), PointXYZI::new(0.3, 0.1, 0.1, 3.0), PointXYZI::new(2.0, 0.0, 0.0, 0.0)];
/// let out = voxel_downsample(&pts, &VoxelParams { leaf_m: 1.0, min_points: 1 });
/// assert_eq!(out.len(), 2);
/// assert!((out[0].x - 0.2).abs() < 1e-6 && out[0].intensity == 2.0);
/// ```
pub fn voxel_downsample(points: &[PointXYZI], params: &VoxelParams) -> Vec<PointXYZI> {
    let mut out = Vec::new();
    voxel_downsample_into(points, params, &mut VoxelScratch::default(), &mut out);
    out
}

/// As [`voxel_downsample`], reusing `scratch` and `out`'s allocations.
pub fn voxel_downsample_into(
    points: &[PointXYZI],
    params: &VoxelParams,
    scratch: &mut VoxelScratch,
    out: &mut Vec<PointXYZI>,
) {
    out.clear();
    if params.leaf_m.is_nan() || params.leaf_m <= 0.0 || points.is_empty() {
        return;
    }
    let inv = 1.0 / params.leaf_m as f64;
    let index = |v: f32| fast_floor(v as f64 * inv);
    scratch.accs.clear();
    if !packed(points, index, scratch) {
        // Kilometres at millimetre leaves: exact 64-bit indices per axis.
        scratch.accs.clear();
        let mut map: HashMap<[i64; 3], u32> = HashMap::new();
        for p in points.iter().filter(|p| p.is_finite()) {
            let k = [index(p.x), index(p.y), index(p.z)];
            let accs = &mut scratch.accs;
            let slot = *map.entry(k).or_insert_with(|| {
                accs.push(Acc::default());
                (accs.len() - 1) as u32
            });
            accs[slot as usize].add(p);
        }
    }
    out.extend(
        scratch
            .accs
            .iter()
            .filter(|a| a.n >= params.min_points)
            .map(Acc::centroid),
    );
}

/// The points into the packed-key table; `false` (and nothing kept) when a voxel
/// index does not fit in 21 bits.
fn packed(points: &[PointXYZI], index: impl Fn(f32) -> i64, s: &mut VoxelScratch) -> bool {
    // Keys first, in a pass of their own: the table pass then knows the slot a
    // point a few places ahead will probe and fetches it early. Half the points
    // of a scan open a voxel, so that probe is a cache miss the pass would
    // otherwise wait for (right after the body crop, 2.7 ms a scan became 2.2).
    s.keys.clear();
    let mut out_of_range = 0u64;
    s.keys
        .extend(points.iter().filter(|p| p.is_finite()).map(|p| {
            let (ix, iy, iz) = (index(p.x) + BIAS, index(p.y) + BIAS, index(p.z) + BIAS);
            out_of_range |= (ix | iy | iz) as u64;
            ix as u64 | (iy as u64) << 21 | (iz as u64) << 42
        }));
    if out_of_range >= 1 << 21 {
        return false;
    }
    // A larger table from an earlier scan is kept and only its first slots used, so
    // scans that straddle a power of two do not reallocate it back and forth.
    let slots = slots_for(points.len());
    s.reserve(slots);
    let mask = slots - 1;
    let slot_of = |k: u64| (k.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 32) as usize & mask;
    // Consecutive returns of a scan line often share a voxel: try the last one first.
    let mut last = 0usize;
    let finite = points.iter().filter(|p| p.is_finite());
    for (j, (p, &k)) in finite.zip(&s.keys).enumerate() {
        if let Some(&ahead) = s.keys.get(j + PREFETCH_AHEAD) {
            prefetch(&s.slots[slot_of(ahead)]);
        }
        if let Some(acc) = s.accs.get_mut(last).filter(|a| a.key == k) {
            acc.add(p);
            continue;
        }
        let mut h = slot_of(k);
        loop {
            let v = s.slots[h];
            if v == VACANT {
                s.slots[h] = s.accs.len() as u32;
                s.used.push(h as u32);
                s.accs.push(Acc {
                    key: k,
                    ..Acc::default()
                });
                break;
            }
            if s.accs[v as usize].key == k {
                break;
            }
            h = (h + 1) & mask;
        }
        last = s.slots[h] as usize;
        s.accs[last].add(p);
    }
    for &h in &s.used {
        s.slots[h as usize] = VACANT;
    }
    s.used.clear();
    true
}

/// How many points ahead the table pass fetches the slot (8 to 64 measure alike).
const PREFETCH_AHEAD: usize = 16;

/// Asks the cache for the line of `slot` without waiting for it.
#[inline(always)]
fn prefetch(slot: &u32) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is a hint that never faults, and the address is a live reference.
    unsafe {
        use core::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        _mm_prefetch::<_MM_HINT_T0>((slot as *const u32).cast());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = slot;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn huge_extents_with_small_leaves_still_filter() {
        // PCL refuses this one (index overflow); every point is its own voxel here.
        let pts: Vec<PointXYZI> = (0..1000)
            .map(|i| PointXYZI::new(i as f32 * 1000.0, -(i as f32) * 500.0, 0.0, 0.0))
            .collect();
        let out = voxel_downsample(
            &pts,
            &VoxelParams {
                leaf_m: 0.001,
                min_points: 1,
            },
        );
        assert_eq!(out.len(), 1000);
        let merged = voxel_downsample(
            &[pts[0], pts[0], PointXYZI::new(f32::NAN, 0.0, 0.0, 0.0)],
            &VoxelParams {
                leaf_m: 0.001,
                min_points: 2,
            },
        );
        assert_eq!(merged.len(), 1);
    }

    #[test]
    fn degenerate_input_gives_empty_output() {
        assert!(voxel_downsample(&[], &VoxelParams::default()).is_empty());
        let nan = [PointXYZI::new(f32::NAN, 1.0, 1.0, 0.0)];
        assert!(voxel_downsample(&nan, &VoxelParams::default()).is_empty());
        let p = [PointXYZI::new(1.0, 1.0, 1.0, 0.0)];
        assert!(voxel_downsample(
            &p,
            &VoxelParams {
                leaf_m: 0.0,
                min_points: 1
            }
        )
        .is_empty());
    }

    #[test]
    fn a_reused_scratch_gives_what_a_fresh_one_gives() {
        // A large scan leaves a large table behind; smaller scans use part of it.
        let cloud = |n: usize, seed: u64| -> Vec<PointXYZI> {
            let mut rng = crate::noise::Rng::new(seed);
            (0..n)
                .map(|_| {
                    let mut v = || rng.uniform() as f32 * 20.0 - 10.0;
                    let (x, y, z) = (v(), v(), v());
                    PointXYZI::new(x, y, z, 0.0)
                })
                .collect()
        };
        let params = VoxelParams::default();
        let mut scratch = VoxelScratch::with_capacity(70_000);
        let mut out = Vec::new();
        for (n, seed) in [(70_000, 1), (3_000, 2), (40_000, 3), (65_537, 4), (5, 5)] {
            let pts = cloud(n, seed);
            voxel_downsample_into(&pts, &params, &mut scratch, &mut out);
            assert_eq!(out, voxel_downsample(&pts, &params), "{n} points");
            assert!(!out.is_empty());
        }
    }
}
