//! The shapes a scene is made of and their ray intersections (single precision:
//! scenes span a few hundred metres, and millimetres are below the sensor noise).

use nalgebra::Vector3;

pub type V3 = Vector3<f32>;

/// What a surface is made of: decides its reflectivity, how far the sensor sees it
/// and how often a return drops out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Material {
    Ground,
    /// Galvanised lattice steel: thin, dark, seen only to about 35 m.
    Steel,
    Conductor,
    Vegetation,
    Concrete,
    Vehicle,
    Person,
    Uav,
}

impl Material {
    /// Lambertian reflectivity, 0..1.
    pub fn reflectivity(self) -> f32 {
        match self {
            Material::Ground => 0.25,
            Material::Steel => 0.12,
            Material::Conductor => 0.3,
            Material::Vegetation => 0.4,
            Material::Concrete => 0.35,
            Material::Vehicle => 0.5,
            Material::Person => 0.3,
            Material::Uav => 0.2,
        }
    }

    /// Farthest return on this material, m.
    pub fn max_range(self, sensor_max: f32) -> f32 {
        match self {
            Material::Steel | Material::Conductor => sensor_max.min(35.0),
            _ => sensor_max,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: V3,
    /// Unit length.
    pub dir: V3,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub normal: V3,
    pub material: Material,
}

/// A bounded primitive of the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    Sphere {
        center: V3,
        radius: f32,
    },
    /// A disc of `radius` through `center` that faces every ray: a surveyed
    /// point, hit at its own range. A sphere would return its near side, up to
    /// a radius short of the point, and move a surveyed tower towards the sensor.
    Disc {
        center: V3,
        radius: f32,
    },
    /// A cylinder with hemispherical caps around the segment a-b: lattice members,
    /// conductors, poles, trunks, people.
    Capsule {
        a: V3,
        b: V3,
        radius: f32,
    },
    /// A box rotated by `yaw` about the vertical axis.
    Box {
        center: V3,
        half: V3,
        yaw: f32,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Primitive {
    pub shape: Shape,
    pub material: Material,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: V3,
    pub max: V3,
}

impl Aabb {
    pub fn empty() -> Self {
        Self {
            min: V3::repeat(f32::INFINITY),
            max: V3::repeat(f32::NEG_INFINITY),
        }
    }

    pub fn grow(&mut self, other: &Aabb) {
        self.min = self.min.inf(&other.min);
        self.max = self.max.sup(&other.max);
    }

    pub fn center(&self) -> V3 {
        (self.min + self.max) * 0.5
    }

    /// Entry distance of the ray into the box if it enters before `t_max` (slab
    /// test). Plain comparisons instead of NaN-aware min/max: this is the hot loop.
    #[inline]
    pub fn hit(&self, origin: &V3, inv_dir: &V3, t_max: f32) -> Option<f32> {
        #[inline(always)]
        fn lo(a: f32, b: f32) -> f32 {
            if a < b {
                a
            } else {
                b
            }
        }
        #[inline(always)]
        fn hi(a: f32, b: f32) -> f32 {
            if a > b {
                a
            } else {
                b
            }
        }
        let (x1, x2) = (
            (self.min.x - origin.x) * inv_dir.x,
            (self.max.x - origin.x) * inv_dir.x,
        );
        let (y1, y2) = (
            (self.min.y - origin.y) * inv_dir.y,
            (self.max.y - origin.y) * inv_dir.y,
        );
        let (z1, z2) = (
            (self.min.z - origin.z) * inv_dir.z,
            (self.max.z - origin.z) * inv_dir.z,
        );
        let near = hi(hi(lo(x1, x2), lo(y1, y2)), hi(lo(z1, z2), 0.0));
        let far = lo(lo(hi(x1, x2), hi(y1, y2)), lo(hi(z1, z2), t_max));
        (near <= far).then_some(near)
    }
}

impl Primitive {
    pub fn bounds(&self) -> Aabb {
        match self.shape {
            Shape::Sphere { center, radius } | Shape::Disc { center, radius } => Aabb {
                min: center - V3::repeat(radius),
                max: center + V3::repeat(radius),
            },
            Shape::Capsule { a, b, radius } => Aabb {
                min: a.inf(&b) - V3::repeat(radius),
                max: a.sup(&b) + V3::repeat(radius),
            },
            Shape::Box { center, half, yaw } => {
                let (s, c) = yaw.sin_cos();
                let ex = (c * half.x).abs() + (s * half.y).abs();
                let ey = (s * half.x).abs() + (c * half.y).abs();
                let e = V3::new(ex, ey, half.z);
                Aabb {
                    min: center - e,
                    max: center + e,
                }
            }
        }
    }

    /// Nearest intersection with `t` in (0, t_max).
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        let hit = |t: f32, normal: V3| {
            (t > 1e-4 && t < t_max).then_some(Hit {
                t,
                normal,
                material: self.material,
            })
        };
        match self.shape {
            Shape::Sphere { center, radius } => {
                let oc = ray.origin - center;
                let b = oc.dot(&ray.dir);
                let c = oc.norm_squared() - radius * radius;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let sq = disc.sqrt();
                // The far root serves rays that start inside (a sphere around the sensor).
                let t = if -b - sq > 1e-4 { -b - sq } else { -b + sq };
                hit(t, (ray.origin + ray.dir * t - center) / radius)
            }
            Shape::Disc { center, radius } => {
                let oc = ray.origin - center;
                let t = -oc.dot(&ray.dir);
                let miss2 = oc.norm_squared() - t * t;
                if miss2 > radius * radius {
                    return None;
                }
                // Shaded as the sphere's near side would be.
                let near = t - (radius * radius - miss2).max(0.0).sqrt();
                hit(t, (ray.origin + ray.dir * near - center) / radius)
            }
            Shape::Capsule { a, b, radius } => {
                capsule(ray, a, b, radius).and_then(|(t, n)| hit(t, n))
            }
            Shape::Box { center, half, yaw } => {
                // Into the box frame: rotate by -yaw about z.
                let (s, c) = yaw.sin_cos();
                let rot = |v: V3| V3::new(c * v.x + s * v.y, -s * v.x + c * v.y, v.z);
                let o = rot(ray.origin - center);
                let d = rot(ray.dir);
                let inv = V3::new(1.0 / d.x, 1.0 / d.y, 1.0 / d.z);
                let t1 = (-half - o).component_mul(&inv);
                let t2 = (half - o).component_mul(&inv);
                let tmin = t1.inf(&t2);
                let tmax = t1.sup(&t2);
                let (near, axis) = (0..3)
                    .map(|i| (tmin[i], i))
                    .fold((f32::NEG_INFINITY, 0), |m, x| if x.0 > m.0 { x } else { m });
                let far = tmax.min();
                if near > far || far < 1e-4 {
                    return None;
                }
                let mut n_local = V3::zeros();
                n_local[axis] = -d[axis].signum();
                let n = V3::new(
                    c * n_local.x - s * n_local.y,
                    s * n_local.x + c * n_local.y,
                    n_local.z,
                );
                hit(near, n)
            }
        }
    }
}

/// Ray against a capsule (Inigo Quilez's closed form).
fn capsule(ray: &Ray, pa: V3, pb: V3, r: f32) -> Option<(f32, V3)> {
    let ba = pb - pa;
    let oa = ray.origin - pa;
    let baba = ba.dot(&ba);
    let bard = ba.dot(&ray.dir);
    let baoa = ba.dot(&oa);
    let rdoa = ray.dir.dot(&oa);
    let oaoa = oa.dot(&oa);
    let a = baba - bard * bard;
    let b = baba * rdoa - baoa * bard;
    let c = baba * oaoa - baoa * baoa - r * r * baba;
    let h = b * b - a * c;
    if h >= 0.0 && a.abs() > 1e-12 {
        let t = (-b - h.sqrt()) / a;
        let y = baoa + t * bard;
        if y > 0.0 && y < baba {
            let p = ray.origin + ray.dir * t;
            let axis = pa + ba * (y / baba);
            return Some((t, (p - axis) / r));
        }
    }
    // The caps: the nearer hit of the two end spheres.
    let mut best: Option<(f32, V3)> = None;
    for (center, o) in [(pa, oa), (pb, ray.origin - pb)] {
        let b = ray.dir.dot(&o);
        let c = o.dot(&o) - r * r;
        let h = b * b - c;
        if h > 0.0 {
            let t = -b - h.sqrt();
            if t > 1e-4 && best.is_none_or(|(bt, _)| t < bt) {
                let p = ray.origin + ray.dir * t;
                best = Some((t, (p - center) / r));
            }
        }
    }
    best
}

/// Distance from `p` to the segment a-b.
pub fn distance_to_segment(p: &V3, a: &V3, b: &V3) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared().max(1e-12)).clamp(0.0, 1.0);
    (p - (a + ab * t)).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f32; 3], d: [f32; 3]) -> Ray {
        Ray {
            origin: V3::from(o),
            dir: V3::from(d).normalize(),
        }
    }

    #[test]
    fn each_shape_is_hit_at_its_surface() {
        let sphere = Primitive {
            shape: Shape::Sphere {
                center: V3::new(10.0, 0.0, 0.0),
                radius: 1.0,
            },
            material: Material::Steel,
        };
        assert!(
            (sphere
                .intersect(&ray([0., 0., 0.], [1., 0., 0.]), 100.0)
                .unwrap()
                .t
                - 9.0)
                .abs()
                < 1e-5
        );
        assert!(sphere
            .intersect(&ray([0., 0., 0.], [0., 1., 0.]), 100.0)
            .is_none());
        // From inside, the far side.
        assert!(
            (sphere
                .intersect(&ray([10., 0., 0.], [0., 0., 1.]), 100.0)
                .unwrap()
                .t
                - 1.0)
                .abs()
                < 1e-5
        );

        // A surveyed point's disc: at the point's own range from any side, a
        // ray off its edge (0.15 m off) by a few millimetres missing it.
        let disc = Primitive {
            shape: Shape::Disc {
                center: V3::new(10.0, 0.0, 0.0),
                radius: 0.15,
            },
            material: Material::Steel,
        };
        for (from, to) in [
            ([0., 0., 0.], [10., 0.1, 0.]),
            ([10., -5., 3.], [10., 0., 0.]),
        ] {
            let d = V3::from(to) - V3::from(from);
            let h = disc.intersect(&ray(from, d.into()), 100.0).unwrap();
            let at_centre = (V3::new(10.0, 0.0, 0.0) - V3::from(from)).dot(&d.normalize());
            assert!((h.t - at_centre).abs() < 1e-5, "{} vs {at_centre}", h.t);
        }
        assert!(disc
            .intersect(&ray([0., 0., 0.], [10., 0.152, 0.]), 100.0)
            .is_none());

        let pole = Primitive {
            shape: Shape::Capsule {
                a: V3::new(5.0, 0.0, 0.0),
                b: V3::new(5.0, 0.0, 10.0),
                radius: 0.5,
            },
            material: Material::Concrete,
        };
        let h = pole
            .intersect(&ray([0., 0., 5.], [1., 0., 0.]), 100.0)
            .unwrap();
        assert!((h.t - 4.5).abs() < 1e-4 && (h.normal.x + 1.0).abs() < 1e-4);
        // Top cap from above.
        assert!(
            (pole
                .intersect(&ray([5., 0., 20.], [0., 0., -1.]), 100.0)
                .unwrap()
                .t
                - 9.5)
                .abs()
                < 1e-4
        );
        assert!(pole
            .intersect(&ray([0., 0., 5.], [1., 0., 0.]), 4.0)
            .is_none());

        let car = Primitive {
            shape: Shape::Box {
                center: V3::new(0.0, 10.0, 1.0),
                half: V3::new(2.0, 1.0, 1.0),
                yaw: core::f32::consts::FRAC_PI_2,
            },
            material: Material::Vehicle,
        };
        // Rotated by 90 deg, its 2 m half-length now lies along y.
        let h = car
            .intersect(&ray([0., 0., 1.], [0., 1., 0.]), 100.0)
            .unwrap();
        assert!(
            (h.t - 8.0).abs() < 1e-4 && (h.normal.y + 1.0).abs() < 1e-4,
            "{h:?}"
        );
        let b = car.bounds();
        assert!((b.max.y - 12.0).abs() < 1e-4 && (b.max.x - 1.0).abs() < 1e-4);
    }

    #[test]
    fn segment_distance() {
        let d = distance_to_segment(
            &V3::new(1.0, 1.0, 0.0),
            &V3::zeros(),
            &V3::new(2.0, 0.0, 0.0),
        );
        assert!((d - 1.0).abs() < 1e-6);
    }
}
