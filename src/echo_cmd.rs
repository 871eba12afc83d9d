//! `pylonloc echo`: prints the messages of one topic as they arrive.

use std::process::ExitCode;
use std::time::Duration;

use pylonloc_common::control::{self, Request, Response};
use pylonloc_common::runtime::{tool_node, Payload, TopicReader};

use crate::DomainArg;

fn echo_json(service: &str, h: &pylonloc_common::msg::Header, payload: &Payload<'_>) -> String {
    let value = match payload {
        Payload::Cloud(points) => serde_json::json!({ "points": points.len() }),
        Payload::Returns(returns) => serde_json::json!({
            "returns": returns.len(),
            "with_range": returns.iter().filter(|r| r.range_mm > 0).count(),
        }),
        Payload::Odometry(m) => serde_json::json!(m),
        Payload::Candidates(m) => serde_json::json!({
            "clusters_found": m.clusters_found,
            "candidates": m.as_slice(),
        }),
        Payload::TowerFix(m) => serde_json::json!(m),
        Payload::Estimate(m) => serde_json::json!(m),
        Payload::GroundTruth(m) => serde_json::json!(m),
        Payload::StageStats(m) => serde_json::json!(m),
    };
    serde_json::json!({
        "topic": service,
        "seq": h.seq,
        "stamp_ns": h.stamp_ns,
        "frame_id": h.frame_id,
        "payload": value,
    })
    .to_string()
}

pub fn run(
    domain: &DomainArg,
    topic: &str,
    count: Option<u64>,
    timeout: f64,
    json: bool,
) -> Result<ExitCode, String> {
    let domain = domain.resolve()?;
    // Resolve the launch file's topic name through the running launcher, if any.
    let service = match control::request(domain.name(), &Request::Status) {
        Ok(Response::Status(report)) => report
            .topics
            .iter()
            .find(|t| t.name == topic)
            .map_or(topic.to_owned(), |t| t.service.clone()),
        _ => topic.to_owned(),
    };
    let node = tool_node(&domain, "pylonloc-echo").map_err(|e| e.to_string())?;
    let reader =
        TopicReader::open_any(&node, &service).map_err(|e| format!("topic `{service}`: {e}"))?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, std::sync::atomic::Ordering::Relaxed))
        .map_err(|e| e.to_string())?;
    let mut seen = 0u64;
    let mut last = std::time::Instant::now();
    while !stop.load(std::sync::atomic::Ordering::Relaxed) && count.is_none_or(|c| seen < c) {
        let got = reader
            .receive(|h, payload| {
                if json {
                    println!("{}", echo_json(&service, h, &payload));
                    return;
                }
                let size = match payload {
                    Payload::Cloud(points) => format!("{} points", points.len()),
                    Payload::Returns(returns) => format!("{} returns", returns.len()),
                    other => other.kind().to_string(),
                };
                let trace: Vec<String> = h
                    .trace
                    .entries()
                    .iter()
                    .map(|e| {
                        format!(
                            "{}:{:.3}ms",
                            e.stage_id,
                            (e.done_ns.saturating_sub(e.received_ns)) as f64 / 1e6
                        )
                    })
                    .collect();
                println!(
                    "{service} seq={} stamp_ns={} frame={} {size} trace=[{}]",
                    h.seq,
                    h.stamp_ns,
                    h.frame_id,
                    trace.join(" ")
                );
            })
            .map_err(|e| e.to_string())?;
        if got.is_some() {
            seen += 1;
            last = std::time::Instant::now();
        } else {
            if last.elapsed().as_secs_f64() > timeout {
                return Err(format!("no message on `{service}` for {timeout} s"));
            }
            reader
                .wait(Duration::from_millis(200))
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
