//! The viz stage's Foxglove WebSocket server (the Foxglove SDK's own server, on its
//! own threads) and its channels: the stage hands each message here and goes on.
//!
//! A slow or absent viewer never holds the pipeline: a channel nobody subscribes
//! to is not even encoded, and the SDK keeps a bounded queue per client that drops
//! its oldest message when full. What the stage leaves out on purpose (scans over
//! the cloud rate, poses between path points) is counted here.

use std::sync::Arc;
use std::time::Duration;

use foxglove::messages::{
    log::Level, FrameTransforms, LocationFix, Log, PointCloud, PoseInFrame, PosesInFrame,
    SceneUpdate,
};
use foxglove::{Channel, Context, RawChannel, WebSocketServer, WebSocketServerHandle};

use crate::clock::realtime_ns;
use crate::control::{self, Request, Response, StatusReport};
use crate::domain::Domain;
use crate::geo::LocalFrame;
use crate::invalid::{self, Invalid, Rule};
use crate::msg::{Candidates, Estimate, GroundTruth, Header, PointXYZI, TowerFix};
use crate::perception::tower_map::TowerMap;
use crate::thin::{ThinParams, Thinner};
use crate::viz::scene::{self, Path};
use crate::viz::status::{self, StatusWatch};
use crate::viz::view::View;

/// The viz stage's parameters (launch.toml).
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VizParams {
    /// Address and port of the WebSocket server (0.0.0.0 on the UAV, so the ground
    /// station reaches it).
    pub bind: String,
    pub port: u16,
    /// The fused estimate's frame: the root of the transforms.
    pub world_frame: String,
    /// The scan as shown: a voxel grid at a low rate.
    pub cloud: ThinParams,
    /// Where the sensor sits in the level body frame, m.
    pub sensor_offset_m: [f64; 3],
    /// Paths, poses and the page's state per second of the flight at most.
    pub view_hz: f64,
    /// Poses kept per path, and their spacing.
    pub path_poses: usize,
    pub path_spacing_m: f64,
    /// Geodetic origin of the world frame (lat, lon deg, height m): the estimate
    /// is also sent as a `LocationFix` for map panels.
    pub origin: Option<[f64; 3]>,
    /// Messages queued per viewer before the oldest is dropped.
    pub backlog: usize,
}

impl Default for VizParams {
    fn default() -> Self {
        Self {
            bind: "127.0.0.1".into(),
            port: 8765,
            world_frame: "uav1/pylonloc_origin".into(),
            cloud: ThinParams {
                leaf_m: 0.4,
                max_hz: 2.0,
                max_points: 40_000,
            },
            sensor_offset_m: [0.0; 3],
            view_hz: 10.0,
            path_poses: 3000,
            path_spacing_m: 0.25,
            origin: None,
            backlog: 256,
        }
    }
}

impl VizParams {
    pub fn validate(&self) -> Result<(), Invalid> {
        self.cloud.validate().map_err(|e| e.under("cloud"))?;
        if !(self.view_hz > 0.0 && self.view_hz <= 100.0) {
            return Err(Invalid::new(
                "view_hz",
                self.view_hz,
                Rule::Within("(0, 100]".into()),
            ));
        }
        invalid::at_least("path_poses", self.path_poses, 1)?;
        if !(self.path_spacing_m.is_finite() && self.path_spacing_m >= 0.0) {
            return Err(Invalid::new(
                "path_spacing_m",
                self.path_spacing_m,
                Rule::NonNegative,
            ));
        }
        invalid::at_least("backlog", self.backlog, 1)?;
        if let Some(origin) = self.origin {
            crate::geo::LocalFrame::from_param("origin", origin)?;
        }
        if !self.sensor_offset_m.iter().all(|v| v.is_finite()) {
            return Err(Invalid::new(
                "sensor_offset_m",
                format!("{:?}", self.sensor_offset_m),
                Rule::Finite,
            ));
        }
        Ok(())
    }
}

/// The channels, as Foxglove's 3D, plot, map and log panels read them.
struct Channels {
    scan: Channel<PointCloud>,
    clusters: Channel<PointCloud>,
    candidates: Channel<SceneUpdate>,
    model: Channel<PointCloud>,
    towers: Channel<PointCloud>,
    tower_labels: Channel<SceneUpdate>,
    tf: Channel<FrameTransforms>,
    estimate: Channel<PoseInFrame>,
    gps_only: Channel<PoseInFrame>,
    truth: Channel<PoseInFrame>,
    fix: Channel<PoseInFrame>,
    paths: [Channel<PosesInFrame>; 3],
    location: Channel<LocationFix>,
    log: Arc<Channel<Log>>,
    /// The built-in page's JSON (`view.rs`) and the launcher's status report.
    view: Arc<RawChannel>,
    status: Arc<RawChannel>,
}

fn json_channel(ctx: &Arc<Context>, topic: &str) -> Result<Arc<RawChannel>, String> {
    ctx.channel_builder(topic)
        .message_encoding("json")
        .build_raw()
        .map_err(|e| format!("channel {topic}: {e}"))
}

impl Channels {
    fn new(ctx: &Arc<Context>) -> Result<Self, String> {
        let c = |topic: &str| ctx.channel_builder(topic);
        Ok(Self {
            scan: c("/scan").build(),
            clusters: c("/clusters").build(),
            candidates: c("/candidates").build(),
            model: c("/tower/aligned_model").build(),
            towers: c("/map/towers").build(),
            tower_labels: c("/map/tower_labels").build(),
            tf: c("/tf").build(),
            estimate: c("/estimate").build(),
            gps_only: c("/gps_only").build(),
            truth: c("/truth").build(),
            fix: c("/fix").build(),
            paths: [
                c("/path/estimate").build(),
                c("/path/gps_only").build(),
                c("/path/truth").build(),
            ],
            location: c("/estimate/location").build(),
            log: Arc::new(c("/log").build()),
            view: json_channel(ctx, "/pylonloc/view")?,
            status: json_channel(ctx, "/pylonloc/status")?,
        })
    }
}

/// What the viz stage left out on purpose, and what it sent.
#[derive(Debug, Default, Clone, Copy)]
pub struct VizCounts {
    pub scans_sent: u64,
    pub scans_thinned_out: u64,
    pub updates_sent: u64,
}

pub struct Viewer {
    params: VizParams,
    ch: Channels,
    map: Option<TowerMap>,
    /// The map's towers as sent, built once (the map does not change in flight).
    map_towers: Option<(PointCloud, SceneUpdate)>,
    origin: Option<LocalFrame>,
    thinner: Thinner,
    view: View,
    paths: [Path; 3],
    last_update_ns: Option<u64>,
    last_map_ns: Option<u64>,
    /// The estimate's child frame, once one came.
    body_frame: Option<String>,
    /// The frame of the clusters (the untilted sensor frame), where a fix's model
    /// is drawn.
    untilted_frame: String,
    /// The scan's frame and its untilted name, made once rather than per scan.
    scan_frames: (String, String),
    pub counts: VizCounts,
    // The server runs as long as this lives.
    server: WebSocketServerHandle,
    _ctx: Arc<Context>,
}

impl Viewer {
    /// Starts the server on `bind:port`.
    pub fn start(params: VizParams, map: Option<TowerMap>) -> Result<Self, String> {
        let ctx = Context::new();
        let ch = Channels::new(&ctx)?;
        let server = WebSocketServer::new()
            .name("pylonloc")
            .bind(params.bind.clone(), params.port)
            .message_backlog_size(params.backlog)
            .context(&ctx)
            .start_blocking()
            .map_err(|e| format!("WebSocket server on {}:{}: {e}", params.bind, params.port))?;
        let paths = [0; 3].map(|_| Path::new(params.path_poses, params.path_spacing_m));
        Ok(Self {
            origin: params
                .origin
                .map(|[lat, lon, h]| LocalFrame::new(lat, lon, h)),
            thinner: Thinner::new(params.cloud),
            view: View::new(map.as_ref()),
            map_towers: map
                .as_ref()
                .map(|m| scene::map_towers(m, &params.world_frame)),
            map,
            ch,
            paths,
            last_update_ns: None,
            last_map_ns: None,
            body_frame: None,
            untilted_frame: String::new(),
            scan_frames: (String::new(), String::new()),
            counts: VizCounts::default(),
            server,
            _ctx: ctx,
            params,
        })
    }

    /// The port it listens on (the one asked for, or the one given for port 0).
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    pub fn scan(&mut self, h: &Header, points: &[PointXYZI]) {
        self.view.scan(h.stamp_ns);
        let frame = h.frame_id.as_str();
        if self.scan_frames.0 != frame {
            self.scan_frames = (frame.to_owned(), format!("{frame}_untilted"));
        }
        if let Some(body) = &self.body_frame {
            self.ch.tf.log(&scene::sensor_transforms(
                body,
                frame,
                &self.scan_frames.1,
                &h.pose,
                self.params.sensor_offset_m,
                h.stamp_ns,
            ));
        }
        if !self.ch.scan.has_sinks() {
            return;
        }
        if self.thinner.thin(h.stamp_ns, points) {
            self.counts.scans_sent += 1;
            self.ch
                .scan
                .log(&scene::point_cloud(&self.thinner.points, h.stamp_ns, frame));
        } else {
            self.counts.scans_thinned_out += 1;
        }
    }

    pub fn clusters(&mut self, h: &Header, points: &[PointXYZI]) {
        h.frame_id.as_str().clone_into(&mut self.untilted_frame);
        if self.ch.clusters.has_sinks() {
            self.ch
                .clusters
                .log(&scene::point_cloud(points, h.stamp_ns, h.frame_id.as_str()));
        }
    }

    pub fn candidates(&mut self, h: &Header, c: &Candidates) {
        if self.ch.candidates.has_sinks() {
            self.ch
                .candidates
                .log(&scene::candidate_boxes(c, h.stamp_ns, h.frame_id.as_str()));
        }
    }

    pub fn fix(&mut self, h: &Header, f: &TowerFix) {
        self.view.fix(h.stamp_ns, f);
        if f.status != crate::msg::FixStatus::Valid {
            return;
        }
        let world = &self.params.world_frame;
        self.ch.fix.log(&scene::pose_in_frame(
            &scene::fix_isometry(f),
            h.stamp_ns,
            world,
        ));
        // Drawn in the untilted frame of the scan the fix came from.
        let model = self.map.as_ref().filter(|_| self.ch.model.has_sinks());
        if let Some(m) =
            model.and_then(|map| scene::aligned_model(map, f, h.stamp_ns, &self.untilted_frame))
        {
            self.ch.model.log(&m);
        }
    }

    pub fn estimate(&mut self, h: &Header, e: &Estimate) {
        let world = &self.params.world_frame;
        self.view.estimate(h.stamp_ns, e);
        if self.body_frame.as_deref() != Some(e.child_frame_id.as_str()) {
            self.body_frame = Some(e.child_frame_id.as_str().to_owned());
        }
        let body = scene::body_isometry(e);
        self.ch
            .estimate
            .log(&scene::pose_in_frame(&body, h.stamp_ns, world));
        self.ch.tf.log(&FrameTransforms {
            transforms: vec![scene::body_transform(world, e, h.stamp_ns)],
        });
        if let Some(origin) = &self.origin {
            self.ch
                .location
                .log(&scene::location_fix(origin, e, h.stamp_ns, world));
        }
        self.paths[0].push(body);
        self.update(h.stamp_ns);
    }

    pub fn gps_only(&mut self, h: &Header, e: &Estimate) {
        self.view.gps_only(e);
        let world = &self.params.world_frame;
        let body = scene::body_isometry(e);
        self.ch
            .gps_only
            .log(&scene::pose_in_frame(&body, h.stamp_ns, world));
        self.paths[1].push(body);
    }

    pub fn truth(&mut self, h: &Header, t: &GroundTruth) {
        self.view.truth(h.stamp_ns, t);
        let iso = scene::truth_isometry(t);
        self.paths[2].push(iso);
        let world = &self.params.world_frame;
        self.ch
            .truth
            .log(&scene::pose_in_frame(&iso, h.stamp_ns, world));
    }

    /// Paths and the page's state at `view_hz`; the map once a second, so a viewer
    /// that joins late gets it too.
    fn update(&mut self, stamp_ns: u64) {
        let period = (1e9 / self.params.view_hz) as u64;
        if self.last_update_ns.is_some_and(|l| stamp_ns < l + period) {
            return;
        }
        self.last_update_ns = Some(stamp_ns);
        self.counts.updates_sent += 1;
        let world = &self.params.world_frame;
        for (path, ch) in self.paths.iter().zip(&self.ch.paths) {
            if ch.has_sinks() {
                ch.log(&path.message(stamp_ns, world));
            }
        }
        if self.ch.view.has_sinks() {
            if let Ok(json) = serde_json::to_vec(&self.view.message()) {
                self.ch.view.log(&json);
            }
        }
        if self
            .last_map_ns
            .is_some_and(|l| stamp_ns < l + 1_000_000_000)
        {
            return;
        }
        self.last_map_ns = Some(stamp_ns);
        if let Some((points, labels)) = &self.map_towers {
            self.ch.towers.log(points);
            self.ch.tower_labels.log(labels);
        }
    }

    /// What the launcher's status goes out on, for a thread of its own.
    pub fn status_feed(&self) -> StatusFeed {
        StatusFeed {
            status: self.ch.status.clone(),
            log: self.ch.log.clone(),
            watch: StatusWatch::default(),
        }
    }
}

/// The launcher's status reports: as JSON for the page, and what changed in them
/// as log lines.
pub struct StatusFeed {
    status: Arc<RawChannel>,
    log: Arc<Channel<Log>>,
    watch: StatusWatch,
}

impl StatusFeed {
    pub fn send(&mut self, report: &StatusReport, stamp_ns: u64) {
        if let Ok(json) = serde_json::to_vec(report) {
            self.status.log(&json);
        }
        for (level, name, message) in self.watch.news(report) {
            let level = match level {
                status::Level::Info => Level::Info,
                status::Level::Warning => Level::Warning,
                status::Level::Error => Level::Error,
            };
            self.log
                .log(&scene::log_entry(level, &name, message, stamp_ns));
        }
    }

    /// A line of the stage's own (the server, a lost launcher).
    pub fn say(&self, level: Level, message: String, stamp_ns: u64) {
        self.log
            .log(&scene::log_entry(level, "viz", message, stamp_ns));
    }

    /// Asks the launcher's control socket of `domain` for its status every
    /// `period`, forever (run it on a thread of its own): a launcher that does not
    /// answer is said once, not every period.
    pub fn follow_launcher(mut self, domain: &Domain, period: Duration) {
        let mut failing = false;
        loop {
            match control::request(domain.name(), &Request::Status) {
                Ok(Response::Status(report)) => {
                    failing = false;
                    self.send(&report, realtime_ns());
                }
                Ok(_) | Err(_) if failing => {}
                Ok(other) => {
                    failing = true;
                    tracing::warn!("viz: the launcher answered {other:?}");
                }
                Err(e) => {
                    failing = true;
                    tracing::warn!("viz: no status from the launcher ({e})");
                }
            }
            std::thread::sleep(period);
        }
    }
}
