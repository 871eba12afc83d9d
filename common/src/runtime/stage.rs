use core::time::Duration;

use serde::de::DeserializeOwned;

use super::{Outputs, StageError};
use crate::msg::{
    Candidates, Estimate, GroundTruth, Header, LidarReturn, MsgKind, Odometry, PointXYZI,
    StageStats, TowerFix,
};

/// A named input or output of a stage and what it carries. The launch file maps
/// the name to a topic; the stage never sees a service name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PortSpec {
    pub name: &'static str,
    pub kind: MsgKind,
    /// An output opened only when the launch file connects it: one that costs
    /// work or shared memory nobody asked for (the ouster stage's `returns`).
    pub optional: bool,
}

impl PortSpec {
    pub const fn new(name: &'static str, kind: MsgKind) -> Self {
        Self {
            name,
            kind,
            optional: false,
        }
    }

    pub const fn optional(name: &'static str, kind: MsgKind) -> Self {
        Self {
            name,
            kind,
            optional: true,
        }
    }
}

/// A processing step of the pipeline, free of IPC (as copper-rs's tasks).
pub trait Stage: Sized {
    /// The stage's table in launch.toml; fields missing there take their defaults.
    type Params: DeserializeOwned + Default;
    const INPUTS: &'static [PortSpec];
    const OUTPUTS: &'static [PortSpec];

    fn new(params: Self::Params) -> Result<Self, StageError>;

    /// One message arrived on input `input.port` (an index into `INPUTS`).
    /// Whatever is sent through `out` carries the input's header forward.
    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let _ = (input, out);
        Ok(())
    }

    /// Sources: the period of their clock. `tick` then runs at epoch + seq * period.
    fn period(&self) -> Option<Duration> {
        None
    }

    fn tick(&mut self, tick: Tick, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let _ = (tick, out);
        Ok(())
    }

    /// Sources fed by a device (a UDP socket, a serial line): a descriptor the
    /// runtime waits on beside its inputs, calling `on_readable` whenever it has data,
    /// so the stage needs no polling clock. It must stay open while the stage lives.
    fn device(&self) -> Option<std::os::fd::RawFd> {
        None
    }

    /// The device is readable; read what is there without blocking. The stage sets
    /// the header (`seq`, `stamp_ns`) of what it publishes.
    fn on_readable(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let _ = out;
        Ok(())
    }

    /// An input stayed silent for longer than its deadline (a lockstep source uses
    /// this as its timeout).
    fn on_idle(&mut self, port: usize, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let _ = (port, out);
        Ok(())
    }

    /// The deadline of input `port`; `None` takes the launch file's `deadline_ms`.
    fn deadline(&self, port: usize) -> Option<Duration> {
        let _ = port;
        None
    }

    /// Whether silence on input `port` is worth a warning (not for optional inputs).
    fn warn_when_silent(&self, port: usize) -> bool {
        let _ = port;
        true
    }

    /// Whether this configuration of the stage reads input `port` at all (a
    /// real-time simulator ignores the pipeline's answers). Messages on an unused
    /// input are discarded unseen: no sequence tracking, no `process`, no warnings.
    fn uses_input(&self, port: usize) -> bool {
        let _ = port;
        true
    }

    /// Called once after the last message, before the process exits.
    fn stop(&mut self) {}
}

/// One period of a source's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Periods since the pipeline epoch: the same on a restarted source.
    pub seq: u64,
    /// The nominal capture time of this period (ns since the Unix epoch).
    pub stamp_ns: u64,
    /// Periods skipped since the previous tick (a late wake-up or a restart).
    pub skipped: u64,
}

/// One received message, borrowed from shared memory for the duration of `process`.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    pub port: usize,
    pub header: &'a Header,
    pub payload: Payload<'a>,
}

#[derive(Debug, Clone, Copy)]
pub enum Payload<'a> {
    Cloud(&'a [PointXYZI]),
    Returns(&'a [LidarReturn]),
    Odometry(&'a Odometry),
    Candidates(&'a Candidates),
    TowerFix(&'a TowerFix),
    Estimate(&'a Estimate),
    GroundTruth(&'a GroundTruth),
    StageStats(&'a StageStats),
}

impl<'a> Payload<'a> {
    pub fn kind(&self) -> MsgKind {
        match self {
            Payload::Cloud(_) => MsgKind::Cloud,
            Payload::Returns(_) => MsgKind::Returns,
            Payload::Odometry(_) => MsgKind::Odometry,
            Payload::Candidates(_) => MsgKind::Candidates,
            Payload::TowerFix(_) => MsgKind::TowerFix,
            Payload::Estimate(_) => MsgKind::Estimate,
            Payload::GroundTruth(_) => MsgKind::GroundTruth,
            Payload::StageStats(_) => MsgKind::StageStats,
        }
    }

    pub fn as_cloud(&self) -> Option<&'a [PointXYZI]> {
        match *self {
            Payload::Cloud(points) => Some(points),
            _ => None,
        }
    }
}
