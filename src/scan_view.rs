//! A picture of one scan for a person: top view (x-y) and side view (x-z) in the
//! world frame, points coloured by height, towers of the map marked.

use std::path::Path;

use nalgebra::{Isometry3, Point3};
use pylonloc_common::msg::PointXYZI;
use pylonloc_common::sim::simulation::MappedTower;

const W: usize = 900;
const H: usize = 600;

pub fn write_png(
    path: &Path,
    points: &[PointXYZI],
    world_from_sensor: &Isometry3<f32>,
    towers: &[MappedTower],
) -> Result<(), String> {
    let world: Vec<Point3<f32>> = points
        .iter()
        .filter(|p| p.is_finite())
        .map(|p| world_from_sensor * Point3::new(p.x, p.y, p.z))
        .collect();
    let sensor = world_from_sensor.translation.vector;
    // Centre on the sensor, 90 m across.
    let (cx, cy, span) = (sensor.x, sensor.y, 90.0f32);
    let scale = (W / 2) as f32 / span;
    let mut img = vec![[18u8, 18, 24]; W * H];
    let mut plot = |x: f32, y: f32, panel: usize, rgb: [u8; 3], r: i32| {
        let px = (panel * W / 2) as f32 + (x - cx + span / 2.0) * scale;
        let py = H as f32 - 1.0 - y * scale;
        for dx in -r..=r {
            for dy in -r..=r {
                let (u, v) = (px as i32 + dx, py as i32 + dy);
                let lo = (panel * W / 2) as i32;
                if u >= lo && u < lo + (W / 2) as i32 && v >= 0 && v < H as i32 {
                    img[v as usize * W + u as usize] = rgb;
                }
            }
        }
    };
    let ramp = |z: f32| {
        let s = (z / 25.0).clamp(0.0, 1.0);
        [
            (60.0 + 195.0 * s) as u8,
            (200.0 - 120.0 * (s - 0.5).abs() * 2.0) as u8,
            (255.0 * (1.0 - s)) as u8,
        ]
    };
    for p in &world {
        // Top view: y shifted so the sensor is mid-height of the panel.
        plot(p.x, p.y - cy + H as f32 / scale / 2.0, 0, ramp(p.z), 0);
        plot(p.x, p.z + 5.0, 1, ramp(p.z), 0);
    }
    for t in towers {
        plot(
            t.x as f32,
            t.y as f32 - cy + H as f32 / scale / 2.0,
            0,
            [255, 60, 60],
            3,
        );
        plot(t.x as f32, t.z as f32 + 5.0, 1, [255, 60, 60], 3);
    }
    plot(
        sensor.x,
        sensor.y - cy + H as f32 / scale / 2.0,
        0,
        [255, 255, 255],
        4,
    );
    plot(sensor.x, sensor.z + 5.0, 1, [255, 255, 255], 4);

    let data: Vec<u8> = img.iter().flatten().copied().collect();
    pylonloc_common::io::image::write_rgb_png(path, W as u32, H as u32, &data)
        .map_err(|e| e.to_string())
}
