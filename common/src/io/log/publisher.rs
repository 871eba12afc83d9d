//! A log's messages out as the replay stage publishes them: each with the header
//! `headers.rs` gives it, on its port, in lockstep steps or as their log time
//! comes.

use super::headers::Headers;
use super::playback::{Due, Pending, Playback, Stream};
use super::replay::Replayed;
use crate::msg::MsgKind;
use crate::runtime::{Outputs, PortSpec, StageError};

/// The replay stage's outputs; `SCAN`, `GPS` and `FCU` index them.
pub const OUTPUTS: &[PortSpec] = &[
    PortSpec::new("scan", MsgKind::Cloud),
    PortSpec::new("gps", MsgKind::Odometry),
    PortSpec::new("fcu", MsgKind::Odometry),
];
const SCAN: usize = 0;
const GPS: usize = 1;
const FCU: usize = 2;

pub struct LogPublisher {
    playback: Playback,
    headers: Headers,
    /// Header seq of the last scan published: the answer that releases the next.
    released: Option<u64>,
    ended: bool,
}

impl LogPublisher {
    pub fn new(playback: Playback, headers: Headers) -> Self {
        Self {
            playback,
            headers,
            released: None,
            ended: false,
        }
    }

    /// The header seq of the scan released next.
    pub fn next_scan(&self) -> u64 {
        self.released.map_or(0, |s| s + 1)
    }

    /// Lockstep: the next scan, after the samples stamped before the scan that
    /// follows it (as the simulator releases them).
    pub fn step(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let (due, scan) = self.playback.next_scan(out.epoch_ns());
        for p in due {
            self.publish(out, p)?;
        }
        match scan {
            Some(scan) => self.publish(out, scan),
            None => {
                self.end(out);
                Ok(())
            }
        }
    }

    /// Real time: everything whose log time has come, in log order.
    pub fn publish_due(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        loop {
            match self.playback.next_due(out.epoch_ns()) {
                Due::Message(p) => self.publish(out, p)?,
                Due::Later => return Ok(()),
                Due::Ended => {
                    self.end(out);
                    return Ok(());
                }
            }
        }
    }

    pub fn log_counts(&self) {
        tracing::info!(
            "replay: {} scans, {} GPS, {} FCU messages published; {} messages skipped",
            self.headers.count(Stream::Scan),
            self.headers.count(Stream::Gps),
            self.headers.count(Stream::Fcu),
            self.playback.skipped()
        );
    }

    fn end(&mut self, out: &mut Outputs<'_>) {
        if !self.ended {
            self.ended = true;
            out.finish();
        }
    }

    fn publish(&mut self, out: &mut Outputs<'_>, p: Pending) -> Result<(), StageError> {
        *out.header_mut() = self.headers.next(&self.playback, &p);
        match p.item.message {
            Replayed::Scan { points, .. } => {
                self.released = Some(out.header().seq);
                out.send_cloud(SCAN, &points)
            }
            Replayed::Fcu { odometry, .. } => out.send(FCU, odometry),
            Replayed::Gps { odometry, .. } => out.send(GPS, odometry),
        }
    }
}
