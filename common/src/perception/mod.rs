//! The perception algorithms of the method as plain functions over slices: no IPC,
//! no stage state. The filter, segment and icp stages wire them to topics.

pub mod axis;
pub mod cluster;
pub mod conductor;
pub mod crop;
pub mod densify;
pub mod explained;
pub mod filter;
pub mod ground;
pub mod icp;
pub mod level;
pub mod localize;
pub mod model;
pub mod nearest;
pub mod pca;
pub mod perceive;
pub mod profile;
pub mod scan_fix;
pub mod segment;
pub mod tower_localizer;
pub mod tower_map;
pub mod voxel;

/// An empty vector with room for `len` elements whose pages are already written:
/// a stage that builds its buffers with this at start pays no allocation and no
/// page fault per scan, and its heap does not grow during a flight.
pub fn preallocated<T: Clone>(len: usize, fill: T) -> Vec<T> {
    let mut v = vec![fill; len];
    v.clear();
    v
}

/// The axis-aligned bounds (min, max) of `points`; `None` when there are none.
///
/// ```
/// use pylonloc_common::perception::bounds;
/// assert_eq!(bounds([[1.0, 5.0, -1.0], [0.0, 6.0, 2.0]]), Some(([0.0, 5.0, -1.0], [1.0, 6.0, 2.0])));
/// assert_eq!(bounds(std::iter::empty()), None);
/// ```
pub fn bounds(points: impl IntoIterator<Item = [f32; 3]>) -> Option<([f32; 3], [f32; 3])> {
    points.into_iter().fold(None, |b, p| {
        let (lo, hi) = b.unwrap_or((p, p));
        Some((
            [0, 1, 2].map(|a| lo[a].min(p[a])),
            [0, 1, 2].map(|a| hi[a].max(p[a])),
        ))
    })
}
