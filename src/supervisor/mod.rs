//! Runs the stages of a launch file as child processes: starts them in order,
//! restarts them per policy, swaps one make-before-break, and stops them in
//! reverse order. All IPC setup it needs comes from `pylonloc_common`. This file
//! is the event loop; each kind of event has its room beside it.

mod health;
mod restart;
mod shutdown;
mod spawn;
mod stage;
mod swap;

use std::collections::BTreeMap;
use std::os::unix::process::ExitStatusExt;
use std::path::PathBuf;
use std::process::ExitStatus;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use pylonloc_common::clock::realtime_ns;
use pylonloc_common::control::{Incoming, Request, Response, StatusReport};
use pylonloc_common::domain::Domain;
use pylonloc_common::msg::MsgKind;
use pylonloc_common::runtime::{
    self as rt, create_topic, stats_topic_name, tool_node, TopicReader,
};

use crate::launch_file::{LaunchFile, StageSpec};
use crate::shm::TopicBudget;
use stage::StageProc;
use swap::SWAP_READY_TIMEOUT;

const POLL: Duration = Duration::from_millis(250);
/// How long the first start waits for every stage's ports before going on anyway.
const GATE_TIMEOUT: Duration = Duration::from_secs(10);
const GATE_POLL: Duration = Duration::from_millis(10);
/// How long the pipeline runs on after a stage with `ends_run` finished.
const DRAIN: Duration = Duration::from_millis(1000);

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

    fn status(&self) -> StatusReport {
        StatusReport {
            domain: self.domain.name().to_owned(),
            uptime_s: self.started.elapsed().as_secs_f64(),
            out_dir: self.out_dir.display().to_string(),
            stages: self.stages.iter().map(StageProc::status).collect(),
            topics: self.file.topics.values().map(Into::into).collect(),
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
