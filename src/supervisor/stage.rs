//! One stage of the launch file as the supervisor keeps it: its processes (the
//! current one, a swap's newcomer, the ones retiring), its restart count and
//! back-off, its heartbeat and the reports of every process it has had.

use std::collections::BTreeMap;
use std::os::fd::OwnedFd;
use std::time::Instant;

use pylonloc_common::control::{StageStatus, Totals};
use pylonloc_common::msg::StageStats;
use pylonloc_common::runtime::TopicReader;

use super::swap::{PendingSwap, Retiring};
use crate::launch_file::StageSpec;

#[derive(Debug, Clone, Copy)]
pub(super) struct Proc {
    pub(super) generation: u32,
    pub(super) pid: u32,
    pub(super) started: Instant,
}

pub(super) struct StageProc {
    pub(super) spec: StageSpec,
    pub(super) current: Option<Proc>,
    pub(super) ready: bool,
    pub(super) pending: Option<PendingSwap>,
    pub(super) retiring: Vec<Retiring>,
    pub(super) restarts: u32,
    pub(super) consecutive_failures: u32,
    pub(super) restart_at: Option<Instant>,
    pub(super) failed: bool,
    pub(super) exited_cleanly: bool,
    pub(super) swaps: u32,
    /// Processes killed for sending no heartbeat within `liveness_ms`.
    pub(super) hangs: u32,
    /// When the current process last sent its statistics (its heartbeat).
    pub(super) heartbeat: Option<Instant>,
    /// The process already killed as hung, waiting to be reaped.
    pub(super) hung_pid: Option<u32>,
    /// Latest report of each process this stage has had.
    pub(super) stats: BTreeMap<u32, StageStats>,
    /// What the stage's processes have published, kept across restarts and swaps.
    pub(super) watermarks: OwnedFd,
    /// The most recent process, kept after it exits so its final report stays shown.
    pub(super) last_pid: Option<u32>,
    pub(super) stats_reader: TopicReader,
    /// When the last warning of lost scans was logged, and the gaps it covered.
    pub(super) gap_warning: Option<(Instant, u64)>,
}

impl StageProc {
    pub(super) fn state(&self) -> &'static str {
        match (&self.current, self.ready) {
            _ if self.failed => "failed",
            _ if self.pending.is_some() => "swapping",
            (Some(_), true) => "running",
            (Some(_), false) => "starting",
            (None, _) if self.restart_at.is_some() => "restarting",
            (None, _) if self.exited_cleanly => "exited",
            (None, _) => "stopped",
        }
    }

    pub(super) fn totals(&self) -> Totals {
        self.stats.values().fold(Totals::default(), |mut t, s| {
            t.received += s.received;
            t.published += s.published;
            t.gaps += s.gaps;
            t.late_ticks += s.late_ticks;
            t.duplicates += s.duplicates;
            t.errors += s.errors;
            t.deadline_misses += s.deadline_misses;
            t
        })
    }

    pub(super) fn status(&self) -> StageStatus {
        let pid = self.current.map(|p| p.pid);
        StageStatus {
            name: self.spec.name.clone(),
            id: self.spec.id,
            pid,
            state: self.state().to_owned(),
            restarts: self.restarts,
            swaps: self.swaps,
            hangs: self.hangs,
            placement: pid.and_then(crate::sched::describe).unwrap_or_default(),
            // A stage that exited for good keeps showing its last process's final
            // report; one waiting for a restart shows none until the new one reports.
            stats: pid
                .or(self.last_pid.filter(|_| self.restart_at.is_none()))
                .and_then(|pid| self.stats.get(&pid).copied()),
            totals: self.totals(),
        }
    }
}
