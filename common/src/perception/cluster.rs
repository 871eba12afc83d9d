//! Euclidean cluster extraction (PCL's EuclideanClusterExtraction): the connected
//! components of the graph that links every two points within the tolerance.
//!
//! Two methods give the same clusters:
//! - `KdTree`: PCL's algorithm, breadth-first growth over the radius neighbours of
//!   every point, found with a k-d tree (kiddo). One radius query per point.
//! - `Grid` (default): points are binned into cubic cells of side r/sqrt(3), so all
//!   points of one cell are within r of each other and form one node; a union-find
//!   then joins neighbouring cells that have a pair of points within r, and skips
//!   the pair test once two cells are already joined. On voxel-filtered scans this
//!   is about 3x faster than the per-point queries, which are the step's whole cost.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use super::bounds;
use crate::msg::PointXYZI;

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ClusterMethod {
    #[default]
    Grid,
    KdTree,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClusterParams {
    /// Neighbour radius, m.
    pub tolerance_m: f32,
    pub min_points: usize,
    pub max_points: usize,
    pub method: ClusterMethod,
}

impl Default for ClusterParams {
    fn default() -> Self {
        Self {
            tolerance_m: 0.8,
            min_points: 30,
            max_points: 200_000,
            method: ClusterMethod::Grid,
        }
    }
}

/// Clusters in one index buffer, so a scan's clusters cost no allocation once the
/// buffers have grown: cluster `k` is `indices[spans[k]]`.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Clusters {
    indices: Vec<u32>,
    /// (start, len) into `indices`.
    spans: Vec<(u32, u32)>,
}

impl Clusters {
    pub fn len(&self) -> usize {
        self.spans.len()
    }

    pub fn is_empty(&self) -> bool {
        self.spans.is_empty()
    }

    pub fn get(&self, k: usize) -> &[u32] {
        let (start, len) = self.spans[k];
        &self.indices[start as usize..(start + len) as usize]
    }

    pub fn iter(&self) -> impl Iterator<Item = &[u32]> + '_ {
        (0..self.len()).map(|k| self.get(k))
    }

    pub fn clear(&mut self) {
        self.indices.clear();
        self.spans.clear();
    }

    /// Appends a cluster of these point indices.
    pub fn push(&mut self, indices: impl IntoIterator<Item = u32>) {
        let start = self.indices.len() as u32;
        self.indices.extend(indices);
        self.spans.push((start, self.indices.len() as u32 - start));
    }

    /// Drops the last cluster.
    pub fn pop(&mut self) {
        if let Some((start, _)) = self.spans.pop() {
            self.indices.truncate(start as usize);
        }
    }

    /// Each cluster's indices ascending; clusters largest first (ties: the lowest
    /// first index first).
    fn sort(&mut self) {
        for &(start, len) in &self.spans {
            self.indices[start as usize..(start + len) as usize].sort_unstable();
        }
        let indices = &self.indices;
        self.spans.sort_unstable_by_key(|&(start, len)| {
            (std::cmp::Reverse(len), indices[start as usize])
        });
    }
}

/// The grid method's working buffers, kept between scans.
#[derive(Debug, Default)]
pub struct ClusterScratch {
    /// (cell key, point index), sorted.
    keyed: Vec<(u64, u32)>,
    /// (key, first index into `keyed`) of every occupied cell.
    cells: Vec<(u64, u32)>,
    sets: UnionFind,
    points_in: Vec<u32>,
    /// The output cluster of a wanted root, then its next free place.
    slot_of: Vec<u32>,
    next: Vec<u32>,
}

/// Point indices of every cluster of size within [min_points, max_points], largest
/// first (ties: the one with the lowest point index first), each in ascending index
/// order, into `out`. Non-finite points belong to no cluster.
pub fn euclidean_clusters_into(
    points: &[PointXYZI],
    params: &ClusterParams,
    scratch: &mut ClusterScratch,
    out: &mut Clusters,
) {
    out.clear();
    if points.is_empty() || params.tolerance_m.is_nan() || params.tolerance_m <= 0.0 {
        return;
    }
    let (r, sizes) = (params.tolerance_m, params.min_points..=params.max_points);
    let gridded =
        params.method == ClusterMethod::Grid && grid_components(points, r, &sizes, scratch, out);
    if !gridded {
        kd_tree_components(points, r, &sizes, out);
    }
    out.sort();
}

/// As `euclidean_clusters_into`, each cluster in a Vec of its own.
pub fn euclidean_clusters(points: &[PointXYZI], params: &ClusterParams) -> Vec<Vec<u32>> {
    let mut out = Clusters::default();
    euclidean_clusters_into(points, params, &mut ClusterScratch::default(), &mut out);
    out.iter().map(<[u32]>::to_vec).collect()
}

/// Every connected component with a number of points in `sizes`, by breadth-first
/// growth over k-d tree radius queries.
fn kd_tree_components(points: &[PointXYZI], r: f32, sizes: &Sizes, out: &mut Clusters) {
    let finite: Vec<u32> = (0..points.len() as u32)
        .filter(|&i| points[i as usize].is_finite())
        .collect();
    let coords: Vec<[f32; 3]> = finite
        .iter()
        .map(|&i| {
            let p = &points[i as usize];
            [p.x, p.y, p.z]
        })
        .collect();
    let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(&coords) else {
        return;
    };
    let r2 = r * r;
    let mut visited = vec![false; coords.len()];
    let mut queue = Vec::new();
    for seed in 0..coords.len() {
        if visited[seed] {
            continue;
        }
        visited[seed] = true;
        queue.clear();
        queue.push(seed as u32);
        let mut head = 0;
        while head < queue.len() {
            let q = coords[queue[head] as usize];
            head += 1;
            // Visiting, not collecting: no result Vec per query.
            tree.query(&q)
                .within::<SquaredEuclidean<f32>>(r2)
                .unsorted()
                .visit(|nb| {
                    let i = nb.item as usize;
                    if !visited[i] {
                        visited[i] = true;
                        queue.push(i as u32);
                    }
                });
        }
        if sizes.contains(&queue.len()) {
            out.push(queue.iter().map(|&k| finite[k as usize]));
        }
    }
}

type Sizes = std::ops::RangeInclusive<usize>;

/// Bits per axis of a packed cell key.
const AXIS_BITS: u32 = 21;

/// Key offsets of the 12 columns with a greater (x, y) within two cells.
const COLUMNS: [i64; 12] = {
    let mut columns = [0i64; 12];
    let (mut k, mut dx) = (0, 0i64);
    while dx <= 2 {
        let mut dy = -2i64;
        while dy <= 2 {
            if dx > 0 || dy > 0 {
                columns[k] = (dx << (2 * AXIS_BITS)) + (dy << AXIS_BITS);
                k += 1;
            }
            dy += 1;
        }
        dx += 1;
    }
    columns
};

/// Every connected component with a number of points in `sizes`, by union-find
/// over cells of side r/sqrt(3), into `out`; false when the cloud spans more cells
/// than a key packs (then the k-d tree serves).
fn grid_components(
    points: &[PointXYZI],
    r: f32,
    sizes: &Sizes,
    scratch: &mut ClusterScratch,
    out: &mut Clusters,
) -> bool {
    // A hair under r/sqrt(3): two points of one cell are always within r.
    let side = r / 3f32.sqrt() * (1.0 - 1e-6);
    let finite = || points.iter().enumerate().filter(|(_, p)| p.is_finite());
    let Some((lo, hi)) = bounds(finite().map(|(_, p)| p.xyz())) else {
        return true;
    };
    // Cell coordinates from 2 to 2^21 - 3, so that a neighbour offset of +-2
    // never carries into or borrows from the next axis of the key.
    let limit = ((1u64 << AXIS_BITS) - 6) as f64;
    if (0..3).any(|a| ((hi[a] as f64 - lo[a] as f64) / side as f64) >= limit) {
        return false;
    }
    let cell_of = |p: &PointXYZI| -> [u64; 3] {
        let c = |v: f32, a: usize| ((v as f64 - lo[a] as f64) / side as f64) as u64 + 2;
        [c(p.x, 0), c(p.y, 1), c(p.z, 2)]
    };
    let pack = |c: [u64; 3]| (c[0] << (2 * AXIS_BITS)) | (c[1] << AXIS_BITS) | c[2];
    let ClusterScratch {
        keyed,
        cells,
        sets,
        points_in,
        slot_of,
        next,
    } = scratch;
    // Points sorted by cell: each occupied cell is one run.
    keyed.clear();
    keyed.extend(finite().map(|(i, p)| (pack(cell_of(p)), i as u32)));
    keyed.sort_unstable();
    cells.clear();
    for (k, &(key, _)) in keyed.iter().enumerate() {
        if cells.last().is_none_or(|&(last, _)| last != key) {
            cells.push((key, k as u32));
        }
    }
    let (keyed, cells) = (&*keyed, &*cells);
    let run = |c: usize| {
        let start = cells[c].1 as usize;
        let end = cells.get(c + 1).map_or(keyed.len(), |n| n.1 as usize);
        &keyed[start..end]
    };
    sets.reset(cells.len());
    let r2 = r * r;
    let near = |a: &[(u64, u32)], b: &[(u64, u32)]| {
        a.iter().any(|&(_, i)| {
            let p = &points[i as usize];
            b.iter().any(|&(_, j)| {
                let q = &points[j as usize];
                (p.x - q.x).powi(2) + (p.y - q.y).powi(2) + (p.z - q.z).powi(2) <= r2
            })
        })
    };
    let join = |sets: &mut UnionFind, a: usize, b: usize| {
        let (ra, rb) = (sets.find(a), sets.find(b));
        if ra != rb && near(run(a), run(b)) {
            sets.union_roots(ra, rb);
        }
    };
    // Half of the 5x5x5 block of cells around each cell (a cell two away on every
    // axis can still hold a point within r: their nearest corners are r apart):
    // the two above it in its own column, and the z-2..z+2 ranges of the 12
    // columns with a greater (x, y). Keys are sorted by (x, y, z), so each of those
    // ranges starts at a key that only grows from one cell to the next, and is
    // found by a cursor that only moves forward: no hashing, no search.
    let mut cursors = [0usize; COLUMNS.len()];
    for c in 0..cells.len() {
        let key = cells[c].0;
        let above = cells[c + 1..].iter().take_while(|n| n.0 - key <= 2).count();
        for n in c + 1..c + 1 + above {
            join(sets, c, n);
        }
        for (column, cursor) in COLUMNS.iter().zip(&mut cursors) {
            let lo = (key as i64 + column - 2) as u64;
            while *cursor < cells.len() && cells[*cursor].0 < lo {
                *cursor += 1;
            }
            let range = cells[*cursor..]
                .iter()
                .take_while(|n| n.0 <= lo + 4)
                .count();
            for n in *cursor..*cursor + range {
                join(sets, c, n);
            }
        }
    }
    // Points per component first: only components of a wanted size are gathered
    // (most of a scan's components are specks), each into its own stretch of
    // `out.indices`.
    points_in.clear();
    points_in.resize(cells.len(), 0);
    for c in 0..cells.len() {
        points_in[sets.find(c)] += run(c).len() as u32;
    }
    slot_of.clear();
    slot_of.resize(cells.len(), u32::MAX);
    next.clear();
    let mut total = 0u32;
    for c in 0..cells.len() {
        let root = sets.find(c);
        if slot_of[root] == u32::MAX && sizes.contains(&(points_in[root] as usize)) {
            slot_of[root] = out.spans.len() as u32;
            out.spans.push((total, points_in[root]));
            next.push(total);
            total += points_in[root];
        }
    }
    out.indices.resize(total as usize, 0);
    for c in 0..cells.len() {
        let slot = slot_of[sets.find(c)];
        if slot == u32::MAX {
            continue;
        }
        let at = &mut next[slot as usize];
        for &(_, i) in run(c) {
            out.indices[*at as usize] = i;
            *at += 1;
        }
    }
    true
}

/// Disjoint sets with path halving and union by size.
#[derive(Debug, Default)]
struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    /// `n` singletons, in the buffers of the last use.
    fn reset(&mut self, n: usize) {
        self.parent.clear();
        self.parent.extend(0..n as u32);
        self.size.clear();
        self.size.resize(n, 1);
    }

    fn find(&mut self, mut x: usize) -> usize {
        while self.parent[x] as usize != x {
            let grand = self.parent[self.parent[x] as usize];
            self.parent[x] = grand;
            x = grand as usize;
        }
        x
    }

    /// Joins the sets of two different roots.
    fn union_roots(&mut self, mut a: usize, mut b: usize) {
        if self.size[a] < self.size[b] {
            std::mem::swap(&mut a, &mut b);
        }
        self.parent[b] = a as u32;
        self.size[a] += self.size[b];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(tolerance_m: f32, method: ClusterMethod) -> ClusterParams {
        ClusterParams {
            tolerance_m,
            min_points: 5,
            max_points: 1000,
            method,
        }
    }

    #[test]
    fn two_separated_blobs_make_two_clusters_and_specks_none() {
        let mut pts = Vec::new();
        for i in 0..100 {
            pts.push(PointXYZI::new(
                (i % 10) as f32 * 0.2,
                (i / 10) as f32 * 0.2,
                0.0,
                0.0,
            ));
            pts.push(PointXYZI::new(
                10.0 + (i % 10) as f32 * 0.2,
                (i / 10) as f32 * 0.2,
                0.0,
                0.0,
            ));
        }
        pts.push(PointXYZI::new(50.0, 50.0, 50.0, 0.0));
        pts.push(PointXYZI::new(f32::NAN, 0.0, 0.0, 0.0));
        for method in [ClusterMethod::Grid, ClusterMethod::KdTree] {
            let c = euclidean_clusters(&pts, &params(0.5, method));
            assert_eq!(c.len(), 2, "{method:?}");
            assert!(c.iter().all(|c| c.len() == 100), "{method:?}");
        }
    }

    /// Deterministic pseudo-random points: clumps, lines and scatter, at spacings
    /// around the tolerance, where the two methods could disagree.
    fn scene(n: usize, seed: u64) -> Vec<PointXYZI> {
        let mut s = seed;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32) / (1u64 << 24) as f32
        };
        (0..n)
            .map(|_| {
                let (u, v, w) = (next(), next(), next());
                match (next() * 3.0) as u32 {
                    0 => PointXYZI::new(u * 30.0, v * 30.0, w * 10.0, 0.0),
                    1 => PointXYZI::new(u * 40.0 - 20.0, 3.0 + v * 0.1, 5.0, 0.0),
                    _ => PointXYZI::new(10.0 + u * 2.0, -5.0 + v * 2.0, w * 15.0, 0.0),
                }
            })
            .collect()
    }

    #[test]
    fn the_grid_and_the_kd_tree_give_the_same_clusters() {
        for (seed, r) in [(1, 0.8f32), (2, 0.5), (3, 1.3), (4, 0.3)] {
            let pts = scene(3000, seed);
            let p = |method| ClusterParams {
                min_points: 1,
                max_points: usize::MAX,
                ..params(r, method)
            };
            let grid = euclidean_clusters(&pts, &p(ClusterMethod::Grid));
            let tree = euclidean_clusters(&pts, &p(ClusterMethod::KdTree));
            assert!(grid.len() > 3, "seed {seed}: {} clusters", grid.len());
            assert_eq!(grid, tree, "seed {seed}, r {r}");
        }
    }

    #[test]
    fn a_cloud_wider_than_the_grid_keys_falls_back_to_the_kd_tree() {
        let mut pts: Vec<PointXYZI> = (0..40)
            .map(|i| PointXYZI::new(i as f32 * 0.1, 0.0, 0.0, 0.0))
            .collect();
        pts.extend((0..40).map(|i| PointXYZI::new(1e7 + i as f32, 0.0, 0.0, 0.0)));
        let c = euclidean_clusters(&pts, &params(0.5, ClusterMethod::Grid));
        assert_eq!(c.len(), 1);
        assert_eq!(c[0], (0..40).collect::<Vec<u32>>());
    }
}
