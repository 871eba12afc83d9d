//! The bridge's cost: the main job in real time with a bridge stage beside it,
//! and a zenoh subscriber here (another process, on loopback) taking every topic
//! the bridge sends. Per topic: the rate and bandwidth on the wire, and the
//! latency the bridge adds, from the producing stage's publication on iceoryx2
//! (the attachment's `published_ns`) to the sample in this process (both
//! CLOCK_MONOTONIC on this machine). Then the same flight with the link's one
//! subscriber stalled (a `pylonloc echo --remote` stopped with SIGSTOP: its TCP
//! window fills, then its lease expires), and the UAV's own end-to-end latency in
//! both flights side by side: a bad link must not change it.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use pylonloc_common::clock::monotonic_ns;
use pylonloc_common::remote::session::{LinkParams, Received};
use zenoh::Wait;

use super::{Quantiles, Settings};

#[derive(Debug, Clone, serde::Serialize)]
pub struct BridgeRow {
    pub topic: String,
    pub messages: u64,
    pub hz: f64,
    pub bytes_per_message: f64,
    pub kbytes_per_s: f64,
    /// Producer's publication to this subscriber; None for what has no
    /// producer time (the status report).
    pub latency_p50_ms: Option<f64>,
    pub latency_p99_ms: Option<f64>,
    pub latency_max_ms: Option<f64>,
}

/// The UAV's capture-to-estimate latency in one flight (the eval's summary).
#[derive(Debug, Clone, serde::Serialize)]
pub struct UavLatency {
    pub link: &'static str,
    pub scans: u64,
    pub e2e_p50_ms: f64,
    pub e2e_p99_ms: f64,
    pub e2e_max_ms: f64,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct BridgeBench {
    /// Time the subscriber was connected, s.
    pub connected_s: f64,
    pub topics: Vec<BridgeRow>,
    /// With the live subscriber, then with the stalled one.
    pub uav: Vec<UavLatency>,
}

#[derive(Default)]
struct Seen {
    messages: u64,
    bytes: u64,
    latencies_ms: Vec<f64>,
}

pub fn run(settings: &Settings, work: &Path) -> Result<BridgeBench, String> {
    let seconds = if settings.quick { 6.0 } else { 30.0 };
    super::progress(&format!(
        "bridge: {seconds} s of real-time flight over zenoh"
    ));
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_err(|e| e.to_string())?
        .port();
    let base = std::fs::read_to_string(&settings.launch)
        .map_err(|e| format!("{}: {e}", settings.launch.display()))?;
    let file = work.join("bridge.toml");
    let toml = format!(
        "{base}\n[stages.bridge]\nexecutable = \"bridge\"\n\
         inputs = {{ estimate = \"estimate\", gps_only = \"gps_only\", fix = \"fix\", scan = \"scan\" }}\n\
         [stages.bridge.params]\nuav = \"uav1\"\n\
         link = {{ mode = \"peer\", listen = [\"tcp/127.0.0.1:{port}\"] }}\n"
    );
    std::fs::write(&file, toml).map_err(|e| format!("{}: {e}", file.display()))?;

    let seen: Arc<Mutex<BTreeMap<String, Seen>>> = Arc::default();
    let mut session = None;
    let mut connected = None;
    let link = LinkParams {
        mode: "client".into(),
        connect: vec![format!("tcp/127.0.0.1:{port}")],
        ..Default::default()
    };
    let mut error = None;
    let live_out = work.join("bridge");
    super::launch_watching(
        &file,
        &live_out,
        &settings.domain_name("bridge"),
        seconds,
        &["sim.pacing=realtime"],
        || {
            if session.is_none() && error.is_none() {
                // The bridge listens once the pipeline runs; until then, retry.
                if let Ok(s) = link.open() {
                    let sink = seen.clone();
                    let subscribed = s
                        .declare_subscriber("pylonloc/uav1/**")
                        .callback(move |sample| {
                            let now = monotonic_ns();
                            let r = Received::of(&sample);
                            let mut seen = sink.lock().unwrap_or_else(|e| e.into_inner());
                            let topic = r.key.rsplit('/').next().unwrap_or("?").to_owned();
                            let s = seen.entry(topic).or_default();
                            s.messages += 1;
                            s.bytes += r.payload.len() as u64;
                            if let Some(w) = r.wire.filter(|w| w.published_ns > 0) {
                                s.latencies_ms
                                    .push(now.saturating_sub(w.published_ns) as f64 / 1e6);
                            }
                        })
                        .background()
                        .wait();
                    match subscribed {
                        Ok(()) => {
                            session = Some(s);
                            connected = Some(Instant::now());
                        }
                        Err(e) => error = Some(e.to_string()),
                    }
                }
            }
            Duration::from_millis(200)
        },
    )?;
    if let Some(e) = error {
        return Err(format!("bridge bench subscriber: {e}"));
    }
    let connected_s = connected
        .map(|t| t.elapsed().as_secs_f64())
        .ok_or("the bench never reached the bridge")?;
    drop(session);
    let seen = seen.lock().unwrap_or_else(|e| e.into_inner());
    let topics = seen
        .iter()
        .map(|(topic, s)| {
            let q =
                (!s.latencies_ms.is_empty()).then(|| Quantiles::of(s.latencies_ms.iter().copied()));
            BridgeRow {
                topic: topic.clone(),
                messages: s.messages,
                hz: s.messages as f64 / connected_s,
                bytes_per_message: s.bytes as f64 / s.messages.max(1) as f64,
                kbytes_per_s: s.bytes as f64 / 1e3 / connected_s,
                latency_p50_ms: q.as_ref().map(|q| q.p50),
                latency_p99_ms: q.as_ref().map(|q| q.p99),
                latency_max_ms: q.as_ref().map(|q| q.max),
            }
        })
        .collect();
    let uav = vec![
        uav_latency("live subscriber", &live_out)?,
        stalled(settings, &file, &work.join("bridge-stalled"), port, seconds)?,
    ];
    Ok(BridgeBench {
        connected_s,
        topics,
        uav,
    })
}

/// The flight of `file` with one remote `echo` of the estimate that is stopped
/// (SIGSTOP) after its first seconds and never reads again.
fn stalled(
    settings: &Settings,
    file: &Path,
    out: &Path,
    port: u16,
    seconds: f64,
) -> Result<UavLatency, String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let started = Instant::now();
    let mut echo: Option<(Child, Instant)> = None;
    let mut stopped = false;
    let result = super::launch_watching(
        file,
        out,
        &settings.domain_name("bridge-stalled"),
        seconds,
        &["sim.pacing=realtime"],
        || {
            // A client that failed to reach a bridge not yet listening is started again.
            if let Some((child, _)) = &mut echo {
                if !stopped && child.try_wait().ok().flatten().is_some() {
                    echo = None;
                }
            }
            match &echo {
                None if started.elapsed() > Duration::from_secs(2) => {
                    echo = Command::new(&exe)
                        .args(["echo", "estimate", "--remote", &endpoint, "--uav", "uav1"])
                        .stdout(Stdio::null())
                        .stderr(Stdio::null())
                        .spawn()
                        .ok()
                        .map(|c| (c, Instant::now()));
                }
                Some((child, since)) if !stopped && since.elapsed() > Duration::from_secs(2) => {
                    crate::supervisor::kill(child.id(), libc::SIGSTOP);
                    stopped = true;
                }
                _ => {}
            }
            Duration::from_millis(200)
        },
    );
    if let Some((mut child, _)) = echo {
        let _ = child.kill();
        let _ = child.wait();
    }
    result?;
    if !stopped {
        return Err("the stalled-link flight ended before its subscriber was stopped".into());
    }
    uav_latency("stalled subscriber", out)
}

fn uav_latency(link: &'static str, out: &Path) -> Result<UavLatency, String> {
    let path = out.join("summary.json");
    let summary = super::e2e::read_json(&path)?;
    let field = |key: &str| {
        summary[key]
            .as_f64()
            .ok_or_else(|| format!("{}: no `{key}`", path.display()))
    };
    Ok(UavLatency {
        link,
        scans: field("latency_e2e_samples")? as u64,
        e2e_p50_ms: field("latency_e2e_p50_ms")?,
        e2e_p99_ms: field("latency_e2e_p99_ms")?,
        e2e_max_ms: field("latency_e2e_max_ms")?,
    })
}
