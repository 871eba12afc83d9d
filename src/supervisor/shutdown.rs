//! Stopping the pipeline: stages in reverse start order, each given its stop
//! timeout, and their final reports taken into the run's outcome.

use std::os::unix::process::ExitStatusExt;
use std::time::{Duration, Instant};

use pylonloc_common::control::Response;

use super::stage::Proc;
use super::{describe, kill, log, Event, Outcome, Supervisor};

impl Supervisor {
    /// Stops stages in reverse start order: SIGTERM, then SIGKILL after the timeout.
    pub(super) fn shutdown(mut self) -> Outcome {
        self.poll_stats();
        let mut last_status = self.status();
        let timeout = Duration::from_millis(self.file.pipeline.stop_timeout_ms);
        for index in (0..self.stages.len()).rev() {
            let s = &mut self.stages[index];
            s.restart_at = None;
            let procs: Vec<Proc> = s
                .current
                .iter()
                .chain(s.pending.as_ref().map(|p| &p.proc))
                .chain(s.retiring.iter().map(|r| &r.proc))
                .copied()
                .collect();
            let alive: Vec<u32> = procs.iter().map(|p| p.pid).collect();
            let generations: Vec<u32> = procs.iter().map(|p| p.generation).collect();
            for &pid in &alive {
                kill(pid, libc::SIGTERM);
            }
            let deadline = Instant::now() + timeout;
            let mut waiting = generations;
            while !waiting.is_empty() {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    for &pid in &alive {
                        kill(pid, libc::SIGKILL);
                    }
                    log(&format!(
                        "`{}` ignored SIGTERM for {timeout:?}: killed",
                        self.stages[index].spec.name
                    ));
                    // The wait threads still report the exits; give them a moment.
                    let grace = Instant::now() + Duration::from_secs(2);
                    while !waiting.is_empty() && Instant::now() < grace {
                        if let Ok(Event::Exited {
                            stage, generation, ..
                        }) = self.rx.recv_timeout(Duration::from_millis(50))
                        {
                            if stage == index {
                                waiting.retain(|g| *g != generation);
                            }
                        }
                    }
                    break;
                }
                match self.rx.recv_timeout(left) {
                    Ok(Event::Exited {
                        stage,
                        generation,
                        status,
                    }) => {
                        if stage == index {
                            waiting.retain(|g| *g != generation);
                        }
                        let s = &self.stages[stage];
                        if !status.success()
                            && status.signal() != Some(libc::SIGTERM)
                            && s.current.is_some_and(|p| p.generation == generation)
                        {
                            log(&format!(
                                "`{}` exited with {} while stopping",
                                s.spec.name,
                                describe(status)
                            ));
                        }
                    }
                    Ok(Event::Control((_, reply))) => {
                        let _ = reply.send(Response::Error("the pipeline is stopping".into()));
                    }
                    Ok(_) => {}
                    Err(_) => {}
                }
            }
            let s = &mut self.stages[index];
            s.current = None;
            s.pending = None;
            s.retiring.clear();
            self.poll_stats();
        }
        // Final reports arrive as each stage exits; take them into the summary.
        for (status, s) in last_status.stages.iter_mut().zip(&self.stages) {
            if let Some(pid) = status.pid.or(s.last_pid) {
                status.stats = s.stats.get(&pid).copied().or(status.stats);
            }
            status.totals = s.totals();
        }
        last_status.uptime_s = self.started.elapsed().as_secs_f64();
        let failed = self
            .stages
            .iter()
            .filter(|s| s.failed)
            .map(|s| s.spec.name.clone())
            .collect();
        Outcome {
            status: last_status,
            failed,
        }
    }
}
