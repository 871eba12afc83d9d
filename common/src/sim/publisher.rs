//! The flight's sensor streams out as the `sim` stage publishes them: each sample
//! and scan of the [`Feed`] stamped on the pipeline clock, on its port.

use super::feed::{Feed, Reading};
use crate::msg::{FrameId, Header, MsgKind};
use crate::runtime::{is_restart, Outputs, PortSpec, StageError};

/// The sim stage's outputs; `SCAN`, `GPS`, `FCU` and `TRUTH` index them.
pub const OUTPUTS: &[PortSpec] = &[
    PortSpec::new("scan", MsgKind::Cloud),
    PortSpec::new("gps", MsgKind::Odometry),
    PortSpec::new("fcu", MsgKind::Odometry),
    PortSpec::new("truth", MsgKind::GroundTruth),
];
const SCAN: usize = 0;
const GPS: usize = 1;
const FCU: usize = 2;
const TRUTH: usize = 3;

pub struct FlightPublisher {
    feed: Feed,
    scan_frame: FrameId,
    gps_frame: FrameId,
    fcu_frame: FrameId,
    /// This process is a restart (read once: the runtime sets it at spawn).
    restarted: bool,
}

impl FlightPublisher {
    /// Scans go out in `scan_frame` (the sensor's).
    pub fn new(feed: Feed, scan_frame: FrameId) -> Self {
        Self {
            feed,
            scan_frame,
            gps_frame: FrameId::new("uav1/gps"),
            fcu_frame: FrameId::new("uav1/fcu"),
            restarted: is_restart(),
        }
    }

    /// The header seq of the scan released next.
    pub fn next_scan(&self) -> u64 {
        self.feed.next_scan()
    }

    /// The samples stamped up to flight time `t`, in the feed's order.
    fn publish_until(&mut self, t: f64, out: &mut Outputs<'_>) -> Result<(), StageError> {
        while let Some(sample) = self.feed.next_sample(t) {
            let stamp_ns = out.epoch_ns() + sample.offset_ns;
            match sample.reading {
                Reading::Gps(fix) => {
                    *out.header_mut() = Header::new(sample.seq, stamp_ns, self.gps_frame);
                    out.send(GPS, fix)?;
                }
                Reading::Fcu { odometry, truth } => {
                    *out.header_mut() = Header::new(sample.seq, stamp_ns, self.fcu_frame);
                    out.send(FCU, odometry)?;
                    out.send(TRUTH, truth)?;
                }
            }
        }
        Ok(())
    }

    /// The next scan, with the pose the flight controller reported at its start.
    fn publish_scan(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        // `None`: the flight is over, or a scheduled LiDAR outage (in lockstep the
        // missing answer paces the flight on at the timeout).
        let Some(scan) = self.feed.take_scan() else {
            return Ok(());
        };
        *out.header_mut() = Header {
            pose: scan.pose,
            layout: scan.layout,
            ..Header::new(scan.seq, out.epoch_ns() + scan.offset_ns, self.scan_frame)
        };
        let result = out.send_cloud(SCAN, &scan.points);
        self.feed.recycle(scan.points);
        result
    }

    /// Lockstep: the samples of the next scan period, then its scan.
    pub fn step(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        if self.feed.scans_over() {
            out.finish();
            return Ok(());
        }
        self.publish_until(self.feed.next_period_end(), out)?;
        self.publish_scan(out)
    }

    /// Lockstep after a restart: the flight goes on after the scan the pipeline
    /// answered last.
    pub fn resume_after(&mut self, answered: u64, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let scan = self.feed.resume_after(answered);
        tracing::warn!(
            "resuming the flight at scan {scan} ({:.1} s): the pipeline answered scan {answered}",
            self.feed.sim().scan_time(scan)
        );
        self.step(out)
    }

    /// Real time, at flight-controller tick `tick`: the samples due, and the scan
    /// once it has started; the run finished when the flight is over.
    pub fn tick(&mut self, tick: u64, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let Some(t) = self.feed.realtime_tick(tick, self.restarted) else {
            out.finish();
            return Ok(());
        };
        self.publish_until(t, out)?;
        if self.feed.scan_is_due(t) {
            self.publish_scan(out)?;
        }
        Ok(())
    }
}
