//! The event loop every stage process runs.

use std::cell::Cell;
use std::io::Write;
use std::process::ExitCode;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::waitset::{WaitSetGuard, WaitSetRunError, WaitSetRunResult};

use super::gate::GateListener;
use super::outputs::Outputs;
use super::ports::{FixedMessage, InPort, OutPort};
use super::seq::SeqTracker;
use super::services::{listener, notifier, open_event, Ipc};
use super::source_clock::SourceClock;
use super::stage::{Input, Stage, Tick};
use super::stats::Percentiles;
use super::usage;
use super::watermark::Watermarks;
use super::{RuntimeError, StageEnv, StageError, StagePorts};
use crate::clock::{monotonic_ns, realtime_ns};
use crate::msg::{Header, MsgKind, StageStats};

/// Printed on stdout once a stage has handled its first message: from then on it
/// is connected both ways. The launcher waits for it before retiring a swapped stage.
pub const READY_MARKER: &str = "\u{1}pylonloc:ready";
/// Printed on stdout by a stage that finished its work (see `Outputs::finish`).
pub const FINISHED_MARKER: &str = "\u{1}pylonloc:finished";
/// Printed on stdout by a stage in check mode whose configuration is valid.
pub const CHECK_OK_MARKER: &str = "\u{1}pylonloc:check-ok";

const STATS_PERIOD: Duration = Duration::from_secs(1);

/// `main` of a stage binary: logging, run, exit code.
pub fn run_main<S: Stage>(default_name: &str) -> ExitCode {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .with_ansi(false)
        .with_target(false)
        .without_time()
        .try_init();
    match run::<S>(default_name) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            match e {
                RuntimeError::Env { .. }
                | RuntimeError::Params { .. }
                | RuntimeError::Domain(_) => ExitCode::from(super::env::EXIT_CONFIG),
                RuntimeError::Stage {
                    source: StageError::InvalidParam { .. } | StageError::Invalid(_),
                    ..
                } => ExitCode::from(super::env::EXIT_CONFIG),
                _ => ExitCode::FAILURE,
            }
        }
    }
}

/// Runs `S` until SIGTERM/SIGINT. Returns an error only when the stage cannot start.
pub fn run<S: Stage>(default_name: &str) -> Result<(), RuntimeError> {
    let env = StageEnv::from_env(default_name)?;
    let wiring = env.ports::<S>()?;
    let params = env.params::<S>()?;
    let mut stage = S::new(params).map_err(|source| RuntimeError::Stage {
        stage: env.name.clone(),
        source,
    })?;
    if std::env::var_os(super::ENV_CHECK).is_some() {
        println!("{CHECK_OK_MARKER}");
        return Ok(());
    }
    let node = open_node(&env)?;
    // Before any port, so the launcher cannot see this stage connected and open the
    // gate before it listens.
    let gate = env
        .start_gate
        .then(|| GateListener::open(&node))
        .transpose()?;
    let ports = Ports::open::<S>(&node, &env, &wiring)?;
    let device = device_of(&stage)?;
    let waitset = WaitSetBuilder::new()
        .create::<Ipc>()
        .map_err(|e| RuntimeError::ipc("create waitset", e))?;
    let wakeups = Wakeups::attach(&waitset, &ports.listeners, device.as_ref(), |i| {
        stage.deadline(i).unwrap_or(env.deadline)
    })?;
    let mut state = LoopState {
        env: &env,
        wiring: &wiring,
        trackers: vec![SeqTracker::default(); ports.inputs.len()],
        silent: vec![false; ports.inputs.len()],
        ports: &ports.outputs,
        notifiers: &ports.notifiers,
        stats: StatsState::default(),
        ready: false,
        finished: false,
        watermarks: Watermarks::from_env()?,
        repeats: Cell::new(0),
    };
    tracing::info!(
        "stage `{}` (id {}) up in domain `{}`: inputs {:?}, outputs {:?}",
        env.name,
        env.id,
        env.domain.name(),
        wiring.inputs,
        wiring.outputs
    );
    if let Some(gate) = gate {
        if !gate.wait(&node, &env.name) {
            stage.stop();
            return Ok(());
        }
    }
    if device.is_some() {
        // A device source is ready once it listens; its sensor may not be sending yet.
        state.mark_ready();
    }
    state.serve(&mut stage, &ports, &waitset, &wakeups, &node);
    state.shut_down(&mut stage, &ports);
    Ok(())
}

/// This stage's iceoryx2 node in the launch's domain, after cleaning up what a
/// crashed predecessor left.
fn open_node(env: &StageEnv) -> Result<Node<Ipc>, RuntimeError> {
    let config = env.domain.iceoryx2_config();
    let node_name: NodeName = env
        .name
        .as_str()
        .try_into()
        .map_err(|e| RuntimeError::ipc("node name", e))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .config(&config)
        .create::<Ipc>()
        .map_err(|e| RuntimeError::ipc("create node", e))?;
    // A crashed predecessor may still hold publisher slots until it is cleaned up.
    node.try_cleanup_dead_nodes();
    Ok(node)
}

/// The stage's ports: each input with the listener of its event service, each
/// connected output with its notifier (`None` where the launch file leaves an
/// optional output unconnected), and the statistics topic.
struct Ports {
    inputs: Vec<InPort>,
    listeners: Vec<Listener<Ipc>>,
    outputs: Vec<Option<OutPort>>,
    notifiers: Vec<Option<Notifier<Ipc>>>,
    stats: OutPort,
}

impl Ports {
    fn open<S: Stage>(
        node: &Node<Ipc>,
        env: &StageEnv,
        wiring: &StagePorts,
    ) -> Result<Self, RuntimeError> {
        let mut inputs = Vec::new();
        let mut listeners = Vec::new();
        for (spec, service) in S::INPUTS.iter().zip(&wiring.inputs) {
            inputs.push(with_cleanup(node, || {
                InPort::open(node, service, spec.kind)
            })?);
            listeners.push(listener(&open_event(node, service)?, service)?);
        }
        let mut outputs = Vec::new();
        let mut notifiers = Vec::new();
        for ((spec, service), capacity) in S::OUTPUTS
            .iter()
            .zip(&wiring.outputs)
            .zip(&wiring.capacities)
        {
            let Some(service) = service else {
                outputs.push(None);
                notifiers.push(None);
                continue;
            };
            outputs.push(Some(with_cleanup(node, || {
                OutPort::open(node, service, spec.kind, *capacity)
            })?));
            notifiers.push(Some(notifier(&open_event(node, service)?, service)?));
        }
        let stats = with_cleanup(node, || {
            OutPort::open(node, &env.stats_topic, MsgKind::StageStats, 1)
        })?;
        Ok(Self {
            inputs,
            listeners,
            outputs,
            notifiers,
            stats,
        })
    }
}

/// The stage's device descriptor (a socket, a serial port), if it has one.
fn device_of<S: Stage>(stage: &S) -> Result<Option<Device>, RuntimeError> {
    stage
        .device()
        .map(|fd| FileDescriptor::non_owning_new(fd).map(Device).ok_or(fd))
        .transpose()
        .map_err(|fd| RuntimeError::ipc("device", format!("descriptor {fd} is not open")))
}

/// What wakes the stage, attached to one WaitSet: each input's listener (with its
/// deadline), the device, and the statistics interval.
struct Wakeups<'w, 'a> {
    inputs: Vec<WaitSetGuard<'w, 'a, Ipc>>,
    device: Option<WaitSetGuard<'w, 'a, Ipc>>,
    stats: WaitSetGuard<'w, 'static, Ipc>,
}

impl<'w, 'a> Wakeups<'w, 'a> {
    fn attach(
        waitset: &'w WaitSet<Ipc>,
        listeners: &'a [Listener<Ipc>],
        device: Option<&'a Device>,
        deadline: impl Fn(usize) -> Duration,
    ) -> Result<Self, RuntimeError> {
        let inputs = listeners
            .iter()
            .enumerate()
            .map(|(i, l)| waitset.attach_deadline(l, deadline(i)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| RuntimeError::ipc("attach input", e))?;
        let device = device
            .map(|d| waitset.attach_notification(d))
            .transpose()
            .map_err(|e| RuntimeError::ipc("attach device", e))?;
        let stats = waitset
            .attach_interval(STATS_PERIOD)
            .map_err(|e| RuntimeError::ipc("attach interval", e))?;
        Ok(Self {
            inputs,
            device,
            stats,
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fired {
    Nothing,
    Event,
    Deadline,
}

/// Retries a port creation while a dead predecessor's resources are cleaned up
/// (iceoryx2 FAQ: `ExceedsMaxSupported*` right after a crash).
fn with_cleanup<T>(
    node: &Node<Ipc>,
    mut open: impl FnMut() -> Result<T, RuntimeError>,
) -> Result<T, RuntimeError> {
    let mut attempt = 0;
    loop {
        match open() {
            Ok(port) => return Ok(port),
            Err(e) if attempt < 50 => {
                attempt += 1;
                tracing::debug!("retrying after cleanup: {e}");
                node.blocking_cleanup_dead_nodes(Duration::from_millis(20));
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(e) => return Err(e),
        }
    }
}

/// A stage's device descriptor in the form the WaitSet multiplexes.
#[derive(Debug)]
struct Device(FileDescriptor);

impl FileDescriptorBased for Device {
    fn file_descriptor(&self) -> &FileDescriptor {
        &self.0
    }
}

impl SynchronousMultiplexing for Device {}

#[derive(Default)]
struct StatsState {
    received: u64,
    published: u64,
    errors: u64,
    deadline_misses: u64,
    skipped_ticks: u64,
    last_seq: u64,
    received_at_last_report: u64,
    published_at_last_report: u64,
    last_report_ns: u64,
    process: Percentiles,
    latency: Percentiles,
    warm: usage::Memory,
}

/// Messages handled before the resident size counts as warmed up (buffers grown,
/// k-d trees sized, pages of the sample pools touched).
const WARM_UP_MESSAGES: u64 = 100;

struct LoopState<'a> {
    env: &'a StageEnv,
    wiring: &'a StagePorts,
    trackers: Vec<SeqTracker>,
    silent: Vec<bool>,
    ports: &'a [Option<OutPort>],
    notifiers: &'a [Option<Notifier<Ipc>>],
    stats: StatsState,
    ready: bool,
    finished: bool,
    /// Shared with the stage's other processes (see `watermark`).
    watermarks: Option<Watermarks>,
    repeats: Cell<u64>,
}

impl LoopState<'_> {
    /// The event loop: until a termination request, a waitset error, or the stage
    /// saying its work is done.
    fn serve<S: Stage>(
        &mut self,
        stage: &mut S,
        ports: &Ports,
        waitset: &WaitSet<Ipc>,
        wakeups: &Wakeups,
        node: &Node<Ipc>,
    ) {
        let mut clock = stage
            .period()
            .map(|p| SourceClock::new(self.env.epoch_ns, p));
        // What the WaitSet reported for each input in one wake-up. The inputs are
        // handled after it, all of them in port order, not in the order the WaitSet
        // lists them: messages published in one order then reach the stage in that
        // order in every run, as long as each input's come in stamp order (a
        // lockstep flight repeats bit for bit).
        let mut fired = vec![Fired::Nothing; wakeups.inputs.len()];
        loop {
            if !self.env.spin.is_zero() {
                self.spin(stage, &ports.inputs, clock.as_ref());
            }
            let timeout = clock.as_ref().map_or(STATS_PERIOD, |c| c.until_next());
            let result = self.wait(stage, ports, waitset, wakeups, &mut fired, timeout);
            if fired.iter().any(|f| *f != Fired::Nothing) {
                self.take_inputs(stage, ports, &mut fired, node);
            }
            match result {
                Ok(WaitSetRunResult::TerminationRequest) => break,
                // Any signal that interrupts the wait, SIGCONT after a SIGSTOP among
                // them (a debugger, Ctrl-Z and `fg`, a stalled link in a test). A real
                // SIGINT or SIGTERM is reported by the next wait as a termination
                // request, before it sleeps.
                Ok(WaitSetRunResult::Interrupt) => {}
                Ok(_) => {}
                Err(e) => {
                    tracing::error!("waitset: {e:?}");
                    break;
                }
            }
            if let Some(tick) = clock.as_mut().and_then(SourceClock::due) {
                self.tick(stage, tick);
            }
            if self.finished {
                tracing::info!("stage `{}` finished its work", self.env.name);
                println!("{FINISHED_MARKER}");
                break;
            }
        }
    }

    /// One wait of the WaitSet: marks in `fired` the inputs that were notified or
    /// missed their deadline, and serves the device and the statistics interval.
    fn wait<S: Stage>(
        &mut self,
        stage: &mut S,
        ports: &Ports,
        waitset: &WaitSet<Ipc>,
        wakeups: &Wakeups,
        fired: &mut [Fired],
        timeout: Duration,
    ) -> Result<WaitSetRunResult, WaitSetRunError> {
        waitset.wait_and_process_once_with_timeout(
            |id| {
                for (i, guard) in wakeups.inputs.iter().enumerate() {
                    if id.has_event_from(guard) {
                        fired[i] = Fired::Event;
                    } else if id.has_missed_deadline(guard) && fired[i] == Fired::Nothing {
                        fired[i] = Fired::Deadline;
                    }
                }
                if wakeups
                    .device
                    .as_ref()
                    .is_some_and(|g| id.has_event_from(g))
                {
                    self.readable(stage);
                }
                if id.has_event_from(&wakeups.stats) {
                    self.publish_stats(&ports.stats, false);
                    // A restarted consumer gets the latest message within a second
                    // even when this stage has nothing new to send (it may be
                    // waiting for that very consumer, as the lockstep simulator is).
                    for port in ports.outputs.iter().flatten() {
                        port.update_connections();
                    }
                }
                CallbackProgression::Continue
            },
            timeout,
        )
    }

    /// After a wake-up on inputs: every message waiting, then the deadlines missed.
    fn take_inputs<S: Stage>(
        &mut self,
        stage: &mut S,
        ports: &Ports,
        fired: &mut [Fired],
        node: &Node<Ipc>,
    ) {
        // Notifications first: a message notified after this is seen next time.
        for listener in &ports.listeners {
            let _ = listener.try_wait(|_| {});
        }
        // One message at a time, always from the first input that has one, every
        // input and not only those that fired: of two messages published one after
        // the other to inputs 0 and 1, the one on input 0 comes first, however the
        // wake-ups fall. (fuse: GPS, FCU, then tower fixes.)
        'next: loop {
            for (i, input) in ports.inputs.iter().enumerate() {
                if self.drain(stage, i, input, 1) > 0 {
                    // Something arrived: no missed deadline on this input.
                    fired[i] = Fired::Event;
                    continue 'next;
                }
            }
            break;
        }
        for (i, fired) in fired.iter_mut().enumerate() {
            // A restarted publisher's history comes without a notification (and was
            // taken above).
            if std::mem::replace(fired, Fired::Nothing) == Fired::Deadline {
                self.missed_deadline(stage, i, node);
            }
        }
    }

    /// The stage stops: what already arrived is still handled when it was asked to
    /// stop (a recorder's last messages), nothing that comes later; the final
    /// statistics go out.
    fn shut_down<S: Stage>(&mut self, stage: &mut S, ports: &Ports) {
        if !self.finished {
            for (i, input) in ports.inputs.iter().enumerate() {
                self.drain(stage, i, input, usize::MAX);
            }
        }
        stage.stop();
        self.publish_stats(&ports.stats, true);
        tracing::info!(
            "stage `{}` stopping: {} received, {} published, {} not sent again, {} gaps, {} duplicates, {} errors",
            self.env.name,
            self.stats.received,
            self.stats.published,
            self.repeats.get(),
            self.gaps(),
            self.duplicates(),
            self.stats.errors
        );
    }

    fn outputs(
        &self,
        header: Header,
        received_ns: u64,
        specs: &'static [super::PortSpec],
    ) -> Outputs<'_> {
        Outputs {
            ports: self.ports,
            notifiers: self.notifiers,
            specs,
            capacities: &self.wiring.capacities,
            header,
            stage_id: self.env.id,
            received_ns,
            published: 0,
            finished: false,
            epoch_ns: self.env.epoch_ns,
            watermarks: self.watermarks.as_ref(),
            repeats: &self.repeats,
        }
    }

    /// Handles up to `max` messages waiting on `port`; returns how many there were.
    fn drain<S: Stage>(&mut self, stage: &mut S, port: usize, input: &InPort, max: usize) -> u64 {
        let before = self.stats.received;
        let used = stage.uses_input(port);
        loop {
            let received = input.receive(|header, payload| {
                self.stats.received += 1;
                if !used || !self.trackers[port].accept(header.seq) {
                    return;
                }
                let received_ns = monotonic_ns();
                let mut out = self.outputs(*header, received_ns, S::OUTPUTS);
                let result = stage.process(
                    Input {
                        port,
                        header,
                        payload,
                    },
                    &mut out,
                );
                let (published, finished) = (out.published, out.finished);
                self.finished |= finished;
                let done_ns = monotonic_ns();
                self.finish(result, published, header.seq, received_ns, done_ns);
                if let Some(origin) = header.trace.origin_ns() {
                    self.stats.latency.record_ns(done_ns.saturating_sub(origin));
                }
            });
            match received {
                Ok(Some(())) if self.stats.received - before < max as u64 => {}
                Ok(Some(())) | Ok(None) => break,
                Err(e) => {
                    tracing::warn!("receive on `{}`: {e}", self.wiring.inputs[port]);
                    break;
                }
            }
        }
        let received = self.stats.received - before;
        if received > 0 && std::mem::take(&mut self.silent[port]) {
            tracing::info!(
                "input `{}` ({}) is back",
                S::INPUTS[port].name,
                self.wiring.inputs[port]
            );
        }
        received
    }

    /// The low-latency waiting mode: after each message, polls the inputs for up to
    /// `env.spin` and handles what arrives at once, without the wake-up of a sleeping
    /// process (about 100 µs on this VM). Stops early when a source's next period is
    /// due, and returns to the WaitSet at least every quarter second so statistics
    /// and deadlines are served; a message taken here leaves its event pending, so
    /// that wait returns at once.
    fn spin<S: Stage>(&mut self, stage: &mut S, inputs: &[InPort], clock: Option<&SourceClock>) {
        let budget = || {
            let spin = self
                .env
                .spin
                .min(clock.map_or(Duration::MAX, |c| c.until_next()));
            monotonic_ns().saturating_add(spin.as_nanos() as u64)
        };
        let back_to_waitset = monotonic_ns() + (STATS_PERIOD / 4).as_nanos() as u64;
        let mut until = budget();
        loop {
            let now = monotonic_ns();
            if self.finished || now >= until.min(back_to_waitset) {
                return;
            }
            let mut any = false;
            for (i, input) in inputs.iter().enumerate() {
                if input.has_samples() {
                    self.drain(stage, i, input, usize::MAX);
                    any = true;
                }
            }
            if any {
                until = budget();
            } else {
                core::hint::spin_loop();
            }
        }
    }

    fn tick<S: Stage>(&mut self, stage: &mut S, tick: Tick) {
        if tick.skipped > 0 {
            self.stats.skipped_ticks += tick.skipped;
            tracing::debug!("{} periods skipped before seq {}", tick.skipped, tick.seq);
        }
        let received_ns = monotonic_ns();
        let header = Header {
            seq: tick.seq,
            stamp_ns: tick.stamp_ns,
            ..Default::default()
        };
        let mut out = self.outputs(header, received_ns, S::OUTPUTS);
        let result = stage.tick(tick, &mut out);
        let published = out.published;
        self.finished |= out.finished;
        self.finish(result, published, tick.seq, received_ns, monotonic_ns());
    }

    fn mark_ready(&mut self) {
        if !self.ready {
            self.ready = true;
            let mut stdout = std::io::stdout().lock();
            let _ = writeln!(stdout, "{READY_MARKER}");
            let _ = stdout.flush();
        }
    }

    fn readable<S: Stage>(&mut self, stage: &mut S) {
        let received_ns = monotonic_ns();
        let mut out = self.outputs(Header::default(), received_ns, S::OUTPUTS);
        let result = stage.on_readable(&mut out);
        let (published, seq) = (out.published, out.header.seq);
        self.finished |= out.finished;
        if published > 0 || result.is_err() {
            self.finish(result, published, seq, received_ns, monotonic_ns());
        }
    }

    fn finish(
        &mut self,
        result: Result<(), StageError>,
        published: u64,
        seq: u64,
        received_ns: u64,
        done_ns: u64,
    ) {
        self.stats.published += published;
        self.stats.last_seq = seq;
        self.stats
            .process
            .record_ns(done_ns.saturating_sub(received_ns));
        match result {
            Ok(()) => self.mark_ready(),
            Err(e) => {
                self.stats.errors += 1;
                tracing::error!("stage `{}`, seq {seq}: {e}", self.env.name);
            }
        }
    }

    fn missed_deadline<S: Stage>(&mut self, stage: &mut S, port: usize, node: &Node<Ipc>) {
        self.stats.deadline_misses += 1;
        if !std::mem::replace(&mut self.silent[port], true)
            && stage.warn_when_silent(port)
            && stage.uses_input(port)
        {
            tracing::warn!(
                "input `{}` silent for more than {} ms; still serving",
                self.wiring.inputs[port],
                stage
                    .deadline(port)
                    .unwrap_or(self.env.deadline)
                    .as_millis()
            );
        }
        // The publisher may have died: release its resources so a replacement can connect.
        node.try_cleanup_dead_nodes();
        let received_ns = monotonic_ns();
        let mut out = self.outputs(Header::default(), received_ns, S::OUTPUTS);
        let result = stage.on_idle(port, &mut out);
        let (published, finished) = (out.published, out.finished);
        self.finished |= finished;
        if published > 0 || result.is_err() {
            self.finish(result, published, 0, received_ns, monotonic_ns());
        }
    }

    fn gaps(&self) -> u64 {
        self.trackers.iter().map(|t| t.gaps).sum()
    }

    fn duplicates(&self) -> u64 {
        self.trackers.iter().map(|t| t.duplicates).sum()
    }

    fn publish_stats(&mut self, port: &OutPort, final_report: bool) {
        let now = monotonic_ns();
        let elapsed_s = now.saturating_sub(self.stats.last_report_ns) as f64 * 1e-9;
        let first = self.stats.last_report_ns == 0 || elapsed_s <= 0.0;
        let rate = |now: u64, before: u64| {
            if first {
                0.0
            } else {
                (now - before) as f64 / elapsed_s
            }
        };
        let input_hz = rate(self.stats.received, self.stats.received_at_last_report);
        let output_hz = rate(self.stats.published, self.stats.published_at_last_report);
        self.stats.received_at_last_report = self.stats.received;
        self.stats.published_at_last_report = self.stats.published;
        self.stats.last_report_ns = now;
        let memory = usage::memory();
        let (peak_rss_kb, cpu_s) = usage::peak_rss_kb_and_cpu_s();
        if self.stats.warm.rss_kb == 0
            && self.stats.received + self.stats.published >= WARM_UP_MESSAGES
        {
            self.stats.warm = memory;
        }
        let s = &self.stats;
        let [process_p50_us, process_p99_us] = s.process.quantiles_us([0.5, 0.99]);
        let [latency_p50_us, latency_p99_us] = s.latency.quantiles_us([0.5, 0.99]);
        let report = StageStats {
            stage_id: self.env.id,
            pid: std::process::id(),
            received: s.received,
            duplicates: self.duplicates(),
            gaps: self.gaps(),
            late_ticks: s.skipped_ticks,
            published: s.published,
            errors: s.errors,
            deadline_misses: s.deadline_misses,
            last_seq: s.last_seq,
            input_hz,
            output_hz,
            process_p50_us,
            process_p99_us,
            latency_p50_us,
            latency_p99_us,
            latency_max_us: s.latency.max_us(),
            latency_samples: s.latency.len() as u64,
            rss_kb: memory.rss_kb,
            peak_rss_kb,
            warm_rss_kb: s.warm.rss_kb,
            private_kb: memory.private_kb,
            warm_private_kb: s.warm.private_kb,
            cpu_s,
            final_report,
        };
        let header = Header {
            seq: now,
            stamp_ns: realtime_ns(),
            ..Default::default()
        };
        if let Err(e) = port.send_fixed(&header, report.into_value()) {
            tracing::debug!("stats: {e}");
        }
    }
}
