//! Swapping a stage's process, make before break: the newcomer runs beside the
//! old one until it has handled a message, only then is the old one stopped.

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use pylonloc_common::control::Response;

use super::stage::Proc;
use super::{kill, log, Supervisor};
use crate::launch_file::{set_param, StageSpec};

/// How long a swapped-in stage gets to handle its first message.
pub(super) const SWAP_READY_TIMEOUT: Duration = Duration::from_secs(15);

pub(super) struct PendingSwap {
    pub(super) proc: Proc,
    pub(super) spec: StageSpec,
    pub(super) reply: mpsc::Sender<Response>,
    pub(super) deadline: Instant,
}

pub(super) struct Retiring {
    pub(super) proc: Proc,
    pub(super) successor: u32,
    pub(super) overlap_from: Instant,
    pub(super) reply: Option<mpsc::Sender<Response>>,
    pub(super) kill_at: Instant,
}

impl Supervisor {
    pub(super) fn begin_swap(
        &mut self,
        name: &str,
        exec: Option<String>,
        set: &[String],
        reply: mpsc::Sender<Response>,
    ) {
        let Some(index) = self.stages.iter().position(|s| s.spec.name == name) else {
            let known: Vec<_> = self.stages.iter().map(|s| s.spec.name.clone()).collect();
            let _ = reply.send(Response::Error(format!(
                "unknown stage `{name}` (stages: {known:?})"
            )));
            return;
        };
        let s = &self.stages[index];
        if s.pending.is_some() || s.current.is_none() {
            let _ = reply.send(Response::Error(format!(
                "`{name}` is {}; swap it once it runs",
                s.state()
            )));
            return;
        }
        let mut spec = s.spec.clone();
        if let Some(exec) = exec {
            let path = PathBuf::from(&exec);
            if !path.is_file() {
                let _ = reply.send(Response::Error(format!("--exec {exec}: no such file")));
                return;
            }
            spec.executable = path;
        }
        for kv in set {
            let result = kv
                .split_once('=')
                .ok_or_else(|| "expected KEY=VALUE".to_owned())
                .and_then(|(k, v)| set_param(&mut spec.params, k, v));
            if let Err(e) = result {
                let _ = reply.send(Response::Error(format!("--set {kv}: {e}")));
                return;
            }
        }
        match self.spawn(index, &spec) {
            Ok(proc) => {
                log(&format!("swapping `{name}`: new pid {} starting", proc.pid));
                self.stages[index].pending = Some(PendingSwap {
                    proc,
                    spec,
                    reply,
                    deadline: Instant::now() + SWAP_READY_TIMEOUT,
                });
            }
            Err(e) => {
                let _ = reply.send(Response::Error(format!(
                    "cannot start {}: {e}",
                    spec.executable.display()
                )));
            }
        }
    }

    pub(super) fn on_ready(&mut self, index: usize, generation: u32) {
        let s = &mut self.stages[index];
        if s.current.is_some_and(|p| p.generation == generation) {
            s.ready = true;
            return;
        }
        if s.pending
            .as_ref()
            .is_none_or(|p| p.proc.generation != generation)
        {
            return;
        }
        // Make before break: the newcomer has handled a message, so it is connected
        // both ways; only now is the old process asked to stop.
        let pending = s.pending.take().expect("checked above");
        let now = Instant::now();
        s.last_pid = Some(pending.proc.pid);
        if let Some(old) = s.current.replace(pending.proc) {
            log(&format!(
                "`{}`: pid {} is ready, stopping pid {}",
                s.spec.name, pending.proc.pid, old.pid
            ));
            kill(old.pid, libc::SIGTERM);
            s.retiring.push(Retiring {
                proc: old,
                successor: pending.proc.pid,
                overlap_from: pending.proc.started,
                reply: Some(pending.reply),
                kill_at: now + Duration::from_millis(self.file.pipeline.stop_timeout_ms),
            });
        }
        s.spec = pending.spec;
        s.ready = true;
        s.heartbeat = Some(now);
        s.swaps += 1;
        s.consecutive_failures = 0;
    }
}
