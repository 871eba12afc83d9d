//! The world the sensor sees: the ground (analytic, gently sloped and rough) and
//! every other surface as primitives in a BVH. Also knows where the sources of
//! electromagnetic interference are (conductors and tower steel).

use nalgebra::{Isometry3, Point3};

use super::bvh::Bvh;
use super::geometry::{distance_to_segment, Hit, Material, Primitive, Ray, Shape, V3};
use super::noise::mix64;
use super::tower_model::TowerModel;

/// z = z0 + slope_x * x + slope_y * y, plus a roughness of the given amplitude.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Ground {
    pub z_m: f32,
    pub slope: [f32; 2],
    pub roughness_m: f32,
}

impl Default for Ground {
    fn default() -> Self {
        Self {
            z_m: 0.0,
            slope: [0.0, 0.0],
            roughness_m: 0.03,
        }
    }
}

impl Ground {
    pub fn height(&self, x: f32, y: f32) -> f32 {
        self.z_m
            + self.slope[0] * x
            + self.slope[1] * y
            + self.roughness_m * value_noise(x * 2.0, y * 2.0)
    }

    fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        let n = V3::new(-self.slope[0], -self.slope[1], 1.0).normalize();
        let denom = ray.dir.z - self.slope[0] * ray.dir.x - self.slope[1] * ray.dir.y;
        if denom >= -1e-6 {
            return None;
        }
        let plane = |z0: f32| {
            (z0 + self.slope[0] * ray.origin.x + self.slope[1] * ray.origin.y - ray.origin.z)
                / denom
        };
        // Intersect the mean plane, then once more at the rough height found there.
        let t0 = plane(self.z_m);
        let p = ray.origin + ray.dir * t0.max(0.0);
        let bump = self.roughness_m * value_noise(p.x * 2.0, p.y * 2.0);
        let t = plane(self.z_m + bump);
        (t > 1e-4 && t < t_max).then_some(Hit {
            t,
            normal: n,
            material: Material::Ground,
        })
    }
}

/// Smooth value noise in [-1, 1] on a unit lattice.
fn value_noise(x: f32, y: f32) -> f32 {
    let (xi, yi) = (x.floor(), y.floor());
    let (fx, fy) = (x - xi, y - yi);
    let corner = |dx: f32, dy: f32| {
        let h = mix64(
            ((xi + dx) as i64 as u64).wrapping_mul(0x1F1F_1F1F)
                ^ ((yi + dy) as i64 as u64).wrapping_mul(0x9E37_79B9),
        );
        (h >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let s = |t: f32| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let top = corner(0.0, 0.0) * (1.0 - sx) + corner(1.0, 0.0) * sx;
    let bottom = corner(0.0, 1.0) * (1.0 - sx) + corner(1.0, 1.0) * sx;
    top * (1.0 - sy) + bottom * sy
}

/// Distractors: tall or vertical things that are not towers.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Distractor {
    Tree {
        x: f32,
        y: f32,
        height_m: f32,
        crown_radius_m: f32,
    },
    LampPost {
        x: f32,
        y: f32,
        height_m: f32,
    },
    Person {
        x: f32,
        y: f32,
    },
    Car {
        x: f32,
        y: f32,
        yaw_deg: f32,
    },
    Fence {
        x: f32,
        y: f32,
        x2: f32,
        y2: f32,
        height_m: f32,
    },
}

/// Cells of the surveyed conductor points that each become one straight piece, m.
const LINE_CELL_M: f32 = 3.0;

/// Surveyed conductor points as straight pieces: in each cell, a segment through
/// the points' centroid along their main horizontal direction, as long as they
/// reach along it. Cells hold points in survey order within each, so the pieces
/// come out in a fixed order.
fn line_segments(points: &[V3]) -> Vec<(V3, V3)> {
    let mut cells: std::collections::BTreeMap<(i32, i32, i32), Vec<V3>> = Default::default();
    for p in points {
        let key = (p / LINE_CELL_M).map(|v| v.floor() as i32);
        cells.entry((key.x, key.y, key.z)).or_default().push(*p);
    }
    cells
        .values()
        .filter(|c| c.len() >= 2)
        .map(|c| {
            let n = c.len() as f32;
            let m = c.iter().sum::<V3>() / n;
            let (mut xx, mut xy, mut yy) = (0.0f32, 0.0f32, 0.0f32);
            for p in c {
                let d = p - m;
                (xx, xy, yy) = (xx + d.x * d.x, xy + d.x * d.y, yy + d.y * d.y);
            }
            let angle = 0.5 * (2.0 * xy).atan2(xx - yy);
            let dir = V3::new(angle.cos(), angle.sin(), 0.0);
            let (lo, hi) = c.iter().fold((0.0f32, 0.0f32), |(lo, hi), p| {
                let s = (p - m).dot(&dir);
                (lo.min(s), hi.max(s))
            });
            (m + dir * lo, m + dir * hi)
        })
        .collect()
}

pub struct Scene {
    pub ground: Option<Ground>,
    bvh: Bvh,
    /// Segments that disturb GPS and the compass: conductors and tower axes.
    pub emi_segments: Vec<(V3, V3)>,
    /// Conductor segments alone (their direction sets the compass disturbance).
    pub conductors: Vec<(V3, V3)>,
}

#[derive(Default)]
pub struct SceneBuilder {
    ground: Option<Ground>,
    prims: Vec<Primitive>,
    emi_segments: Vec<(V3, V3)>,
    conductors: Vec<(V3, V3)>,
}

impl SceneBuilder {
    pub fn ground(mut self, ground: Ground) -> Self {
        self.ground = Some(ground);
        self
    }

    pub fn primitive(mut self, prim: Primitive) -> Self {
        self.prims.push(prim);
        self
    }

    /// A tower model placed at `world_from_tower`: each model point becomes a small
    /// disc of the model's disc radius facing the ray (hit at the point's range),
    /// and each surveyed conductor point one of the line radius.
    pub fn tower(mut self, model: &TowerModel, world_from_tower: &Isometry3<f32>) -> Self {
        for (points, radius) in [
            (&model.points, model.disc_radius_m),
            (&model.lines, model.line_radius_m),
        ] {
            for p in points {
                let c = (world_from_tower * Point3::from(*p)).coords;
                self.prims.push(Primitive {
                    shape: Shape::Disc { center: c, radius },
                    material: Material::Steel,
                });
            }
        }
        let base = (world_from_tower * Point3::origin()).coords;
        self.emi_segments
            .push((base, base + V3::new(0.0, 0.0, model.height_m())));
        // The surveyed conductors carry the current that disturbs the compass.
        let lines: Vec<V3> = model
            .lines
            .iter()
            .map(|p| (world_from_tower * Point3::from(*p)).coords)
            .collect();
        for s in line_segments(&lines) {
            self.emi_segments.push(s);
            self.conductors.push(s);
        }
        self
    }

    /// A conductor hanging between two attachment points as a catenary.
    pub fn conductor(mut self, a: V3, b: V3, sag_m: f32, radius_m: f32) -> Self {
        let span = (b - a).xy().norm().max(1e-3);
        let pieces = (span / 1.0).ceil().max(2.0) as usize;
        // A parabola is the catenary to well below a centimetre for sags of a few percent.
        let at = |s: f32| a + (b - a) * s - V3::new(0.0, 0.0, 4.0 * sag_m * s * (1.0 - s));
        for i in 0..pieces {
            let (p, q) = (
                at(i as f32 / pieces as f32),
                at((i + 1) as f32 / pieces as f32),
            );
            self.prims.push(Primitive {
                shape: Shape::Capsule {
                    a: p,
                    b: q,
                    radius: radius_m,
                },
                material: Material::Conductor,
            });
            self.emi_segments.push((p, q));
            self.conductors.push((p, q));
        }
        self
    }

    pub fn distractor(mut self, d: &Distractor, ground_z: impl Fn(f32, f32) -> f32) -> Self {
        let cap = |a: V3, b: V3, r: f32, m: Material| Primitive {
            shape: Shape::Capsule { a, b, radius: r },
            material: m,
        };
        match *d {
            Distractor::Tree {
                x,
                y,
                height_m,
                crown_radius_m,
            } => {
                let z = ground_z(x, y);
                let crown_z = z + height_m - crown_radius_m;
                self.prims.push(cap(
                    V3::new(x, y, z),
                    V3::new(x, y, crown_z),
                    0.15,
                    Material::Vegetation,
                ));
                // A crown of overlapping spheres, irregular but deterministic.
                for k in 0..12u64 {
                    let h = mix64(k ^ (x.to_bits() as u64) << 16 ^ y.to_bits() as u64);
                    let a = (h & 0xFFFF) as f32 / 65536.0 * core::f32::consts::TAU;
                    let r = crown_radius_m * (0.3 + 0.4 * ((h >> 16) & 0xFF) as f32 / 255.0);
                    let dz = crown_radius_m * (((h >> 24) & 0xFF) as f32 / 255.0 - 0.5);
                    let c = V3::new(x + r * a.cos(), y + r * a.sin(), crown_z + dz);
                    self.prims.push(Primitive {
                        shape: Shape::Sphere {
                            center: c,
                            radius: crown_radius_m * 0.55,
                        },
                        material: Material::Vegetation,
                    });
                }
            }
            Distractor::LampPost { x, y, height_m } => {
                let z = ground_z(x, y);
                let top = V3::new(x, y, z + height_m);
                self.prims
                    .push(cap(V3::new(x, y, z), top, 0.08, Material::Concrete));
                self.prims.push(cap(
                    top,
                    top + V3::new(1.2, 0.0, 0.0),
                    0.05,
                    Material::Concrete,
                ));
            }
            Distractor::Person { x, y } => {
                let z = ground_z(x, y);
                self.prims.push(cap(
                    V3::new(x, y, z + 0.25),
                    V3::new(x, y, z + 1.55),
                    0.22,
                    Material::Person,
                ));
            }
            Distractor::Car { x, y, yaw_deg } => {
                let z = ground_z(x, y);
                let yaw = yaw_deg.to_radians();
                self.prims.push(Primitive {
                    shape: Shape::Box {
                        center: V3::new(x, y, z + 0.55),
                        half: V3::new(2.25, 0.9, 0.4),
                        yaw,
                    },
                    material: Material::Vehicle,
                });
                self.prims.push(Primitive {
                    shape: Shape::Box {
                        center: V3::new(x, y, z + 1.2),
                        half: V3::new(1.2, 0.8, 0.3),
                        yaw,
                    },
                    material: Material::Vehicle,
                });
            }
            Distractor::Fence {
                x,
                y,
                x2,
                y2,
                height_m,
            } => {
                let (a, b) = (V3::new(x, y, 0.0), V3::new(x2, y2, 0.0));
                let length = (b - a).norm();
                let posts = (length / 2.5).ceil().max(1.0) as usize;
                for i in 0..=posts {
                    let p = a + (b - a) * (i as f32 / posts as f32);
                    let z = ground_z(p.x, p.y);
                    self.prims.push(cap(
                        V3::new(p.x, p.y, z),
                        V3::new(p.x, p.y, z + height_m),
                        0.05,
                        Material::Concrete,
                    ));
                }
                for level in [0.3, 0.65, 0.95] {
                    let za = ground_z(a.x, a.y) + height_m * level;
                    let zb = ground_z(b.x, b.y) + height_m * level;
                    self.prims.push(cap(
                        V3::new(a.x, a.y, za),
                        V3::new(b.x, b.y, zb),
                        0.02,
                        Material::Concrete,
                    ));
                }
            }
        }
        self
    }

    pub fn build(self) -> Scene {
        Scene {
            ground: self.ground,
            bvh: Bvh::build(self.prims),
            emi_segments: self.emi_segments,
            conductors: self.conductors,
        }
    }
}

impl Scene {
    pub fn primitives(&self) -> usize {
        self.bvh.len()
    }

    pub fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        let ground = self.ground.as_ref().and_then(|g| g.intersect(ray, t_max));
        let limit = ground.map_or(t_max, |h| h.t);
        self.bvh.intersect(ray, limit).or(ground)
    }

    pub fn ground_height(&self, x: f32, y: f32) -> f32 {
        self.ground.map_or(0.0, |g| g.height(x, y))
    }

    /// Distance from `p` to the nearest conductor or tower.
    pub fn emi_distance(&self, p: &V3) -> f32 {
        self.emi_segments
            .iter()
            .map(|(a, b)| distance_to_segment(p, a, b))
            .fold(f32::INFINITY, f32::min)
    }

    /// The nearest conductor's distance and horizontal direction (rad), if any.
    pub fn nearest_conductor(&self, p: &V3) -> Option<(f32, f32)> {
        self.conductors
            .iter()
            .map(|(a, b)| (distance_to_segment(p, a, b), (b.y - a.y).atan2(b.x - a.x)))
            .min_by(|x, y| x.0.total_cmp(&y.0))
    }
}
