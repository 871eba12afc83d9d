//! A log played back as the pipeline's source: its messages moved to the
//! pipeline clock and released in the order a live run would have published
//! them, in real time (by log time, times a rate) or in lockstep (a scan with the
//! samples stamped before the scan after it). This is the clock and the order;
//! `headers.rs` gives each message its header, and the replay stage publishes.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use super::replay::{Recorded, ReplayEvent, ReplayItem, ReplaySource, Replayed};
use crate::msg::{CloudLayout, FrameId, Header, Trace};

/// The stream a message belongs to, in the order samples of one stamp go out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stream {
    Scan,
    Gps,
    Fcu,
}

/// A message read from the log, with its stamp on the pipeline clock.
pub struct Pending {
    pub stamp_ns: u64,
    pub item: ReplayItem,
}

impl Pending {
    pub fn stream(&self) -> Stream {
        match self.item.message {
            Replayed::Scan { .. } => Stream::Scan,
            Replayed::Gps { .. } => Stream::Gps,
            Replayed::Fcu { .. } => Stream::Fcu,
        }
    }
}

/// What real-time playback has next.
pub enum Due {
    Message(Pending),
    /// The next message's log time has not come yet.
    Later,
    Ended,
}

pub struct Playback {
    source: ReplaySource,
    /// Real-time speed factor (1 in lockstep).
    rate: f64,
    /// Log time of the first message and the wall-clock moment it was replayed.
    start: Option<(u64, Instant)>,
    skipped: u64,
    ended: bool,
    /// Lockstep: scans read ahead, and the other messages not yet released.
    scans: VecDeque<Pending>,
    samples: Vec<Pending>,
}

impl Playback {
    pub fn new(source: ReplaySource, rate: f64) -> Self {
        Self {
            source,
            rate,
            start: None,
            skipped: 0,
            ended: false,
            scans: VecDeque::new(),
            samples: Vec::new(),
        }
    }

    /// Messages the log holds but that could not be replayed.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Real time: the next message whose log time has come.
    pub fn next_due(&mut self, epoch_ns: u64) -> Due {
        loop {
            if let Some(t) = self.source.peek_time() {
                let (t0, wall0) = *self.start.get_or_insert((t, Instant::now()));
                let rel_s = t.saturating_sub(t0) as f64 / 1e9;
                if wall0 + Duration::from_secs_f64(rel_s / self.rate) > Instant::now() {
                    return Due::Later;
                }
            }
            match self.read(epoch_ns) {
                Some(p) => return Due::Message(p),
                None if self.ended => return Due::Ended,
                None => {}
            }
        }
    }

    /// Lockstep: the samples stamped before the scan after the next one, in stamp
    /// order (GPS before FCU at the same stamp), and the next scan; with no scan
    /// left (`None`), the samples are the rest of the log.
    pub fn next_scan(&mut self, epoch_ns: u64) -> (Vec<Pending>, Option<Pending>) {
        // Two scans ahead: a recorder may write a period's last samples after the
        // next scan, never after the one after it.
        while self.scans.len() < 3 && !self.ended {
            if let Some(p) = self.read(epoch_ns) {
                if p.stream() == Stream::Scan {
                    self.scans.push_back(p);
                } else {
                    self.samples.push(p);
                }
            }
        }
        let scan = self.scans.pop_front();
        // With no scan left, none follows either: every sample is due.
        let until = self.scans.front().map_or(u64::MAX, |s| s.stamp_ns);
        let (mut due, later): (Vec<Pending>, Vec<Pending>) = std::mem::take(&mut self.samples)
            .into_iter()
            .partition(|p| p.stamp_ns < until);
        self.samples = later;
        due.sort_by_key(|p| (p.stamp_ns, p.stream()));
        (due, scan)
    }

    /// The next message of the log with its stamp on the pipeline clock; None for
    /// a skipped message or the end (then `ended`).
    fn read(&mut self, epoch_ns: u64) -> Option<Pending> {
        if self.ended {
            return None;
        }
        let item = match self.source.next_event() {
            ReplayEvent::Item(item) => item,
            ReplayEvent::Skipped(reason) => {
                self.skipped += 1;
                tracing::warn!("replay: skipped {reason}");
                return None;
            }
            ReplayEvent::End(error) => {
                if let Some(e) = error {
                    tracing::error!("replay: {e}; every message before it was replayed");
                }
                self.ended = true;
                return None;
            }
        };
        let (t0, _) = *self.start.get_or_insert((item.log_time_ns, Instant::now()));
        let (recorded, native) = match &item.message {
            Replayed::Scan {
                stamp_ns, native, ..
            }
            | Replayed::Gps {
                stamp_ns, native, ..
            }
            | Replayed::Fcu {
                stamp_ns, native, ..
            } => (*stamp_ns, native),
        };
        // Relative to the recording's epoch when it is known, else to the log's
        // first message; in integers, so that at rate 1 the shift is exact.
        let origin = native.as_ref().map_or(t0, |n| n.epoch_ns);
        let rel = recorded.wrapping_sub(origin) as i64;
        let scaled = if self.rate == 1.0 {
            rel
        } else {
            (rel as f64 / self.rate).round() as i64
        };
        Some(Pending {
            stamp_ns: epoch_ns.saturating_add_signed(scaled),
            item,
        })
    }

    /// A duration of the log on the pipeline clock, which runs `rate` times faster.
    pub fn on_pipeline_clock(&self, ns: u64) -> u64 {
        if self.rate == 1.0 {
            ns
        } else {
            (ns as f64 / self.rate).round() as u64
        }
    }

    /// The live run's header (sequence, pose, layout) of a message pylonloc
    /// recorded, on this pipeline's clock; `frame` replaces its frame when given.
    pub fn recorded_header(&self, stamp_ns: u64, n: &Recorded, frame: Option<FrameId>) -> Header {
        Header {
            stamp_ns,
            frame_id: frame.unwrap_or(n.header.frame_id),
            layout: CloudLayout {
                sweep_ns: self.on_pipeline_clock(n.header.layout.sweep_ns),
                ..n.header.layout
            },
            trace: Trace::default(),
            ..n.header
        }
    }
}
