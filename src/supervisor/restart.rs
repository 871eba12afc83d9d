//! What a stage's exit means: the end of a swap, a newcomer that failed, or a
//! crash to restart per its policy with exponential back-off.

use std::process::ExitStatus;
use std::time::{Duration, Instant};

use pylonloc_common::control::{Response, SwapReport};
use pylonloc_common::runtime as rt;

use super::{describe, log, Supervisor};
use crate::launch_file::RestartPolicy;

/// A stage that ran this long without failing starts its back-off from scratch.
const STABLE_RUN: Duration = Duration::from_secs(10);

impl Supervisor {
    pub(super) fn on_exit(&mut self, index: usize, generation: u32, status: ExitStatus) {
        let s = &mut self.stages[index];
        if let Some(pos) = s
            .retiring
            .iter()
            .position(|r| r.proc.generation == generation)
        {
            let r = s.retiring.remove(pos);
            if let Some(reply) = r.reply {
                let _ = reply.send(Response::Swapped(SwapReport {
                    stage: s.spec.name.clone(),
                    old_pid: r.proc.pid,
                    new_pid: r.successor,
                    overlap_ms: r.overlap_from.elapsed().as_secs_f64() * 1000.0,
                }));
            }
            return;
        }
        if s.pending
            .as_ref()
            .is_some_and(|p| p.proc.generation == generation)
        {
            let p = s.pending.take().expect("checked above");
            let _ = p.reply.send(Response::Error(format!(
                "the new `{}` exited ({}) before it was ready; the old one keeps running",
                s.spec.name,
                describe(status)
            )));
            return;
        }
        let Some(current) = s.current.filter(|p| p.generation == generation) else {
            return;
        };
        s.current = None;
        s.ready = false;
        log(&format!(
            "`{}` (pid {}) exited: {}",
            s.spec.name,
            current.pid,
            describe(status)
        ));
        if current.started.elapsed() >= STABLE_RUN {
            s.consecutive_failures = 0;
        }
        if status.code() == Some(i32::from(rt::EXIT_CONFIG)) {
            log(&format!(
                "`{}` rejected its configuration: not restarting it",
                s.spec.name
            ));
            s.failed = true;
            return;
        }
        let restart = match s.spec.restart.policy {
            _ if s.spec.ends_run && status.success() => false,
            RestartPolicy::Never => false,
            RestartPolicy::OnFailure => !status.success(),
            RestartPolicy::Always => true,
        };
        if restart {
            self.schedule_restart(index, !status.success());
        } else {
            s.exited_cleanly = status.success();
            s.failed = !status.success();
        }
    }

    pub(super) fn schedule_restart(&mut self, index: usize, failure: bool) {
        let s = &mut self.stages[index];
        let policy = &s.spec.restart;
        if s.restarts >= policy.max_restarts || policy.policy == RestartPolicy::Never {
            log(&format!(
                "`{}` failed for good after {} restart(s)",
                s.spec.name, s.restarts
            ));
            s.failed = true;
            return;
        }
        let backoff = policy
            .backoff_ms
            .saturating_mul(1u64 << s.consecutive_failures.min(16))
            .min(policy.max_backoff_ms.max(policy.backoff_ms));
        if failure {
            s.consecutive_failures += 1;
        }
        s.restart_at = Some(Instant::now() + Duration::from_millis(backoff));
    }
}
