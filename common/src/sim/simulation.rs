//! A whole simulated flight, precomputed where it is sequential (sensor error
//! processes) and computed on demand where it is heavy (scans), all from one seed.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use super::beams::BeamTable;
use super::flight_controller::FcuSample;
use super::geometry::V3;
use super::gnss::GpsError;
use super::lidar::Lidar;
use super::scenario::{data_dir, Scenario, ScenarioError};
use super::scene::{Scene, SceneBuilder};
use super::tower_model::TowerModel;
use super::trajectory::{FlightState, Trajectory, TrajectorySpec, V3d, SAMPLE_HZ};
use crate::msg::PointXYZI;
use crate::perception::model::{read_model_source, ModelSource};

/// A tower as the map knows it (what the ICP stage is given).
#[derive(Debug, Clone, PartialEq)]
pub struct MappedTower {
    pub id: u32,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub yaw: f64,
    pub model: String,
    pub symmetry: u32,
}

pub struct Simulation {
    pub scenario: Scenario,
    pub scene: Scene,
    pub lidar: Lidar,
    pub trajectory: Trajectory,
    pub towers: Vec<MappedTower>,
    pub models: Vec<(String, TowerModel)>,
    sensor_on_body: Isometry3<f32>,
    /// 100 Hz.
    fcu: Vec<FcuSample>,
    /// At the GPS rate.
    gps: Vec<GpsError>,
    duration_s: f64,
    /// Why the scenario's default was flown instead of it, if it was.
    pub default_reason: Option<String>,
}

fn to_f32(p: &V3d) -> V3 {
    V3::new(p.x as f32, p.y as f32, p.z as f32)
}

impl Simulation {
    /// The scenario `path`, or the default it names when its data are missing
    /// (`scenario::without_data`; the reason in `default_reason`).
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let (path, why) = super::scenario::without_data(path);
        let (scenario, _) = Scenario::load(&path)?;
        let mut sim = Self::new(
            scenario,
            path.parent().unwrap_or(Path::new(".")),
            &path.display().to_string(),
        )?;
        sim.default_reason = why;
        Ok(sim)
    }

    pub fn new(scenario: Scenario, base: &Path, file: &str) -> Result<Self, ScenarioError> {
        let semantic = |message: String| ScenarioError::semantic(file, message);
        let mut models = Vec::new();
        for (name, spec) in &scenario.models {
            let path = super::scenario::resolve_path(spec.file.get_ref(), base);
            let lines = spec
                .lines
                .as_ref()
                .map(|l| super::scenario::resolve_path(l.get_ref(), base));
            let points = read_model_source(&ModelSource {
                path: &path,
                crop: spec.crop_min.zip(spec.crop_max),
                origin: spec.origin,
                at_base: spec.base_centre,
                half: spec.render,
                lines: lines.as_deref(),
            })
            .map_err(|e| semantic(format!("models.{name}: {e}")))?;
            models.push((
                name.clone(),
                TowerModel {
                    name: name.clone(),
                    points: points.tower.into_iter().map(V3::from).collect(),
                    lines: points.lines.into_iter().map(V3::from).collect(),
                    line_radius_m: spec.line_radius_m,
                    disc_radius_m: spec.disc_radius_m,
                    attach: spec.attach.iter().map(|a| V3::from(*a)).collect(),
                    symmetry: spec.symmetry,
                },
            ));
        }
        let model = |name: &str| {
            models
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, m)| m)
                .expect("validated")
        };
        let place = |t: &super::scenario::TowerSpec| {
            Isometry3::from_parts(
                Translation3::new(t.x as f32, t.y as f32, t.z as f32),
                UnitQuaternion::from_euler_angles(0.0, 0.0, t.yaw_deg.to_radians() as f32),
            )
        };
        let mut builder = SceneBuilder::default().ground(scenario.ground);
        for t in &scenario.towers {
            builder = builder.tower(model(t.model.get_ref()), &place(t));
        }
        for c in &scenario.conductors {
            let a = scenario
                .towers
                .iter()
                .find(|t| t.id == *c.from.get_ref())
                .expect("validated");
            let b = scenario
                .towers
                .iter()
                .find(|t| t.id == *c.to.get_ref())
                .expect("validated");
            let (ma, mb) = (model(a.model.get_ref()), model(b.model.get_ref()));
            for (pa, pb) in ma.attach.iter().zip(&mb.attach) {
                let wa = (place(a) * nalgebra::Point3::from(*pa)).coords;
                // Hang to the attachment point on the same side of the line.
                let wb = mb
                    .attach
                    .iter()
                    .map(|q| (place(b) * nalgebra::Point3::from(*q)).coords)
                    .min_by(|x, y| (x - wa).xy().norm().total_cmp(&(y - wa).xy().norm()))
                    .unwrap_or((place(b) * nalgebra::Point3::from(*pb)).coords);
                builder = builder.conductor(wa, wb, c.sag_m, c.radius_m);
            }
        }
        let ground = scenario.ground;
        for d in &scenario.distractors {
            builder = builder.distractor(d, |x, y| ground.height(x, y));
        }
        let scene = builder.build();

        let trajectory = trajectory_of(&scenario, base, file)?;
        let duration_s = flight_length(scenario.duration_s, &trajectory);

        let beams = BeamTable::os0_128(&data_dir()).map_err(|e| semantic(e.to_string()))?;
        let lidar = Lidar::new(scenario.lidar.clone(), beams);

        let n100 = (duration_s * SAMPLE_HZ).floor() as usize + 1;
        let truth: Vec<FlightState> = (0..n100)
            .map(|i| trajectory.state(i as f64 / SAMPLE_HZ))
            .collect();
        let n_gps = (duration_s * scenario.gps.rate_hz).floor() as usize + 1;
        let gps = scenario.gps.errors(scenario.seed, n_gps, |k| {
            let s = trajectory.state(k as f64 / scenario.gps.rate_hz);
            scene.emi_distance(&to_f32(&s.position)) as f64
        });
        let gps_rate = scenario.gps.rate_hz;
        let gps_at = |t: f64| gps[((t * gps_rate).floor() as usize).min(gps.len() - 1)].error;
        let compass_err = |k: usize| {
            let s = &truth[k];
            let c = scene
                .nearest_conductor(&to_f32(&s.position))
                .map(|(d, dir)| (d as f64, dir as f64));
            scenario.compass.disturbance(s, c)
        };
        let fcu = scenario.fcu.samples(
            scenario.seed,
            &scenario.compass,
            &truth,
            gps_at,
            compass_err,
        );

        let towers = scenario
            .towers
            .iter()
            .map(|t| MappedTower {
                id: t.id,
                x: t.x,
                y: t.y,
                z: t.z,
                yaw: t.yaw_deg.to_radians(),
                model: t.model.get_ref().clone(),
                symmetry: model(t.model.get_ref()).symmetry,
            })
            .collect();
        let sensor_on_body = Isometry3::translation(0.0, 0.0, scenario.mount.z_m);
        Ok(Self {
            scenario,
            scene,
            lidar,
            trajectory,
            towers,
            models,
            sensor_on_body,
            fcu,
            gps,
            duration_s,
            default_reason: None,
        })
    }

    pub fn duration_s(&self) -> f64 {
        self.duration_s
    }

    pub fn scans(&self) -> u64 {
        (self.duration_s * self.scenario.lidar.rate_hz).floor() as u64
    }

    /// Start time of scan k, s.
    pub fn scan_time(&self, k: u64) -> f64 {
        k as f64 * self.scenario.lidar.sweep_s()
    }

    pub fn truth(&self, t: f64) -> FlightState {
        self.trajectory.state(t.min(self.duration_s))
    }

    /// 100 Hz flight-controller sample i.
    pub fn fcu(&self, i: usize) -> Option<&FcuSample> {
        self.fcu.get(i)
    }

    pub fn fcu_samples(&self) -> usize {
        self.fcu.len()
    }

    /// GPS fix j: the measured position (with any scheduled jump) and the
    /// receiver's claimed sigma; `None` past the flight or during a GPS outage.
    pub fn gps(&self, j: usize) -> Option<(V3d, &GpsError)> {
        let e = self.gps.get(j)?;
        let t = j as f64 / self.scenario.gps.rate_hz;
        if self.faults().gps_silent(t) {
            return None;
        }
        Some((
            self.truth(t).position + e.error + self.faults().gps_offset(t),
            e,
        ))
    }

    /// Flight-controller sample i as it reports it (with any scheduled compass jump).
    pub fn fcu_reported(&self, i: usize) -> Option<FcuSample> {
        let mut f = *self.fcu.get(i)?;
        let offset = self
            .faults()
            .compass_offset(i as f64 / self.scenario.fcu.rate_hz);
        if offset != 0.0 {
            f.heading = crate::angle::wrap(f.heading + offset);
            f.compass = crate::angle::wrap(f.compass + offset);
        }
        Some(f)
    }

    /// Whether the LiDAR delivers scan k (not during a scheduled outage).
    pub fn scan_delivered(&self, k: u64) -> bool {
        !self.faults().lidar_silent(self.scan_time(k))
    }

    pub fn faults(&self) -> super::faults::Faults<'_> {
        super::faults::Faults(&self.scenario.faults)
    }

    pub fn gps_fixes(&self) -> usize {
        self.gps.len()
    }

    /// The true world pose of the sensor at time t.
    pub fn sensor_pose(&self, t: f64) -> Isometry3<f32> {
        let s = self.truth(t);
        body_pose(&s.position, s.roll, s.pitch, s.yaw) * self.sensor_on_body
    }

    /// The sensor pose as the flight controller reports it at time t (its GPS-biased
    /// position and compass heading).
    pub fn reported_sensor_pose(&self, t: f64) -> Isometry3<f32> {
        let i = ((t * SAMPLE_HZ).round() as usize).min(self.fcu.len().saturating_sub(1));
        let f = &self.fcu[i];
        body_pose(&f.position, f.roll, f.pitch, f.heading) * self.sensor_on_body
    }

    /// Scan k into `out` (organised, `lidar.points_per_scan()` points).
    pub fn scan_into(&self, k: u64, out: &mut [PointXYZI]) {
        let t0 = self.scan_time(k);
        let w = self.lidar.width();
        let sweep = self.scenario.lidar.sweep_s();
        let poses: Vec<Isometry3<f32>> = (0..w)
            .map(|c| self.sensor_pose(t0 + sweep * c as f64 / w as f64))
            .collect();
        self.lidar
            .scan_into(&self.scene, &poses, self.scenario.seed, k, out);
    }
}

pub fn body_pose(p: &V3d, roll: f64, pitch: f64, yaw: f64) -> Isometry3<f32> {
    Isometry3::from_parts(
        Translation3::new(p.x as f32, p.y as f32, p.z as f32),
        UnitQuaternion::from_euler_angles(roll as f32, pitch as f32, yaw as f32),
    )
}

/// The flight path a scenario describes (`base`: the scenario file's folder).
pub fn trajectory_of(
    scenario: &Scenario,
    base: &Path,
    file: &str,
) -> Result<Trajectory, ScenarioError> {
    let semantic = |message: String| ScenarioError::semantic(file, message);
    let tower_xyz = |id: u32| {
        scenario
            .towers
            .iter()
            .find(|t| t.id == id)
            .map(|t| V3d::new(t.x, t.y, t.z))
    };
    let trajectory = match &scenario.trajectory {
        TrajectorySpec::Orbit {
            tower,
            speed_mps,
            legs,
            transition_s,
            yaw_swing_deg,
            yaw_swing_period_s,
            yaw_rate_max_dps,
        } => {
            let center = tower_xyz(*tower)
                .ok_or_else(|| semantic(format!("trajectory.tower: no tower with id {tower}")))?;
            if legs.is_empty()
                || legs
                    .iter()
                    .any(|l| !(l.radius_m > 0.0 && l.duration_s > 0.0))
            {
                return Err(semantic(
                    "trajectory.legs: need at least one leg with radius_m > 0 and duration_s > 0"
                        .into(),
                ));
            }
            Trajectory::orbit(
                center,
                *speed_mps,
                legs,
                *transition_s,
                *yaw_swing_deg,
                *yaw_swing_period_s,
                *yaw_rate_max_dps,
            )
        }
        TrajectorySpec::Corridor {
            offset_m,
            height_m,
            speed_mps,
            overshoot_m,
        } => {
            let line: Vec<V3d> = scenario
                .towers
                .iter()
                .map(|t| V3d::new(t.x, t.y, t.z))
                .collect();
            if line.len() < 2 || speed_mps.is_nan() || *speed_mps <= 0.0 {
                return Err(semantic(
                    "trajectory: a corridor needs two towers and speed_mps > 0".into(),
                ));
            }
            Trajectory::corridor(&line, *offset_m, *height_m, *speed_mps, *overshoot_m)
        }
        TrajectorySpec::Recorded {
            file: f,
            x,
            y,
            z,
            yaw_deg,
            max_duration_s,
        } => {
            let path = match f.strip_prefix("${PYLONLOC_DATA}/") {
                Some(rest) => data_dir().join(rest),
                None => base.join(f),
            };
            Trajectory::recorded(
                &path,
                V3d::new(*x, *y, *z),
                yaw_deg.to_radians(),
                *max_duration_s,
            )
            .map_err(semantic)?
        }
    };
    Ok(trajectory)
}

/// How long a scenario's flight lasts, s: its `duration_s`, or its path's length.
pub fn flight_duration_s(
    scenario: &Scenario,
    base: &Path,
    file: &str,
) -> Result<f64, ScenarioError> {
    Ok(flight_length(
        scenario.duration_s,
        &trajectory_of(scenario, base, file)?,
    ))
}

/// `duration_s` (0: the whole path) within the path's own length.
fn flight_length(duration_s: f64, trajectory: &Trajectory) -> f64 {
    if duration_s > 0.0 {
        duration_s.min(trajectory.duration_s())
    } else {
        trajectory.duration_s()
    }
}
