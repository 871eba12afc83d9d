//! A bounding-volume hierarchy over the scene's primitives, so a ray tests a few
//! dozen of the tens of thousands of discs and members of a tower scene.

use super::geometry::{Aabb, Hit, Primitive, Ray, V3};

const LEAF_SIZE: usize = 4;

#[derive(Debug, Clone, Copy)]
struct Node {
    bounds: Aabb,
    /// Leaf: first primitive; inner: index of the left child (the right one follows it).
    start: u32,
    /// Primitives in a leaf; 0 for an inner node.
    count: u32,
}

#[derive(Debug, Clone)]
pub struct Bvh {
    nodes: Vec<Node>,
    prims: Vec<Primitive>,
}

impl Bvh {
    /// Median split along the longest axis of the centroids: fast to build and good
    /// enough for scenes of thin vertical members.
    pub fn build(mut prims: Vec<Primitive>) -> Self {
        let mut nodes = Vec::with_capacity(2 * prims.len() / LEAF_SIZE + 1);
        let bounds: Vec<Aabb> = prims.iter().map(Primitive::bounds).collect();
        let mut order: Vec<u32> = (0..prims.len() as u32).collect();
        if !prims.is_empty() {
            nodes.push(Node {
                bounds: Aabb::empty(),
                start: 0,
                count: 0,
            });
            split(&mut nodes, 0, &bounds, &mut order, 0);
        }
        let sorted: Vec<Primitive> = order.iter().map(|&i| prims[i as usize]).collect();
        prims = sorted;
        Self { nodes, prims }
    }

    pub fn len(&self) -> usize {
        self.prims.len()
    }

    pub fn is_empty(&self) -> bool {
        self.prims.is_empty()
    }

    pub fn bounds(&self) -> Option<Aabb> {
        self.nodes.first().map(|n| n.bounds)
    }

    /// Nearest hit before `t_max`.
    pub fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        if self.nodes.is_empty() {
            return None;
        }
        let inv = V3::new(1.0 / ray.dir.x, 1.0 / ray.dir.y, 1.0 / ray.dir.z);
        let mut best: Option<Hit> = None;
        let mut limit = t_max;
        let mut stack = [0u32; 64];
        let mut top = 0usize;
        self.nodes[0].bounds.hit(&ray.origin, &inv, limit)?;
        stack[top] = 0;
        top += 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            if node.count > 0 {
                let start = node.start as usize;
                for prim in &self.prims[start..start + node.count as usize] {
                    if let Some(h) = prim.intersect(ray, limit) {
                        limit = h.t;
                        best = Some(h);
                    }
                }
                continue;
            }
            let (l, r) = (node.start as usize, node.start as usize + 1);
            let tl = self.nodes[l].bounds.hit(&ray.origin, &inv, limit);
            let tr = self.nodes[r].bounds.hit(&ray.origin, &inv, limit);
            // Visit the nearer child first so the far one is often culled by `limit`.
            match (tl, tr) {
                (Some(a), Some(b)) => {
                    let (near, far) = if a <= b { (l, r) } else { (r, l) };
                    stack[top] = far as u32;
                    stack[top + 1] = near as u32;
                    top += 2;
                }
                (Some(_), None) => {
                    stack[top] = l as u32;
                    top += 1;
                }
                (None, Some(_)) => {
                    stack[top] = r as u32;
                    top += 1;
                }
                (None, None) => {}
            }
        }
        best
    }
}

const BINS: usize = 16;

fn area(b: &Aabb) -> f32 {
    let d = (b.max - b.min).map(|v| v.max(0.0));
    d.x * d.y + d.y * d.z + d.z * d.x
}

/// Binned surface-area heuristic: the split that minimises the expected cost of a
/// ray through the node (Wald 2007), or a leaf when no split pays off.
fn split(nodes: &mut Vec<Node>, index: usize, bounds: &[Aabb], order: &mut [u32], offset: usize) {
    let mut node_bounds = Aabb::empty();
    let mut centroids = Aabb::empty();
    for &i in order.iter() {
        let b = &bounds[i as usize];
        node_bounds.grow(b);
        let c = b.center();
        centroids.grow(&Aabb { min: c, max: c });
    }
    nodes[index].bounds = node_bounds;
    let extent = centroids.max - centroids.min;
    let leaf = |nodes: &mut Vec<Node>| {
        nodes[index].start = offset as u32;
        nodes[index].count = order.len() as u32;
    };
    if order.len() <= LEAF_SIZE || extent.max() <= 0.0 {
        return leaf(nodes);
    }
    let mut best = (f32::INFINITY, 0usize, 0usize);
    for axis in 0..3 {
        if extent[axis] <= 0.0 {
            continue;
        }
        let bin_of = |i: u32| {
            let c = bounds[i as usize].center()[axis];
            (((c - centroids.min[axis]) / extent[axis] * BINS as f32) as usize).min(BINS - 1)
        };
        let mut bin_bounds = [Aabb::empty(); BINS];
        let mut bin_count = [0usize; BINS];
        for &i in order.iter() {
            let b = bin_of(i);
            bin_bounds[b].grow(&bounds[i as usize]);
            bin_count[b] += 1;
        }
        // Sweep: cost of splitting after bin k = A(left) N(left) + A(right) N(right).
        let mut right_area = [0.0f32; BINS];
        let mut acc = Aabb::empty();
        let mut n = 0;
        let mut right_n = [0usize; BINS];
        for k in (1..BINS).rev() {
            acc.grow(&bin_bounds[k]);
            n += bin_count[k];
            right_area[k] = area(&acc);
            right_n[k] = n;
        }
        let mut acc = Aabb::empty();
        let mut n = 0;
        for k in 0..BINS - 1 {
            acc.grow(&bin_bounds[k]);
            n += bin_count[k];
            if n == 0 || right_n[k + 1] == 0 {
                continue;
            }
            let cost = area(&acc) * n as f32 + right_area[k + 1] * right_n[k + 1] as f32;
            if cost < best.0 {
                best = (cost, axis, k);
            }
        }
    }
    let leaf_cost = area(&node_bounds) * order.len() as f32;
    if !best.0.is_finite() || (best.0 >= leaf_cost && order.len() <= 4 * LEAF_SIZE) {
        return leaf(nodes);
    }
    let (_, axis, k) = best;
    let threshold = centroids.min[axis] + extent[axis] * (k + 1) as f32 / BINS as f32;
    // Partition in place: left of the bin boundary first.
    let mut mid = 0;
    for i in 0..order.len() {
        if bounds[order[i] as usize].center()[axis] < threshold {
            order.swap(i, mid);
            mid += 1;
        }
    }
    if mid == 0 || mid == order.len() {
        mid = order.len() / 2;
        order.select_nth_unstable_by(mid, |&a, &b| {
            bounds[a as usize].center()[axis].total_cmp(&bounds[b as usize].center()[axis])
        });
    }
    let left = nodes.len();
    nodes.push(Node {
        bounds: Aabb::empty(),
        start: 0,
        count: 0,
    });
    nodes.push(Node {
        bounds: Aabb::empty(),
        start: 0,
        count: 0,
    });
    nodes[index].start = left as u32;
    let (lo, hi) = order.split_at_mut(mid);
    split(nodes, left, bounds, lo, offset);
    split(nodes, left + 1, bounds, hi, offset + mid);
}

#[cfg(test)]
mod tests {
    use super::super::geometry::{Material, Shape};
    use super::*;

    #[test]
    fn the_bvh_finds_the_same_nearest_hit_as_testing_every_primitive() {
        let mut rng = super::super::noise::Rng::new(1);
        let prims: Vec<Primitive> = (0..2000)
            .map(|_| {
                let c = V3::new(
                    rng.uniform() as f32 * 40.0 - 20.0,
                    rng.uniform() as f32 * 40.0 - 20.0,
                    rng.uniform() as f32 * 20.0,
                );
                Primitive {
                    shape: Shape::Sphere {
                        center: c,
                        radius: 0.3,
                    },
                    material: Material::Steel,
                }
            })
            .collect();
        let bvh = Bvh::build(prims.clone());
        let mut hits = 0;
        for i in 0..3000 {
            let az = i as f32 * 0.0021;
            let el = ((i % 37) as f32 / 37.0 - 0.3) * 1.2;
            let ray = Ray {
                origin: V3::new(0.0, 0.0, 5.0),
                dir: V3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin()),
            };
            let brute = prims
                .iter()
                .filter_map(|p| p.intersect(&ray, 100.0))
                .map(|h| h.t)
                .fold(f32::INFINITY, f32::min);
            let fast = bvh.intersect(&ray, 100.0).map_or(f32::INFINITY, |h| h.t);
            assert_eq!(brute, fast, "ray {i}");
            hits += brute.is_finite() as usize;
        }
        assert!(hits > 300, "too few hits to mean anything: {hits}");
    }
}
