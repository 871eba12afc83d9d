//! Watching running stages: their statistics (each one a heartbeat), the scans
//! they lose, and killing a process whose heartbeat stopped.

use std::time::{Duration, Instant};

use pylonloc_common::runtime as rt;

use super::{kill, log, Supervisor};

/// How long a new process may take before its first heartbeat (loading models,
/// building the scene) on top of its `liveness_ms`.
const STARTUP_GRACE: Duration = Duration::from_secs(30);
/// At most one warning per stage this often about the scans it lost, so a
/// starved pipeline says so in the launcher's log without flooding it.
const GAP_WARNING_INTERVAL: Duration = Duration::from_secs(10);

impl Supervisor {
    pub(super) fn poll_stats(&mut self) {
        for s in &mut self.stages {
            while let Ok(Some(stats)) = s.stats_reader.receive(|_, payload| match payload {
                rt::Payload::StageStats(stats) => Some(*stats),
                _ => None,
            }) {
                if let Some(stats) = stats {
                    if s.current.is_some_and(|p| p.pid == stats.pid) {
                        s.heartbeat = Some(Instant::now());
                    }
                    s.stats.insert(stats.pid, stats);
                }
            }
        }
    }

    /// The real-time pipeline drops a scan rather than queue it when a stage falls
    /// behind (CPU starvation, a hung or restarting stage upstream): the run goes on,
    /// but whoever watches the launcher must learn that scans are being lost.
    pub(super) fn warn_of_gaps(&mut self, now: Instant) {
        for s in &mut self.stages {
            let (last, warned) = s.gap_warning.map_or((None, 0), |(at, g)| (Some(at), g));
            if last.is_some_and(|at| now < at + GAP_WARNING_INTERVAL) {
                continue;
            }
            let gaps = s.totals().gaps;
            if gaps <= warned {
                continue;
            }
            log(&format!(
                "`{}` lost {} input scan(s){} (sequence gaps: dropped upstream, or overwritten in its full queue while it fell behind); `pylonloc status` counts them per stage",
                s.spec.name,
                gaps - warned,
                last.map_or(String::new(), |at| format!(
                    " in the last {:.0} s",
                    now.duration_since(at).as_secs_f64()
                )),
            ));
            s.gap_warning = Some((now, gaps));
        }
    }

    /// A process whose heartbeat stopped is stopped, deadlocked or stuck in its work:
    /// kill it, and its exit restarts it per policy like any crash.
    pub(super) fn kill_hung(&mut self, now: Instant) {
        for s in &mut self.stages {
            let (Some(proc), liveness_ms) = (s.current, s.spec.liveness_ms) else {
                continue;
            };
            if liveness_ms == 0 || s.pending.is_some() || s.hung_pid == Some(proc.pid) {
                continue;
            }
            let liveness = Duration::from_millis(liveness_ms);
            let due = match s.heartbeat {
                Some(beat) => beat + liveness,
                None => proc.started + STARTUP_GRACE + liveness,
            };
            if now < due {
                continue;
            }
            let silent = now.duration_since(s.heartbeat.unwrap_or(proc.started));
            log(&format!(
                "`{}` (pid {}) is hung: no heartbeat for {:.1} s (liveness_ms = {liveness_ms}); killing it",
                s.spec.name,
                proc.pid,
                silent.as_secs_f64()
            ));
            kill(proc.pid, libc::SIGKILL);
            s.hangs += 1;
            // Its exit (reaped by its waiter) restarts it.
            s.hung_pid = Some(proc.pid);
        }
    }
}
