//! pylonloc's messages as Foxglove's own schemas (`foxglove.PointCloud`,
//! `SceneUpdate`, `FrameTransforms`, `PoseInFrame`, `PosesInFrame`, `LocationFix`,
//! `Log`), so Foxglove and Lichtblick draw them without a plugin.
//!
//! Frames: the world (`world_frame`, the fused estimate's frame) is the root; the
//! body (the estimate's child frame) hangs from it at the fused pose; the sensor
//! hangs from the body at its mount, tilted as the scan's header says; the
//! untilted sensor frame (filtered cloud, clusters, candidates) is the sensor with
//! roll and pitch taken out.

use std::collections::VecDeque;

use foxglove::messages::{
    log, packed_element_field::NumericType, Color, CubePrimitive, Duration, FrameTransform,
    FrameTransforms, LocationFix, Log, PackedElementField, PointCloud, Pose, PoseInFrame,
    PosesInFrame, Quaternion, SceneEntity, SceneUpdate, TextPrimitive, Timestamp, Vector3,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use crate::geo::LocalFrame;
use crate::msg::{
    Candidates, Estimate, GroundTruth, PointXYZI, Pose as HeaderPose, TowerFix, Verdict,
};
use crate::perception::tower_map::{MapTower, TowerMap};

pub const GREEN: Color = rgba(0.2, 0.85, 0.3, 1.0);
pub const RED: Color = rgba(0.9, 0.25, 0.2, 1.0);
pub const GREY: Color = rgba(0.75, 0.75, 0.75, 1.0);
pub const BLUE: Color = rgba(0.25, 0.5, 0.95, 1.0);
pub const ORANGE: Color = rgba(0.95, 0.6, 0.1, 1.0);

pub const fn rgba(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

pub fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn pose_of(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation;
    Pose {
        position: Some(Vector3 {
            x: t.x,
            y: t.y,
            z: t.z,
        }),
        orientation: Some(Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }),
    }
}

fn isometry(xyz: [f64; 3], roll: f64, pitch: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// The fused pose (the estimate is x, y, z and heading: level).
pub fn body_isometry(e: &Estimate) -> Isometry3<f64> {
    isometry([e.x, e.y, e.z], 0.0, 0.0, e.heading)
}

/// `x, y, z, intensity` as float32, the layout of `PointXYZI` itself.
pub fn point_cloud(points: &[PointXYZI], stamp_ns: u64, frame_id: &str) -> PointCloud {
    let fields = ["x", "y", "z", "intensity"]
        .iter()
        .enumerate()
        .map(|(i, name)| PackedElementField {
            name: (*name).into(),
            offset: 4 * i as u32,
            r#type: NumericType::Float32 as i32,
        })
        .collect();
    let mut data = Vec::with_capacity(points.len() * 16);
    for p in points {
        for v in [p.x, p.y, p.z, p.intensity] {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
    PointCloud {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: frame_id.into(),
        pose: Some(pose_of(&Isometry3::identity())),
        point_stride: 16,
        fields,
        data: data.into(),
    }
}

pub fn verdict_colour(v: Verdict) -> Color {
    match v {
        Verdict::Accepted => GREEN,
        _ => RED,
    }
}

/// Every cluster of a scan as a box over its extent, green when accepted and red
/// with the reason when not; each replaces the last scan's (same ids, short life).
pub fn candidate_boxes(c: &Candidates, stamp_ns: u64, frame_id: &str) -> SceneUpdate {
    let entities = c
        .as_slice()
        .iter()
        .enumerate()
        .map(|(i, cand)| {
            let centre = [0, 1, 2].map(|k| f64::from(cand.min[k] + cand.max[k]) / 2.0);
            let size = [0, 1, 2].map(|k| f64::from(cand.max[k] - cand.min[k]).max(0.1));
            let colour = verdict_colour(cand.verdict);
            let at = pose_of(&isometry(centre, 0.0, 0.0, 0.0));
            let above = isometry(
                [centre[0], centre[1], f64::from(cand.max[2]) + 1.0],
                0.0,
                0.0,
                0.0,
            );
            SceneEntity {
                timestamp: Some(timestamp(stamp_ns)),
                frame_id: frame_id.into(),
                id: format!("candidate/{i}"),
                lifetime: Some(Duration::new(0, 500_000_000)),
                cubes: vec![CubePrimitive {
                    pose: Some(at),
                    size: Some(Vector3 {
                        x: size[0],
                        y: size[1],
                        z: size[2],
                    }),
                    color: Some(Color { a: 0.25, ..colour }),
                }],
                texts: vec![TextPrimitive {
                    pose: Some(pose_of(&above)),
                    billboard: true,
                    font_size: 14.0,
                    scale_invariant: true,
                    color: Some(colour),
                    text: format!("{} ({} pts)", cand.verdict.as_str(), cand.size),
                }],
                ..SceneEntity::default()
            }
        })
        .collect();
    SceneUpdate {
        deletions: Vec::new(),
        entities,
    }
}

/// A map tower's model points in the world.
fn model_in_world<'a>(map: &'a TowerMap, tower: &MapTower) -> impl Iterator<Item = [f64; 3]> + 'a {
    let at = isometry(tower.position, 0.0, 0.0, tower.yaw);
    map.models[tower.model].points.iter().map(move |p| {
        let q = at * nalgebra::Point3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
        [q.x, q.y, q.z]
    })
}

fn to_points(xyz: impl Iterator<Item = [f64; 3]>) -> Vec<PointXYZI> {
    xyz.map(|[x, y, z]| PointXYZI::new(x as f32, y as f32, z as f32, 1.0))
        .collect()
}

/// The map's towers, their models where they were surveyed, in the world.
pub fn map_towers(map: &TowerMap, world_frame: &str) -> (PointCloud, SceneUpdate) {
    let points = to_points(map.towers.iter().flat_map(|t| model_in_world(map, t)));
    let entities = map
        .towers
        .iter()
        .map(|t| {
            let model = &map.models[t.model];
            let top = [
                t.position[0],
                t.position[1],
                t.position[2] + f64::from(model.height_m) + 2.0,
            ];
            SceneEntity {
                frame_id: world_frame.into(),
                id: format!("tower/{}", t.id),
                texts: vec![TextPrimitive {
                    pose: Some(pose_of(&isometry(top, 0.0, 0.0, 0.0))),
                    billboard: true,
                    font_size: 16.0,
                    scale_invariant: true,
                    color: Some(GREY),
                    text: format!("tower {} ({})", t.id, model.name),
                }],
                ..SceneEntity::default()
            }
        })
        .collect();
    (
        point_cloud(&points, 0, world_frame),
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        },
    )
}

/// The fixed tower's model where the fix says it stands, in the untilted sensor
/// frame of the scan: drawn over the scan, it shows how well ICP aligned it.
pub fn aligned_model(
    map: &TowerMap,
    fix: &TowerFix,
    stamp_ns: u64,
    untilted_frame: &str,
) -> Option<PointCloud> {
    let tower = map.towers.iter().find(|t| t.id == fix.tower_id)?;
    let sensor = fix_isometry(fix).inverse();
    let points = to_points(model_in_world(map, tower).map(|w| {
        let q = sensor * nalgebra::Point3::new(w[0], w[1], w[2]);
        [q.x, q.y, q.z]
    }));
    Some(point_cloud(&points, stamp_ns, untilted_frame))
}

fn transform(stamp_ns: u64, parent: &str, child: &str, iso: &Isometry3<f64>) -> FrameTransform {
    let p = pose_of(iso);
    FrameTransform {
        timestamp: Some(timestamp(stamp_ns)),
        parent_frame_id: parent.into(),
        child_frame_id: child.into(),
        translation: p.position,
        rotation: p.orientation,
    }
}

/// world -> body at the fused pose.
pub fn body_transform(world: &str, e: &Estimate, stamp_ns: u64) -> FrameTransform {
    transform(
        stamp_ns,
        world,
        e.child_frame_id.as_str(),
        &body_isometry(e),
    )
}

/// body -> sensor and sensor -> untilted sensor at a scan: the sensor sits at
/// `offset_m` in the level body frame, tilted by the roll and pitch of the scan's
/// header pose. So the scan is drawn around the fused pose, and where it misses the
/// map's towers the estimate is off.
pub fn sensor_transforms(
    body_frame: &str,
    sensor_frame: &str,
    untilted_frame: &str,
    pose: &HeaderPose,
    offset_m: [f64; 3],
    stamp_ns: u64,
) -> FrameTransforms {
    let tilt = UnitQuaternion::from_euler_angles(pose.roll, pose.pitch, 0.0);
    FrameTransforms {
        transforms: vec![
            transform(
                stamp_ns,
                body_frame,
                sensor_frame,
                &Isometry3::from_parts(
                    Translation3::new(offset_m[0], offset_m[1], offset_m[2]),
                    tilt,
                ),
            ),
            transform(
                stamp_ns,
                sensor_frame,
                untilted_frame,
                &Isometry3::from_parts(Translation3::identity(), tilt.inverse()),
            ),
        ],
    }
}

pub fn pose_in_frame(iso: &Isometry3<f64>, stamp_ns: u64, frame_id: &str) -> PoseInFrame {
    PoseInFrame {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: frame_id.into(),
        pose: Some(pose_of(iso)),
    }
}

/// Where a fix says the sensor was (its untilted frame: level).
pub fn fix_isometry(fix: &TowerFix) -> Isometry3<f64> {
    isometry([fix.x, fix.y, fix.z], 0.0, 0.0, fix.yaw)
}

pub fn truth_isometry(t: &GroundTruth) -> Isometry3<f64> {
    isometry([t.x, t.y, t.z], t.roll, t.pitch, t.yaw)
}

/// The last poses of one trajectory, at most `max`, kept at least `spacing_m` apart
/// so a path covers minutes, not the last second at 100 Hz.
#[derive(Debug)]
pub struct Path {
    poses: VecDeque<Isometry3<f64>>,
    max: usize,
    spacing_m: f64,
}

impl Path {
    pub fn new(max: usize, spacing_m: f64) -> Self {
        Self {
            poses: VecDeque::with_capacity(max),
            max,
            spacing_m,
        }
    }

    /// Adds a pose; false when it was too close to the last to be kept.
    pub fn push(&mut self, iso: Isometry3<f64>) -> bool {
        if let Some(last) = self.poses.back() {
            if (last.translation.vector - iso.translation.vector).norm() < self.spacing_m {
                return false;
            }
        }
        if self.poses.len() == self.max {
            self.poses.pop_front();
        }
        self.poses.push_back(iso);
        true
    }

    pub fn message(&self, stamp_ns: u64, frame_id: &str) -> PosesInFrame {
        PosesInFrame {
            timestamp: Some(timestamp(stamp_ns)),
            frame_id: frame_id.into(),
            poses: self.poses.iter().map(pose_of).collect(),
        }
    }
}

/// The estimate as a geodetic fix, for map panels, when the world frame has a
/// geodetic origin.
pub fn location_fix(
    origin: &LocalFrame,
    e: &Estimate,
    stamp_ns: u64,
    frame_id: &str,
) -> LocationFix {
    let [lat, lon, alt] = origin.geodetic([e.x, e.y, e.z]);
    // ENU covariance, row-major 3x3, as NavSatFix has it.
    let cov = [0, 1, 2]
        .iter()
        .flat_map(|&r| [0, 1, 2].map(move |k| e.pose_cov(r, k)))
        .collect();
    LocationFix {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: frame_id.into(),
        latitude: lat,
        longitude: lon,
        altitude: alt,
        position_covariance: cov,
        // COVARIANCE_TYPE_KNOWN
        position_covariance_type: 3,
        heading: None,
        velocity: None,
        color: Some(GREEN),
        metadata: Vec::new(),
    }
}

pub fn log_entry(level: log::Level, name: &str, message: String, stamp_ns: u64) -> Log {
    Log {
        timestamp: Some(timestamp(stamp_ns)),
        level: level as i32,
        message,
        name: name.into(),
        file: String::new(),
        line: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::FrameId;

    fn estimate(x: f64, y: f64, heading: f64) -> Estimate {
        Estimate {
            child_frame_id: FrameId::new("uav1/fcu"),
            x,
            y,
            z: 10.0,
            heading,
            ..Estimate::default()
        }
    }

    #[test]
    fn a_cloud_keeps_every_point_in_its_own_layout() {
        let pts = [
            PointXYZI::new(1.0, -2.0, 3.5, 7.0),
            PointXYZI::new(0.0, 0.5, -1.0, 0.0),
        ];
        let m = point_cloud(&pts, 1_500_000_000, "uav1/os_sensor");
        assert_eq!(m.data.len(), 32);
        assert_eq!(m.timestamp, Some(Timestamp::new(1, 500_000_000)));
        let f = |i: usize| f32::from_le_bytes(m.data[i * 4..i * 4 + 4].try_into().unwrap());
        assert_eq!([f(4), f(5), f(6), f(7)], [0.0, 0.5, -1.0, 0.0]);
        assert_eq!(m.fields[2].name, "z");
        assert_eq!(m.fields[2].offset, 8);
    }

    fn isometry_of(t: &FrameTransform) -> Isometry3<f64> {
        let (tr, q) = (t.translation.unwrap(), t.rotation.unwrap());
        Isometry3::from_parts(
            Translation3::new(tr.x, tr.y, tr.z),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q.w, q.x, q.y, q.z)),
        )
    }

    #[test]
    fn the_sensor_is_tilted_on_the_body_and_the_untilted_frame_is_level() {
        let pose = HeaderPose {
            x: 3.2,
            y: -4.1,
            z: 9.5,
            roll: 0.05,
            pitch: -0.1,
            yaw: 0.75,
        };
        let tf = sensor_transforms("uav1/fcu", "s", "s_untilted", &pose, [0.0, 0.0, -0.1], 0);
        let body_to_sensor = isometry_of(&tf.transforms[0]);
        let (roll, pitch, yaw) = body_to_sensor.rotation.euler_angles();
        assert!((roll - 0.05).abs() < 1e-12 && (pitch + 0.1).abs() < 1e-12 && yaw.abs() < 1e-12);
        // What the filter untilted is level in the body frame, at the mount.
        let body_to_untilted = body_to_sensor * isometry_of(&tf.transforms[1]);
        assert!(body_to_untilted.rotation.angle() < 1e-12);
        assert!((body_to_untilted.translation.vector.z + 0.1).abs() < 1e-12);
        assert_eq!(tf.transforms[1].child_frame_id, "s_untilted");
    }

    #[test]
    fn a_path_thins_by_distance_and_keeps_the_newest() {
        let mut path = Path::new(3, 1.0);
        let at = |x: f64| Isometry3::translation(x, 0.0, 0.0);
        assert!(path.push(at(0.0)));
        assert!(!path.push(at(0.5)), "closer than the spacing");
        for x in [1.0, 2.0, 3.0] {
            assert!(path.push(at(x)));
        }
        let m = path.message(0, "world");
        let xs: Vec<f64> = m.poses.iter().map(|p| p.position.unwrap().x).collect();
        assert_eq!(xs, [1.0, 2.0, 3.0]);
    }

    #[test]
    fn the_location_fix_is_the_estimate_on_the_globe() {
        let origin = LocalFrame::new(49.2, 16.6, 250.0);
        let mut e = estimate(100.0, 200.0, 0.0);
        e.set_covariances([4.0, 0.0, 0.0, 9.0], 0.0, 0.0, [0.0; 4]);
        let m = location_fix(&origin, &e, 0, "uav1/pylonloc_origin");
        let back = origin.enu(m.latitude, m.longitude, m.altitude);
        assert!(
            (back[0] - 100.0).abs() < 1e-3
                && (back[1] - 200.0).abs() < 1e-3
                && (back[2] - 10.0).abs() < 1e-3
        );
        assert_eq!(m.position_covariance[0], 4.0);
        assert_eq!(m.position_covariance[4], 9.0);
    }

    #[test]
    fn boxes_are_coloured_by_verdict_and_say_why() {
        let mut c = Candidates::default();
        for verdict in [Verdict::Accepted, Verdict::TooWide] {
            c.push(crate::msg::Candidate {
                verdict,
                size: 120,
                min: [0.0, 0.0, 0.0],
                max: [2.0, 4.0, 30.0],
                ..Default::default()
            });
        }
        let u = candidate_boxes(&c, 0, "s_untilted");
        assert_eq!(u.entities.len(), 2);
        assert_eq!(u.entities[0].cubes[0].color.unwrap().g, GREEN.g);
        assert_eq!(u.entities[1].cubes[0].color.unwrap().r, RED.r);
        assert!(u.entities[1].texts[0]
            .text
            .starts_with(Verdict::TooWide.as_str()));
        let size = u.entities[0].cubes[0].size.unwrap();
        assert_eq!((size.x, size.y, size.z), (2.0, 4.0, 30.0));
    }
}
