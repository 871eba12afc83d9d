//! What comes in over the link: other pipelines' estimates, handed from zenoh's
//! threads to the stage loop through a [`Handoff`], which drops when full.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use zenoh::{Session, Wait};

use super::session::Received;
use super::wire::{self, WireHeader, WireType, ATTACHMENT_LEN};
use crate::invalid::Invalid;
use crate::msg::{Estimate, FrameId, Header};
use crate::runtime::Handoff;

/// The ports a received estimate goes out on, in the bridge stage's output order;
/// the second carries GPS-only estimates.
pub const PORTS: [&str; 2] = ["remote_estimate", "remote_gps_only"];

pub fn port_of(name: &str) -> Option<usize> {
    PORTS.iter().position(|p| *p == name)
}

/// `<uav>/<topic>` of an estimate topic, received on output `port`; the refusal's
/// key is the port, as `receive` spells it in the launch file.
pub fn check_remote(port: &str, remote: &str) -> Result<(), Invalid> {
    let refused = |why: String| Invalid::other(port, format!("`{remote}`"), why);
    if port_of(port).is_none() {
        let why = format!("is not an output of the bridge ({})", PORTS.join(", "));
        return Err(Invalid::other(port, "", why));
    }
    let (uav, topic) = remote
        .split_once('/')
        .ok_or_else(|| refused("is not `<uav>/<topic>`".into()))?;
    wire::check_name("uav", uav, false).map_err(|e| refused(e.to_string()))?;
    match topic {
        "estimate" | "gps_only" => Ok(()),
        _ => Err(refused(
            "names no estimate topic (estimate, gps_only): only those can be received".into(),
        )),
    }
}

/// Samples waiting for the stage at most: 10 s of estimates at 100 Hz, under
/// 1 kB each.
const QUEUE: usize = 1024;

#[derive(Default)]
struct Counts {
    received: AtomicU64,
    undecodable: AtomicU64,
}

pub struct Inbox {
    /// Each sample as `port, attachment, payload` in one buffer.
    samples: Handoff,
    counts: Arc<Counts>,
    warned: bool,
    own_seq: [u64; PORTS.len()],
}

impl Inbox {
    pub fn open(
        session: &Session,
        prefix: &str,
        receive: &BTreeMap<String, String>,
    ) -> Result<Self, String> {
        let (samples, tx) = Handoff::new(QUEUE).map_err(|e| e.to_string())?;
        let counts = Arc::new(Counts::default());
        for (port, remote) in receive {
            let index = port_of(port).ok_or_else(|| format!("no output `{port}`"))? as u8;
            let key = format!("{prefix}/{remote}");
            let (tx, counts) = (tx.clone(), counts.clone());
            session
                .declare_subscriber(&key)
                .callback(move |sample| {
                    let r = Received::of(&sample);
                    counts.received.fetch_add(1, Ordering::Relaxed);
                    if r.kind != Some(WireType::Odometry) {
                        counts.undecodable.fetch_add(1, Ordering::Relaxed);
                        return;
                    }
                    let mut item = Vec::with_capacity(1 + ATTACHMENT_LEN + r.payload.len());
                    item.push(index);
                    item.extend_from_slice(&r.wire.unwrap_or_default().encode());
                    item.extend_from_slice(&r.payload);
                    // Full (the stage stalled for seconds): dropped, and counted there.
                    tx.push(item);
                })
                .background()
                .wait()
                .map_err(|e| format!("subscriber {key}: {e}"))?;
            tracing::info!("bridge: {key} -> output `{port}`");
        }
        Ok(Self {
            samples,
            counts,
            warned: false,
            own_seq: [0; PORTS.len()],
        })
    }

    pub fn fd(&self) -> std::os::fd::RawFd {
        self.samples.fd()
    }

    /// The next sample waiting, as the port it goes out on and the estimate it
    /// carries with the seq and stamp its sender gave it (or a count of our own for
    /// a sender without them). Samples that are not estimates are counted and
    /// skipped.
    pub fn pop(&mut self) -> Option<(usize, Header, Estimate)> {
        while let Some(item) = self.samples.pop() {
            let Some((&port, rest)) = item.split_first() else {
                continue;
            };
            let port = usize::from(port);
            let (head, payload) = rest.split_at(ATTACHMENT_LEN.min(rest.len()));
            let wire = WireHeader::decode(head).unwrap_or_default();
            let (ros_header, est) = match wire::estimate_of(payload, port == 1) {
                Ok(v) => v,
                Err(e) => {
                    self.counts.undecodable.fetch_add(1, Ordering::Relaxed);
                    if !std::mem::replace(&mut self.warned, true) {
                        tracing::warn!(
                            "bridge: a received `{}` is not an estimate ({e}); counted from now on",
                            PORTS[port]
                        );
                    }
                    continue;
                }
            };
            self.own_seq[port] += 1;
            let seq = if wire.stamp_ns > 0 {
                wire.seq
            } else {
                self.own_seq[port]
            };
            let header = Header::new(seq, ros_header.stamp_ns, FrameId::new(&ros_header.frame_id));
            return Some((port, header, est));
        }
        None
    }

    pub fn log_counts(&self) {
        let c = &self.counts;
        tracing::info!(
            "bridge: received {}, dropped {} (stage busy), undecodable {}",
            c.received.load(Ordering::Relaxed),
            self.samples.dropped(),
            c.undecodable.load(Ordering::Relaxed)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_remote_topic_is_an_estimate_topic_of_a_named_uav_on_an_output() {
        assert!(check_remote("remote_estimate", "uav2/estimate").is_ok());
        assert!(check_remote("remote_gps_only", "uav2/gps_only").is_ok());
        let e = check_remote("remote_fix", "uav2/fix").unwrap_err();
        assert_eq!(e.key, "remote_fix");
        assert!(e.to_string().contains("not an output"), "{e}");
        for (remote, why) in [
            ("uav2", "is not `<uav>/<topic>`"),
            ("uav*/estimate", "non-empty run"),
            ("uav2/fix", "names no estimate topic"),
        ] {
            let e = check_remote("remote_estimate", remote).unwrap_err();
            assert_eq!(e.value, format!("`{remote}`"));
            assert!(e.to_string().contains(why), "{remote}: {e}");
        }
    }
}
