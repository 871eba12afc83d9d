//! `pylonloc echo --remote` and `pylonloc status --remote`: a UAV's topics and
//! status from another machine, through its bridge stage over zenoh.

use std::time::{Duration, Instant};

use pylonloc_common::clock::monotonic_ns;
use pylonloc_common::control::StatusReport;
use pylonloc_common::remote::session::{get_one, LinkParams, Received};
use pylonloc_common::remote::wire;
use zenoh::Wait;

#[derive(clap::Args, Debug, Clone)]
pub struct RemoteArg {
    /// A zenoh endpoint of the UAV's bridge (or of a router it connects to), e.g.
    /// tcp/192.168.1.10:7447; without it, the local pipeline.
    #[arg(long)]
    pub remote: Option<String>,
    /// The UAV's name on the link (its bridge's `uav`).
    #[arg(long, default_value = "uav1", requires = "remote")]
    pub uav: String,
    /// The bridge's key prefix.
    #[arg(long, default_value = "pylonloc", requires = "remote")]
    pub prefix: String,
}

impl RemoteArg {
    fn session(&self, endpoint: &str) -> Result<zenoh::Session, String> {
        wire::check_name("--uav", &self.uav, false).map_err(|e| e.to_string())?;
        wire::check_name("--prefix", &self.prefix, true).map_err(|e| e.to_string())?;
        LinkParams {
            mode: "client".into(),
            connect: vec![endpoint.to_owned()],
            ..Default::default()
        }
        .open()
        .map_err(|e| format!("--remote {endpoint}: {e}"))
    }

    fn key(&self, topic: &str) -> String {
        wire::key(&self.prefix, &self.uav, topic)
    }
}

/// The UAV launcher's status report, asked of its bridge.
pub fn status(remote: &RemoteArg, endpoint: &str) -> Result<StatusReport, String> {
    let session = remote.session(endpoint)?;
    let json = get_one(&session, &remote.key("status"), Duration::from_secs(5))?;
    serde_json::from_slice(&json).map_err(|e| format!("bad status report from {endpoint}: {e}"))
}

/// Prints what arrives on `topic` of the remote UAV, as the local `echo` does.
pub fn echo(
    remote: &RemoteArg,
    endpoint: &str,
    topic: &str,
    count: Option<u64>,
    timeout: f64,
    json: bool,
) -> Result<(), String> {
    let session = remote.session(endpoint)?;
    let key = remote.key(topic);
    let subscriber = session
        .declare_subscriber(&key)
        .wait()
        .map_err(|e| format!("subscribe {key}: {e}"))?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::Relaxed))
        .map_err(|e| e.to_string())?;
    let mut seen = 0u64;
    let mut last = Instant::now();
    while !stop.load(std::sync::atomic::Ordering::Relaxed) && count.is_none_or(|c| seen < c) {
        let sample = match subscriber.recv_timeout(Duration::from_millis(200)) {
            Ok(Some(sample)) => sample,
            Ok(None) => {
                if last.elapsed().as_secs_f64() > timeout {
                    return Err(format!(
                        "no message on `{key}` from {endpoint} for {timeout} s"
                    ));
                }
                continue;
            }
            Err(e) => return Err(format!("{key}: {e}")),
        };
        let now = monotonic_ns();
        seen += 1;
        last = Instant::now();
        let r = Received::of(&sample);
        let Some(kind) = r.kind else {
            eprintln!("{key}: a sample that is not in pylonloc's wire format, skipped");
            continue;
        };
        let payload = wire::to_json(kind, &r.payload).map_err(|e| format!("{key}: {e}"))?;
        let w = r.wire.unwrap_or_default();
        if json {
            let value = serde_json::json!({
                "key": r.key,
                "schema": kind.schema(),
                "seq": w.seq,
                "stamp_ns": w.stamp_ns,
                "published_ns": w.published_ns,
                "sent_ns": w.sent_ns,
                "received_ns": now,
                "bytes": r.payload.len(),
                "payload": payload,
            });
            println!("{value}");
        } else {
            // Both are CLOCK_MONOTONIC: meaningful when the UAV runs on this machine.
            let age = if now > w.published_ns && w.published_ns > 0 {
                format!(" age={:.3}ms", (now - w.published_ns) as f64 / 1e6)
            } else {
                String::new()
            };
            println!(
                "{} seq={} stamp_ns={} {} {} bytes{age}",
                r.key,
                w.seq,
                w.stamp_ns,
                kind.schema(),
                r.payload.len()
            );
        }
    }
    Ok(())
}
