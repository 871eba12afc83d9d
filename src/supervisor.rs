//! Runs the stages of a launch file as child processes: starts them in order,
//! restarts them per policy, swaps one make-before-break, and stops them in
//! reverse order. All IPC setup it needs comes from `pylonloc_common`.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::os::fd::{AsRawFd, OwnedFd};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::PathBuf;
use std::process::{Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use pylonloc_common::clock::realtime_ns;
use pylonloc_common::domain::{Domain, DOMAIN_ENV};
use pylonloc_common::msg::{MsgKind, StageStats, CLOUD_CAPACITY};
use pylonloc_common::runtime::{
    self as rt, create_topic, stats_topic_name, tool_node, TopicReader, FINISHED_MARKER,
    READY_MARKER,
};

use crate::launch_file::{set_param, LaunchFile, RestartPolicy, StageSpec};
use crate::shm::TopicBudget;
use pylonloc_common::control::{
    Incoming, Request, Response, StageStatus, StatusReport, SwapReport, Totals,
};

/// How long a swapped-in stage gets to handle its first message.
const SWAP_READY_TIMEOUT: Duration = Duration::from_secs(15);
/// A stage that ran this long without failing starts its back-off from scratch.
const STABLE_RUN: Duration = Duration::from_secs(10);
const POLL: Duration = Duration::from_millis(250);
/// How long a new process may take before its first heartbeat (loading models,
/// building the scene) on top of its `liveness_ms`.
const STARTUP_GRACE: Duration = Duration::from_secs(30);
/// How long the pipeline runs on after a stage with `ends_run` finished.
/// How long the first start waits for every stage's ports before going on anyway.
const GATE_TIMEOUT: Duration = Duration::from_secs(10);
const GATE_POLL: Duration = Duration::from_millis(10);
const DRAIN: Duration = Duration::from_millis(1000);
/// At most one warning per stage this often about the scans it lost, so a
/// starved pipeline says so in the launcher's log without flooding it.
const GAP_WARNING_INTERVAL: Duration = Duration::from_secs(10);

enum Event {
    Exited {
        stage: usize,
        generation: u32,
        status: ExitStatus,
    },
    Ready {
        stage: usize,
        generation: u32,
    },
    Finished {
        stage: usize,
    },
    Control(Incoming),
    Stop(&'static str),
}

#[derive(Debug, Clone, Copy)]
struct Proc {
    generation: u32,
    pid: u32,
    started: Instant,
}

struct PendingSwap {
    proc: Proc,
    spec: StageSpec,
    reply: mpsc::Sender<Response>,
    deadline: Instant,
}

struct Retiring {
    proc: Proc,
    successor: u32,
    overlap_from: Instant,
    reply: Option<mpsc::Sender<Response>>,
    kill_at: Instant,
}

struct StageProc {
    spec: StageSpec,
    current: Option<Proc>,
    ready: bool,
    pending: Option<PendingSwap>,
    retiring: Vec<Retiring>,
    restarts: u32,
    consecutive_failures: u32,
    restart_at: Option<Instant>,
    failed: bool,
    exited_cleanly: bool,
    swaps: u32,
    /// Processes killed for sending no heartbeat within `liveness_ms`.
    hangs: u32,
    /// When the current process last sent its statistics (its heartbeat).
    heartbeat: Option<Instant>,
    /// The process already killed as hung, waiting to be reaped.
    hung_pid: Option<u32>,
    /// Latest report of each process this stage has had.
    stats: BTreeMap<u32, StageStats>,
    /// What the stage's processes have published, kept across restarts and swaps.
    watermarks: OwnedFd,
    /// The most recent process, kept after it exits so its final report stays shown.
    last_pid: Option<u32>,
    stats_reader: TopicReader,
    /// When the last warning of lost scans was logged, and the gaps it covered.
    gap_warning: Option<(Instant, u64)>,
}

impl StageProc {
    fn state(&self) -> &'static str {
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

    fn totals(&self) -> Totals {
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

    fn status(&self) -> StageStatus {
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

pub struct Outcome {
    pub status: StatusReport,
    /// Stages that stopped for good (crashed past their restart limit, or failed to start).
    pub failed: Vec<String>,
}

pub struct Supervisor {
    file: LaunchFile,
    domain: Domain,
    epoch_ns: u64,
    out_dir: PathBuf,
    stages: Vec<StageProc>,
    tx: mpsc::Sender<Event>,
    rx: mpsc::Receiver<Event>,
    next_generation: u32,
    started: Instant,
    // Held so the services outlive the stages (restarts and swaps reconnect to them).
    _services: Vec<(
        rt::TopicFactory,
        iceoryx2::service::port_factory::event::PortFactory<iceoryx2::prelude::ipc::Service>,
    )>,
    /// Service name and declared ports of each of `_services`, for the start gate.
    expected: Vec<(String, rt::Expected)>,
    gate: rt::StartGate,
    _node: iceoryx2::prelude::Node<iceoryx2::prelude::ipc::Service>,
}

impl Supervisor {
    /// Creates every service up front, so a missing or incompatible one fails here.
    pub fn new(
        file: LaunchFile,
        domain: Domain,
        budget: &[TopicBudget],
        out_dir: PathBuf,
    ) -> Result<Self, String> {
        let cleaned = rt::remove_stale_resources(&domain);
        if cleaned > 0 {
            log(&format!(
                "removed the resources of {cleaned} dead process(es) of an earlier run"
            ));
        }
        let node = tool_node(&domain, "pylonloc-launcher").map_err(|e| e.to_string())?;
        let mut services = Vec::new();
        let gate = rt::StartGate::create(&node, file.stages.len()).map_err(|e| e.to_string())?;
        for topic in budget {
            services.push(
                create_topic(&node, &topic.service, topic.kind, &topic.qos)
                    .map_err(|e| e.to_string())?,
            );
        }
        let mut stages = Vec::new();
        for spec in &file.stages {
            let stats_reader =
                TopicReader::open(&node, &stats_topic(&file, spec), MsgKind::StageStats)
                    .map_err(|e| e.to_string())?;
            stages.push(StageProc {
                spec: spec.clone(),
                current: None,
                ready: false,
                pending: None,
                retiring: Vec::new(),
                restarts: 0,
                consecutive_failures: 0,
                restart_at: None,
                failed: false,
                exited_cleanly: false,
                swaps: 0,
                hangs: 0,
                heartbeat: None,
                hung_pid: None,
                stats: BTreeMap::new(),
                last_pid: None,
                stats_reader,
                gap_warning: None,
                watermarks: rt::create_watermark_page(&spec.name)
                    .map_err(|e| format!("stage `{}`: its watermark page: {e}", spec.name))?,
            });
        }
        let (tx, rx) = mpsc::channel();
        Ok(Self {
            file,
            domain,
            epoch_ns: realtime_ns(),
            out_dir,
            stages,
            tx,
            rx,
            next_generation: 0,
            started: Instant::now(),
            _services: services,
            expected: budget
                .iter()
                .map(|t| (t.service.clone(), t.expected))
                .collect(),
            gate,
            _node: node,
        })
    }

    pub fn control_sender(&self) -> impl Fn(Incoming) + Send + 'static {
        let tx = self.tx.clone();
        move |incoming| {
            let _ = tx.send(Event::Control(incoming));
        }
    }

    pub fn stop_sender(&self) -> impl Fn() + Send + 'static {
        let tx = self.tx.clone();
        move || {
            let _ = tx.send(Event::Stop("signal"));
        }
    }

    /// Runs until a stop signal or `duration`, then stops every stage.
    pub fn run(mut self, duration: Option<Duration>) -> Outcome {
        for i in 0..self.stages.len() {
            self.start(i);
        }
        let mut end = duration.map(|d| Instant::now() + d);
        let gate_deadline = Instant::now() + GATE_TIMEOUT;
        loop {
            let now = Instant::now();
            if !self.gate.is_open() {
                self.try_open_gate(now >= gate_deadline);
            }
            if end.is_some_and(|end| now >= end) {
                log("the run is over");
                break;
            }
            let mut wake = now + POLL;
            for s in &self.stages {
                wake = wake.min(s.restart_at.unwrap_or(wake));
            }
            wake = wake.min(end.unwrap_or(wake));
            if !self.gate.is_open() {
                wake = wake.min(now + GATE_POLL);
            }
            match self.rx.recv_timeout(wake.saturating_duration_since(now)) {
                Ok(Event::Stop(why)) => {
                    log(&format!("stopping ({why})"));
                    break;
                }
                Ok(Event::Finished { stage }) if self.stages[stage].spec.ends_run => {
                    log(&format!(
                        "`{}` finished: ending the run once the last messages are through",
                        self.stages[stage].spec.name
                    ));
                    // Downstream stages still hold the last scan: let it through.
                    let drain = Instant::now() + DRAIN;
                    end = Some(end.map_or(drain, |e| e.min(drain)));
                }
                Ok(event) => self.handle(event),
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            self.housekeeping();
        }
        self.shutdown()
    }

    /// Opens the start gate once every port the launch file declares is connected,
    /// or at `timeout` with the topics still short of ports named.
    fn try_open_gate(&mut self, timeout: bool) {
        let missing = rt::StartGate::missing(
            self.expected
                .iter()
                .zip(&self._services)
                .map(|((name, expected), (factory, _))| (name.as_str(), factory, *expected)),
        );
        if !missing.is_empty() && !timeout {
            return;
        }
        let waited = self.started.elapsed().as_millis();
        if missing.is_empty() {
            log(&format!(
                "all {} stages connected after {waited} ms: starting",
                self.stages.len()
            ));
        } else {
            log(&format!(
                "starting after {waited} ms without waiting longer for {}",
                missing.join(", ")
            ));
        }
        if let Err(e) = self.gate.open() {
            log(&e.to_string());
        }
    }

    fn handle(&mut self, event: Event) {
        match event {
            Event::Exited {
                stage,
                generation,
                status,
            } => self.on_exit(stage, generation, status),
            Event::Ready { stage, generation } => self.on_ready(stage, generation),
            Event::Control((request, reply)) => match request {
                Request::Status => {
                    let _ = reply.send(Response::Status(self.status()));
                }
                Request::Swap { stage, exec, set } => self.begin_swap(&stage, exec, &set, reply),
            },
            Event::Stop(_) | Event::Finished { .. } => {}
        }
    }

    /// Restarts that are due, swaps that timed out, retiring stages that overstay, statistics.
    fn housekeeping(&mut self) {
        let now = Instant::now();
        for i in 0..self.stages.len() {
            if self.stages[i].restart_at.is_some_and(|t| now >= t) {
                self.stages[i].restart_at = None;
                self.stages[i].restarts += 1;
                log(&format!(
                    "restarting `{}` (restart {})",
                    self.stages[i].spec.name, self.stages[i].restarts
                ));
                self.start(i);
            }
            let s = &mut self.stages[i];
            if s.pending.as_ref().is_some_and(|p| now >= p.deadline) {
                let p = s.pending.take().expect("checked above");
                kill(p.proc.pid, libc::SIGKILL);
                let _ = p.reply.send(Response::Error(format!(
                    "the new `{}` (pid {}) did not handle a message within {:?}; killed it, the old one keeps running",
                    s.spec.name, p.proc.pid, SWAP_READY_TIMEOUT
                )));
            }
            for r in &s.retiring {
                if now >= r.kill_at {
                    kill(r.proc.pid, libc::SIGKILL);
                }
            }
        }
        self.poll_stats();
        self.warn_of_gaps(now);
        self.kill_hung(now);
    }

    /// The real-time pipeline drops a scan rather than queue it when a stage falls
    /// behind (CPU starvation, a hung or restarting stage upstream): the run goes on,
    /// but whoever watches the launcher must learn that scans are being lost.
    fn warn_of_gaps(&mut self, now: Instant) {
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
    fn kill_hung(&mut self, now: Instant) {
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

    fn poll_stats(&mut self) {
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

    fn start(&mut self, index: usize) {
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

    fn spawn(&mut self, index: usize, spec: &StageSpec) -> std::io::Result<Proc> {
        let generation = self.next_generation;
        self.next_generation += 1;
        let ports = |map: &indexmap::IndexMap<String, String>| {
            map.iter()
                .map(|(port, topic)| format!("{port}={}\n", self.file.topics[topic].service))
                .collect::<String>()
        };
        let capacities: String = spec
            .outputs
            .iter()
            .map(|(port, topic)| (port, &self.file.topics[topic]))
            .filter(|(_, t)| t.kind.is_slice() && t.capacity != CLOUD_CAPACITY)
            .map(|(port, t)| format!("{port}={}\n", t.capacity))
            .collect();
        let params = toml::to_string(&spec.params).map_err(std::io::Error::other)?;
        // Stage names by id, so trace entries can be named downstream.
        let mut ids: Vec<(u32, &str)> = self
            .stages
            .iter()
            .map(|s| (s.spec.id, s.spec.name.as_str()))
            .collect();
        ids.sort();
        let names: Vec<&str> = ids.into_iter().map(|(_, n)| n).collect();
        let watermarks = self.stages[index].watermarks.as_raw_fd();
        let mut command = Command::new(&spec.executable);
        command
            .args(&spec.args)
            .envs(&spec.env)
            .env(DOMAIN_ENV, self.domain.name())
            .env(rt::ENV_STAGE, &spec.name)
            .env(rt::ENV_STAGE_ID, spec.id.to_string())
            .env(rt::ENV_PARAMS, params)
            .env(rt::ENV_INPUTS, ports(&spec.inputs))
            .env(rt::ENV_OUTPUTS, ports(&spec.outputs))
            .env(rt::ENV_CAPACITIES, capacities)
            .env(rt::ENV_SPIN_US, spec.spin_us.to_string())
            .env(rt::ENV_EPOCH_NS, self.epoch_ns.to_string())
            .env(rt::ENV_DEADLINE_MS, spec.deadline_ms.to_string())
            .env(rt::ENV_RESTARTS, self.stages[index].restarts.to_string())
            .env(rt::ENV_STATS_TOPIC, stats_topic(&self.file, spec))
            .env(rt::ENV_RESULTS, &self.out_dir)
            .env(rt::ENV_STAGE_NAMES, names.join(","))
            .env(rt::ENV_WATERMARKS_FD, watermarks.to_string())
            .env(
                rt::ENV_START_GATE,
                // Only the first start waits; a restart joins a running pipeline.
                if self.gate.is_open() || self.stages[index].restarts > 0 {
                    ""
                } else {
                    "1"
                },
            )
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

    fn on_ready(&mut self, index: usize, generation: u32) {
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

    fn on_exit(&mut self, index: usize, generation: u32, status: ExitStatus) {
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

    fn schedule_restart(&mut self, index: usize, failure: bool) {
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

    fn begin_swap(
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

    fn status(&self) -> StatusReport {
        StatusReport {
            domain: self.domain.name().to_owned(),
            uptime_s: self.started.elapsed().as_secs_f64(),
            out_dir: self.out_dir.display().to_string(),
            stages: self.stages.iter().map(StageProc::status).collect(),
            topics: self.file.topics.values().map(Into::into).collect(),
        }
    }

    /// Stops stages in reverse start order: SIGTERM, then SIGKILL after the timeout.
    fn shutdown(mut self) -> Outcome {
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

fn stats_topic(file: &LaunchFile, spec: &StageSpec) -> String {
    stats_topic_name(&file.pipeline.namespace, &spec.name)
}

pub(crate) fn kill(pid: u32, signal: i32) {
    // SAFETY: plain syscall; a pid that already exited yields ESRCH, which is fine.
    unsafe {
        libc::kill(pid as libc::pid_t, signal);
    }
}

fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exit code {code}"),
        (_, Some(signal)) => format!("killed by signal {signal}"),
        _ => "unknown status".into(),
    }
}

pub fn log(message: &str) {
    crate::progress::eprint_line(&format!("[pylonloc] {message}"));
}
