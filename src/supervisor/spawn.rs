//! Starting a stage's process: its environment from the launch file, its CPUs
//! and scheduling before exec, its own process group, and the threads that relay
//! its output and report its exit.

use std::io::{BufRead, BufReader};
use std::os::fd::AsRawFd;
use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use pylonloc_common::msg::CLOUD_CAPACITY;
use pylonloc_common::runtime::{self as rt, StageEnv, FINISHED_MARKER, READY_MARKER};

use super::stage::Proc;
use super::{log, stats_topic, Event, Supervisor};
use crate::launch_file::StageSpec;

impl Supervisor {
    pub(super) fn start(&mut self, index: usize) {
        let spec = self.stages[index].spec.clone();
        match self.spawn(index, &spec) {
            Ok(proc) => {
                let s = &mut self.stages[index];
                s.last_pid = Some(proc.pid);
                s.current = Some(proc);
                s.heartbeat = None;
                s.ready = false;
                s.exited_cleanly = false;
            }
            Err(e) => {
                log(&format!(
                    "cannot start `{}` ({}): {e}",
                    spec.name,
                    spec.executable.display()
                ));
                self.schedule_restart(index, false);
            }
        }
    }

    /// What the stage's process is told: who it is, where its topics are, and how
    /// this start differs from others (its restarts, the start gate).
    fn stage_env(&self, index: usize, spec: &StageSpec) -> std::io::Result<StageEnv> {
        let ports = |map: &indexmap::IndexMap<String, String>| {
            map.iter()
                .map(|(port, topic)| (port.clone(), self.file.topics[topic].service.clone()))
                .collect()
        };
        let capacities = spec
            .outputs
            .iter()
            .map(|(port, topic)| (port, &self.file.topics[topic]))
            .filter(|(_, t)| t.kind.is_slice() && t.capacity != CLOUD_CAPACITY)
            .map(|(port, t)| (port.clone(), t.capacity.to_string()))
            .collect();
        // Stage names by id, so trace entries can be named downstream.
        let mut ids: Vec<(u32, &str)> = self
            .stages
            .iter()
            .map(|s| (s.spec.id, s.spec.name.as_str()))
            .collect();
        ids.sort();
        let restarts = self.stages[index].restarts;
        Ok(StageEnv {
            name: spec.name.clone(),
            id: spec.id,
            domain: self.domain.clone(),
            params: toml::to_string(&spec.params).map_err(std::io::Error::other)?,
            inputs: ports(&spec.inputs),
            outputs: ports(&spec.outputs),
            capacities,
            spin: Duration::from_micros(spec.spin_us),
            epoch_ns: self.epoch_ns,
            deadline: Duration::from_millis(spec.deadline_ms),
            restarts,
            stats_topic: stats_topic(&self.file, spec),
            results: Some(self.out_dir.clone()),
            stage_names: ids.into_iter().map(|(_, n)| n.to_owned()).collect(),
            watermarks_fd: Some(self.stages[index].watermarks.as_raw_fd()),
            // Only the first start waits; a restart joins a running pipeline.
            start_gate: !self.gate.is_open() && restarts == 0,
        })
    }

    pub(super) fn spawn(&mut self, index: usize, spec: &StageSpec) -> std::io::Result<Proc> {
        let generation = self.next_generation;
        self.next_generation += 1;
        let env = self.stage_env(index, spec)?;
        let watermarks = self.stages[index].watermarks.as_raw_fd();
        let mut command = Command::new(&spec.executable);
        command.args(&spec.args).envs(&spec.env);
        env.apply_to(&mut command);
        command
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        let launcher = std::process::id() as libc::pid_t;
        let placement = spec.placement.prepare();
        // SAFETY: only async-signal-safe calls between fork and exec.
        unsafe {
            command.pre_exec(move || {
                // Its CPUs and scheduling before its first instruction; a refusal
                // here (checked at launch, so rare) fails the spawn with its errno.
                placement.apply()?;
                // Own process group: Ctrl-C reaches the launcher only, which then stops
                // the stages in reverse order.
                libc::setpgid(0, 0);
                // A stage must not outlive its launcher (even one killed with SIGKILL).
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                if libc::getppid() != launcher {
                    libc::_exit(1);
                }
                rt::inherit_watermark_page(watermarks)
            });
        }
        let mut child = command.spawn()?;
        let pid = child.id();
        let name = spec.name.clone();
        if let Some(stdout) = child.stdout.take() {
            let (tx, name) = (self.tx.clone(), name.clone());
            std::thread::spawn(move || {
                for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                    if line == READY_MARKER {
                        let _ = tx.send(Event::Ready {
                            stage: index,
                            generation,
                        });
                    } else if line == FINISHED_MARKER {
                        let _ = tx.send(Event::Finished { stage: index });
                    } else {
                        println!("[{name}] {line}");
                    }
                }
            });
        }
        if let Some(stderr) = child.stderr.take() {
            let name = name.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                    crate::progress::eprint_line(&format!("[{name}] {line}"));
                }
            });
        }
        let tx = self.tx.clone();
        std::thread::spawn(move || {
            if let Ok(status) = child.wait() {
                let _ = tx.send(Event::Exited {
                    stage: index,
                    generation,
                    status,
                });
            }
        });
        log(&format!("started `{}` pid {pid}", spec.name));
        Ok(Proc {
            generation,
            pid,
            started: Instant::now(),
        })
    }
}
