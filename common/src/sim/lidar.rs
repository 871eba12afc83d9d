//! The LiDAR sensor model: one scan is W columns x 128 beams, each a ray cast from
//! the sensor's pose at that column's time (the UAV moves during the 100 ms sweep),
//! with range noise, dropouts, range limits per material and returns from the UAV's
//! own arms and propellers. Output is organised like ouster-ros (row = beam, missing
//! returns NaN) in the sensor frame `os_sensor`.

use nalgebra::{Isometry3, Point3};
use rayon::prelude::*;

use super::beams::BeamTable;
use super::geometry::{Material, Primitive, Ray, Shape, V3};
use super::noise::{normal_at, uniform_at};
use super::scene::Scene;
use crate::invalid::{self, Invalid, Rule};
use crate::msg::PointXYZI;

/// Sensor settings; defaults are an OS0-128 in 2048x10 mode.
#[derive(Debug, Clone, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct LidarConfig {
    /// 512, 1024 or 2048.
    pub columns: usize,
    pub rate_hz: f64,
    pub min_range_m: f32,
    pub max_range_m: f32,
    /// Range noise (1 sigma) near and at maximum range, m.
    pub noise_near_m: f32,
    pub noise_far_m: f32,
    /// Probability that a return is lost, before the range-dependent part.
    pub dropout: f32,
    /// Returns from the UAV's own arms and propellers.
    pub self_hits: bool,
}

impl Default for LidarConfig {
    fn default() -> Self {
        Self {
            columns: 2048,
            rate_hz: 10.0,
            min_range_m: 0.3,
            max_range_m: 50.0,
            noise_near_m: 0.01,
            noise_far_m: 0.03,
            dropout: 0.01,
            self_hits: true,
        }
    }
}

impl LidarConfig {
    pub fn validate(&self) -> Result<(), Invalid> {
        if ![512, 1024, 2048].contains(&self.columns) {
            return Err(Invalid::other(
                "columns",
                self.columns,
                "must be 512, 1024 or 2048",
            ));
        }
        if !(self.rate_hz > 0.0 && self.rate_hz <= 20.0) {
            let rule = Rule::Within("(0, 20]".into());
            return Err(Invalid::new("rate_hz", self.rate_hz, rule));
        }
        invalid::non_negative("min_range_m", self.min_range_m)?;
        if self.max_range_m.is_nan() || self.max_range_m <= self.min_range_m {
            let why = format!("must be above min_range_m ({})", self.min_range_m);
            return Err(Invalid::other("max_range_m", self.max_range_m, why));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            let rule = Rule::Within("[0, 1)".into());
            return Err(Invalid::new("dropout", self.dropout, rule));
        }
        Ok(())
    }

    pub fn sweep_s(&self) -> f64 {
        1.0 / self.rate_hz
    }
}

/// A ready sensor: beam directions and the self-hit mask precomputed once.
pub struct Lidar {
    pub config: LidarConfig,
    pub beams: BeamTable,
    /// Per beam: unit direction in the lidar frame at encoder angle 0, as (cos el, sin el, azimuth offset rad).
    beam_dirs: Vec<(f32, f32, f32)>,
    /// Per column: (cos, sin) of the encoder angle.
    encoder: Vec<(f32, f32)>,
    /// Per beam: (cos, sin) of the azimuth offset.
    azimuth: Vec<(f32, f32)>,
    /// Per (beam, column): distance at which the ray hits the UAV itself, NaN if it does not.
    self_hit: Vec<f32>,
}

impl Lidar {
    pub fn new(config: LidarConfig, beams: BeamTable) -> Self {
        let beam_dirs: Vec<(f32, f32, f32)> = beams
            .altitudes_deg
            .iter()
            .zip(&beams.azimuths_deg)
            .map(|(&alt, &az)| {
                let (s, c) = alt.to_radians().sin_cos();
                (c, s, -az.to_radians())
            })
            .collect();
        let w = config.columns;
        let encoder = (0..w)
            .map(|col| {
                let (s, c) = (core::f32::consts::TAU * (1.0 - col as f32 / w as f32)).sin_cos();
                (c, s)
            })
            .collect();
        let azimuth = beam_dirs
            .iter()
            .map(|&(_, _, az): &(f32, f32, f32)| (az.cos(), az.sin()))
            .collect();
        let mut lidar = Self {
            config,
            beams,
            beam_dirs,
            encoder,
            azimuth,
            self_hit: Vec::new(),
        };
        lidar.self_hit = lidar.self_hit_mask();
        lidar
    }

    pub fn width(&self) -> usize {
        self.config.columns
    }

    pub fn points_per_scan(&self) -> usize {
        self.config.columns * self.beams.beams()
    }

    /// Origin and direction of beam `ring` at column `col`, in the sensor frame.
    pub fn ray_in_sensor(&self, ring: usize, col: usize) -> (V3, V3) {
        let (cos_el, sin_el, _) = self.beam_dirs[ring];
        let (ce, se) = self.encoder[col];
        let (ca, sa) = self.azimuth[ring];
        // cos/sin of (encoder + azimuth offset) by the angle-sum identities.
        let (c, s) = (ce * ca - se * sa, se * ca + ce * sa);
        let dir_l = V3::new(c * cos_el, s * cos_el, sin_el);
        let origin_l = V3::new(ce, se, 0.0) * self.beams.beam_origin_m;
        let t = &self.beams.lidar_to_sensor;
        ((t * Point3::from(origin_l)).coords, t.rotation * dir_l)
    }

    /// Casts one scan. `world_from_sensor[col]` is the true sensor pose when column
    /// `col` fires; `key` makes the noise of this scan distinct and reproducible.
    pub fn scan_into(
        &self,
        scene: &Scene,
        world_from_sensor: &[Isometry3<f32>],
        seed: u64,
        key: u64,
        out: &mut [PointXYZI],
    ) {
        let w = self.config.columns;
        assert_eq!(world_from_sensor.len(), w, "one pose per column");
        assert_eq!(out.len(), self.points_per_scan(), "organised output");
        out.par_chunks_mut(w).enumerate().for_each(|(ring, row)| {
            for (col, point) in row.iter_mut().enumerate() {
                *point = self.cast(scene, &world_from_sensor[col], ring, col, seed, key);
            }
        });
    }

    fn cast(
        &self,
        scene: &Scene,
        pose: &Isometry3<f32>,
        ring: usize,
        col: usize,
        seed: u64,
        key: u64,
    ) -> PointXYZI {
        let cfg = &self.config;
        let missing = PointXYZI::new(f32::NAN, f32::NAN, f32::NAN, 0.0);
        let id = (ring * cfg.columns + col) as u64;
        let (origin_s, dir_s) = self.ray_in_sensor(ring, col);
        let self_t = self.self_hit[id as usize];
        let (t, material, cos_incidence) =
            if self_t.is_finite() && uniform_at(seed, key, id, 7) < 0.6 {
                (self_t, Material::Uav, 1.0)
            } else {
                let ray = Ray {
                    origin: (pose * Point3::from(origin_s)).coords,
                    dir: pose.rotation * dir_s,
                };
                match scene.intersect(&ray, cfg.max_range_m) {
                    Some(hit) => (hit.t, hit.material, hit.normal.dot(&ray.dir).abs()),
                    None => return missing,
                }
            };
        // Thin dark steel and far targets return less often.
        let max_range = material.max_range(cfg.max_range_m);
        let p_drop = cfg.dropout + 0.5 * (t / max_range).powi(4);
        if t > max_range || uniform_at(seed, key, id, 1) < p_drop as f64 {
            return missing;
        }
        let sigma = cfg.noise_near_m
            + (cfg.noise_far_m - cfg.noise_near_m) * (t / cfg.max_range_m).min(1.0);
        let range = t + sigma * normal_at(seed, key, id, 2) as f32;
        if range < cfg.min_range_m {
            return missing;
        }
        let p = origin_s + dir_s * range;
        let intensity = 255.0 * material.reflectivity() * (0.3 + 0.7 * cos_incidence);
        PointXYZI::new(p.x, p.y, p.z, intensity)
    }

    /// The UAV body seen from its sensor: four arms and propellers below it. Fixed in
    /// the sensor frame, so computed once.
    fn self_hit_mask(&self) -> Vec<f32> {
        let w = self.config.columns;
        let mut mask = vec![f32::NAN; w * self.beams.beams()];
        if !self.config.self_hits {
            return mask;
        }
        let mut parts = Vec::new();
        for k in 0..4 {
            let a = core::f32::consts::FRAC_PI_4 + k as f32 * core::f32::consts::FRAC_PI_2;
            let (s, c) = a.sin_cos();
            let (inner, outer) = (
                V3::new(0.08 * c, 0.08 * s, -0.09),
                V3::new(0.42 * c, 0.42 * s, -0.09),
            );
            parts.push(Primitive {
                shape: Shape::Capsule {
                    a: inner,
                    b: outer,
                    radius: 0.02,
                },
                material: Material::Uav,
            });
            // The propeller disc, thin and wide.
            parts.push(Primitive {
                shape: Shape::Box {
                    center: outer + V3::new(0.0, 0.0, 0.04),
                    half: V3::new(0.12, 0.12, 0.005),
                    yaw: a,
                },
                material: Material::Uav,
            });
        }
        for ring in 0..self.beams.beams() {
            for col in 0..w {
                let (origin, dir) = self.ray_in_sensor(ring, col);
                let ray = Ray { origin, dir };
                let t = parts
                    .iter()
                    .filter_map(|p| p.intersect(&ray, 1.0))
                    .map(|h| h.t)
                    .fold(f32::INFINITY, f32::min);
                if t.is_finite() {
                    mask[ring * w + col] = t;
                }
            }
        }
        mask
    }
}
