//! One hop between two processes, per message size: through pylonloc's runtime
//! (a `synth-source` stage publishing to a `sink` stage, started by the launcher,
//! the sink sleeping in its WaitSet or spinning), through a bare iceoryx2
//! publisher/subscriber pair with event wake-up (what the runtime adds on top), and
//! through a Unix domain socket carrying the same bytes (the copying baseline).
//!
//! Every variant stamps CLOCK_MONOTONIC just before the message leaves and the
//! receiver reads the clock as it gets the message, at the same pacing.

use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use pylonloc_common::clock::monotonic_ns;
use pylonloc_common::domain::{Domain, DOMAIN_ENV};
use pylonloc_common::msg::{PointXYZI, CLOUD_CAPACITY};

use super::{Quantiles, Settings};
use crate::sched::{CpuSet, Placement};

/// Latency of one hop of `bytes`, each variant in µs.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TransportRow {
    pub bytes: usize,
    pub samples: usize,
    pub iceoryx2_p50_us: f64,
    pub iceoryx2_p99_us: f64,
    pub iceoryx2_max_us: f64,
    /// The receiving stage in the low-latency waiting mode (`spin_us`).
    pub spin_p50_us: f64,
    pub spin_p99_us: f64,
    pub bare_iceoryx2_p50_us: f64,
    pub bare_iceoryx2_p99_us: f64,
    pub socket_p50_us: f64,
    pub socket_p99_us: f64,
    pub socket_max_us: f64,
    /// socket p50 / iceoryx2 p50.
    pub socket_over_iceoryx2: f64,
    /// Sender and receiver pinned to one core (launch.toml `cpus`), and to two
    /// fixed cores; the bare pair pinned to the same one core.
    pub pinned_p50_us: f64,
    pub pinned_p99_us: f64,
    pub pinned_two_p50_us: f64,
    pub pinned_two_p99_us: f64,
    pub bare_pinned_p50_us: f64,
    pub bare_pinned_p99_us: f64,
}

/// The machine's own limit: the smallest message, waking a sleeping receiver in
/// another process, unpinned and with both on one core.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct WakeLimit {
    pub samples: usize,
    pub p50_us: f64,
    pub p99_us: f64,
    pub pinned_p50_us: f64,
    pub pinned_p99_us: f64,
}

/// Where the two sides of a hop run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pinning {
    Free,
    /// Both on this CPU.
    Same(usize),
    /// Sender on the first, receiver on the second.
    Two(usize, usize),
}

impl Pinning {
    fn sender(self) -> Option<usize> {
        match self {
            Pinning::Free => None,
            Pinning::Same(c) | Pinning::Two(c, _) => Some(c),
        }
    }

    fn receiver(self) -> Option<usize> {
        match self {
            Pinning::Free => None,
            Pinning::Same(c) | Pinning::Two(_, c) => Some(c),
        }
    }

    /// The machine's last CPU for one core, its first and last for two (the
    /// launcher and the bench itself stay unpinned).
    pub fn of_machine() -> (Self, Self) {
        let cpus = CpuSet::available();
        let (first, last) = (cpus.cpus()[0], *cpus.cpus().last().unwrap_or(&0));
        (Pinning::Same(last), Pinning::Two(first, last))
    }

    fn key(self) -> String {
        match self {
            Pinning::Free => String::new(),
            Pinning::Same(c) => format!("p{c}"),
            Pinning::Two(a, b) => format!("p{a}{b}"),
        }
    }
}

/// Runs `f` with the calling thread on `cpu` (if any), then puts it back.
fn on_cpu<T>(cpu: Option<usize>, f: impl FnOnce() -> T) -> Result<T, String> {
    let Some(cpu) = cpu else { return Ok(f()) };
    let before = CpuSet::available();
    let pin = |set: &CpuSet| {
        Placement {
            cpus: Some(set.clone()),
            ..Placement::default()
        }
        .prepare()
        .apply()
        .map_err(|e| format!("pinning the sender to CPU {set}: {e}"))
    };
    pin(&CpuSet::new(vec![cpu])?)?;
    let out = f();
    pin(&before)?;
    Ok(out)
}

/// A child command pinned to `cpu` (if any) before it starts.
fn pinned_command(cpu: Option<usize>) -> Result<Command, String> {
    let mut c = Command::new(std::env::current_exe().map_err(|x| x.to_string())?);
    if let Some(cpu) = cpu {
        let prepared = Placement {
            cpus: Some(CpuSet::new(vec![cpu])?),
            ..Placement::default()
        }
        .prepare();
        // SAFETY: `apply` makes system calls only, as pre_exec requires.
        unsafe {
            c.pre_exec(move || prepared.apply());
        }
    }
    Ok(c)
}

/// One size at several message rates: how long a sleeping receiver takes to wake
/// depends on how long it slept (a VM's idle vCPU is descheduled on the host after a
/// short halt-polling window), not on the transport.
#[derive(Debug, Clone, serde::Serialize)]
pub struct WakeRow {
    pub rate_hz: f64,
    pub bytes: usize,
    pub samples: usize,
    pub iceoryx2_p50_us: f64,
    pub iceoryx2_p99_us: f64,
    pub bare_iceoryx2_p50_us: f64,
    pub bare_iceoryx2_p99_us: f64,
}

fn points_of(bytes: usize) -> usize {
    (bytes / size_of::<PointXYZI>()).max(1)
}

pub fn run(settings: &Settings, work: &Path) -> Result<Vec<TransportRow>, String> {
    let rate = settings.rate_hz;
    let (one, two) = Pinning::of_machine();
    let mut rows = Vec::new();
    for &bytes in &settings.transport_bytes {
        let points = points_of(bytes);
        let bytes = points * size_of::<PointXYZI>();
        super::progress(&format!("transport: {bytes} bytes"));
        let framework = through_runtime(settings, work, points, 0, rate, Pinning::Free)?;
        // Spinning longer than the period: the receiver never sleeps.
        let spin_us = (2e6 / rate) as u64;
        let spin = through_runtime(settings, work, points, spin_us, rate, Pinning::Free)?;
        let bare = bare_iceoryx2(settings, bytes, rate, Pinning::Free)?;
        let socket = unix_socket(settings, work, bytes, rate)?;
        let pinned = Quantiles::of(through_runtime(settings, work, points, 0, rate, one)?);
        let pinned_two = Quantiles::of(through_runtime(settings, work, points, 0, rate, two)?);
        let bare_pinned = Quantiles::of(bare_iceoryx2(settings, bytes, rate, one)?);
        let (f, s, b, u) = (
            Quantiles::of(framework),
            Quantiles::of(spin),
            Quantiles::of(bare),
            Quantiles::of(socket),
        );
        rows.push(TransportRow {
            bytes,
            samples: f.n,
            iceoryx2_p50_us: f.p50,
            iceoryx2_p99_us: f.p99,
            iceoryx2_max_us: f.max,
            spin_p50_us: s.p50,
            spin_p99_us: s.p99,
            bare_iceoryx2_p50_us: b.p50,
            bare_iceoryx2_p99_us: b.p99,
            socket_p50_us: u.p50,
            socket_p99_us: u.p99,
            socket_max_us: u.max,
            socket_over_iceoryx2: u.p50 / f.p50.max(1e-9),
            pinned_p50_us: pinned.p50,
            pinned_p99_us: pinned.p99,
            pinned_two_p50_us: pinned_two.p50,
            pinned_two_p99_us: pinned_two.p99,
            bare_pinned_p50_us: bare_pinned.p50,
            bare_pinned_p99_us: bare_pinned.p99,
        });
    }
    Ok(rows)
}

pub fn wake_up(settings: &Settings, work: &Path) -> Result<Vec<WakeRow>, String> {
    let points = points_of(settings.wake_bytes);
    let bytes = points * size_of::<PointXYZI>();
    let mut rows = Vec::new();
    for &rate in &settings.wake_rates_hz {
        super::progress(&format!("wake-up: {bytes} bytes at {rate} Hz"));
        let framework = Quantiles::of(through_runtime(
            settings,
            work,
            points,
            0,
            rate,
            Pinning::Free,
        )?);
        let bare = Quantiles::of(bare_iceoryx2(settings, bytes, rate, Pinning::Free)?);
        rows.push(WakeRow {
            rate_hz: rate,
            bytes,
            samples: framework.n,
            iceoryx2_p50_us: framework.p50,
            iceoryx2_p99_us: framework.p99,
            bare_iceoryx2_p50_us: bare.p50,
            bare_iceoryx2_p99_us: bare.p99,
        });
    }
    Ok(rows)
}

/// The first messages include connection set-up, not the steady state.
fn warm(mut us: Vec<f64>) -> Vec<f64> {
    let skip = (us.len() / 10).min(5);
    us.drain(..skip);
    us
}

fn samples_needed(settings: &Settings) -> usize {
    settings.transport_samples + 5
}

/// `synth-source -> sink` through the launcher; the sink logs each cloud's latency.
fn through_runtime(
    settings: &Settings,
    work: &Path,
    points: usize,
    spin_us: u64,
    rate_hz: f64,
    pin: Pinning,
) -> Result<Vec<f64>, String> {
    let key = pin.key();
    let dir = work.join(format!("hop-{points}-{spin_us}-{rate_hz}{key}"));
    let cpus = |cpu: Option<usize>| cpu.map_or(String::new(), |c| format!("cpus = [{c}]"));
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let log = dir.join("sink.log");
    let launch = dir.join("hop.toml");
    let capacity = points.max(CLOUD_CAPACITY);
    let text = format!(
        r#"# One hop: written by `pylonloc bench`.
[pipeline]
stop_timeout_ms = 2000

[topics]
cloud = {{ kind = "cloud", capacity = {capacity} }}

[stages.sink]
executable = "sink"
inputs = {{ in = "cloud" }}
spin_us = {spin_us}
params = {{ seq_log = "{}" }}
{}

[stages.source]
executable = "synth-source"
outputs = {{ out = "cloud" }}
params = {{ points = {points}, rate_hz = {} }}
{}
"#,
        log.display(),
        cpus(pin.receiver()),
        rate_hz,
        cpus(pin.sender()),
    );
    std::fs::write(&launch, text).map_err(|e| format!("{}: {e}", launch.display()))?;
    let seconds = samples_needed(settings) as f64 / rate_hz + 1.0;
    super::launch(
        &launch,
        &dir.join("out"),
        &settings.domain_name(&format!("hop{points}s{spin_us}r{rate_hz}{key}")),
        seconds,
        &[],
    )?;
    let text = std::fs::read_to_string(&log).map_err(|e| format!("{}: {e}", log.display()))?;
    let us: Vec<f64> = text
        .lines()
        .filter_map(|l| l.split_whitespace().nth(2)?.parse().ok())
        .collect();
    if us.is_empty() {
        return Err(format!("{}: no cloud reached the sink", log.display()));
    }
    Ok(warm(us))
}

#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
#[type_name("pylonloc::BenchStamp")]
#[repr(C)]
struct Stamp {
    sent_ns: u64,
}

fn bare_service(bytes: usize) -> String {
    format!("pylonloc/bench/bare/{bytes}")
}

/// A publisher here, a subscriber woken by an event in a child process.
fn bare_iceoryx2(
    settings: &Settings,
    bytes: usize,
    rate_hz: f64,
    pin: Pinning,
) -> Result<Vec<f64>, String> {
    let key = pin.key();
    let domain = Domain::new(&settings.domain_name(&format!("bare{bytes}r{rate_hz}{key}")))
        .map_err(|e| e.to_string())?;
    let node = NodeBuilder::new()
        .config(&domain.iceoryx2_config())
        .create::<ipc::Service>()
        .map_err(ipc_error("bare iceoryx2", "node"))?;
    let name: ServiceName = bare_service(bytes)
        .as_str()
        .try_into()
        .map_err(ipc_error("bare iceoryx2", "service name"))?;
    let service = node
        .service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<Stamp>()
        .subscriber_max_buffer_size(2)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(ipc_error("bare iceoryx2", "service"))?;
    let events = node
        .service_builder(&name)
        .event()
        .open_or_create()
        .map_err(ipc_error("bare iceoryx2", "event service"))?;
    let publisher = service
        .publisher_builder()
        .initial_max_slice_len(bytes)
        .create()
        .map_err(ipc_error("bare iceoryx2", "publisher"))?;
    let notifier = events
        .notifier_builder()
        .create()
        .map_err(ipc_error("bare iceoryx2", "notifier"))?;
    let count = samples_needed(settings);
    let child = pinned_command(pin.receiver())?
        .args(["bench-peer", "iceoryx2"])
        .arg(bare_service(bytes))
        .args([bytes.to_string(), count.to_string()])
        .env(DOMAIN_ENV, domain.name())
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|x| format!("bench-peer: {x}"))?;
    // Until the child's subscriber is connected, a sample would be lost.
    let t0 = Instant::now();
    while service.dynamic_config().number_of_subscribers() == 0 {
        if t0.elapsed() > Duration::from_secs(10) {
            return Err("bare iceoryx2: the receiver did not connect within 10 s".into());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let payload = vec![7u8; bytes];
    on_cpu(pin.sender(), || {
        pace(rate_hz, count, || {
            let sample = publisher
                .loan_slice_uninit(bytes)
                .map_err(ipc_error("bare iceoryx2", "loan"))?;
            let mut sample = sample.write_from_slice(&payload);
            sample.user_header_mut().sent_ns = monotonic_ns();
            sample.send().map_err(ipc_error("bare iceoryx2", "send"))?;
            notifier
                .notify()
                .map_err(ipc_error("bare iceoryx2", "notify"))?;
            Ok(())
        })
    })??;
    collect(child, "bare iceoryx2 receiver")
}

/// [`WakeLimit`]: the bare pair with the smallest message (its 8-byte stamp and
/// one byte), so that nothing but the wake-up is measured.
pub fn wake_limit(settings: &Settings) -> Result<WakeLimit, String> {
    let (one, _) = Pinning::of_machine();
    super::progress("wake-up limit: the smallest message, unpinned and pinned");
    let free = Quantiles::of(bare_iceoryx2(settings, 1, settings.rate_hz, Pinning::Free)?);
    let pinned = Quantiles::of(bare_iceoryx2(settings, 1, settings.rate_hz, one)?);
    Ok(WakeLimit {
        samples: free.n,
        p50_us: free.p50,
        p99_us: free.p99,
        pinned_p50_us: pinned.p50,
        pinned_p99_us: pinned.p99,
    })
}

/// The same bytes through a Unix stream socket, read by a child process.
fn unix_socket(
    settings: &Settings,
    work: &Path,
    bytes: usize,
    rate_hz: f64,
) -> Result<Vec<f64>, String> {
    let path = work.join(format!("hop-{bytes}.sock"));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path).map_err(|x| format!("{}: {x}", path.display()))?;
    let count = samples_needed(settings);
    let child = Command::new(std::env::current_exe().map_err(|x| x.to_string())?)
        .args(["bench-peer", "socket"])
        .arg(&path)
        .args([bytes.to_string(), count.to_string()])
        .stdout(Stdio::piped())
        .spawn()
        .map_err(|x| format!("bench-peer: {x}"))?;
    let (mut stream, _) = listener
        .accept()
        .map_err(|x| format!("{}: {x}", path.display()))?;
    let mut message = vec![7u8; 8 + bytes];
    pace(rate_hz, count, || {
        message[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
        stream
            .write_all(&message)
            .map_err(|x| format!("socket write: {x}"))
    })?;
    drop(stream);
    let _ = std::fs::remove_file(&path);
    collect(child, "socket receiver")
}

/// Turns an iceoryx2 error into the bench's message.
fn ipc_error<E: std::fmt::Debug>(
    side: &'static str,
    what: &'static str,
) -> impl FnOnce(E) -> String {
    move |err| format!("{side} {what}: {err:?}")
}

/// Calls `send` `count` times at `rate_hz`.
fn pace(
    rate_hz: f64,
    count: usize,
    mut send: impl FnMut() -> Result<(), String>,
) -> Result<(), String> {
    let period = Duration::from_secs_f64(1.0 / rate_hz);
    let start = Instant::now();
    for k in 0..count {
        let due = start + period * k as u32;
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        send()?;
    }
    Ok(())
}

/// The child's latencies (µs, one per line on stdout).
fn collect(child: std::process::Child, what: &str) -> Result<Vec<f64>, String> {
    let out = child
        .wait_with_output()
        .map_err(|x| format!("{what}: {x}"))?;
    if !out.status.success() {
        return Err(format!("{what} failed: {}", out.status));
    }
    let us: Vec<f64> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.trim().parse().ok())
        .collect();
    if us.is_empty() {
        return Err(format!("{what}: no message arrived"));
    }
    Ok(warm(us))
}

/// `pylonloc bench-peer`: the receiving side of the bare iceoryx2 and socket hops.
/// Prints one latency (µs) per message received.
pub fn peer(kind: &str, address: &str, bytes: usize, count: usize) -> Result<(), String> {
    let mut out = std::io::stdout().lock();
    let mut print = |sent_ns: u64| {
        let us = monotonic_ns().saturating_sub(sent_ns) as f64 / 1e3;
        writeln!(out, "{us:.3}").map_err(|e| e.to_string())
    };
    match kind {
        "socket" => {
            let mut stream = UnixStream::connect(address).map_err(|e| format!("{address}: {e}"))?;
            let mut message = vec![0u8; 8 + bytes];
            for _ in 0..count {
                match stream.read_exact(&mut message) {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => break,
                    Err(e) => return Err(format!("{address}: {e}")),
                }
                let mut stamp = [0u8; 8];
                stamp.copy_from_slice(&message[..8]);
                print(u64::from_le_bytes(stamp))?;
            }
            Ok(())
        }
        "iceoryx2" => {
            let domain = Domain::from_env_or("pylonloc").map_err(|e| e.to_string())?;
            let node = NodeBuilder::new()
                .config(&domain.iceoryx2_config())
                .create::<ipc::Service>()
                .map_err(ipc_error("bench-peer iceoryx2", "node"))?;
            let name: ServiceName = address
                .try_into()
                .map_err(ipc_error("bench-peer iceoryx2", "service name"))?;
            let service = node
                .service_builder(&name)
                .publish_subscribe::<[u8]>()
                .user_header::<Stamp>()
                .open()
                .map_err(ipc_error("bench-peer iceoryx2", "service"))?;
            let events = node
                .service_builder(&name)
                .event()
                .open()
                .map_err(ipc_error("bench-peer iceoryx2", "event service"))?;
            let subscriber = service
                .subscriber_builder()
                .create()
                .map_err(ipc_error("bench-peer iceoryx2", "subscriber"))?;
            let listener = events
                .listener_builder()
                .create()
                .map_err(ipc_error("bench-peer iceoryx2", "listener"))?;
            let waitset = WaitSetBuilder::new()
                .create::<ipc::Service>()
                .map_err(ipc_error("bench-peer iceoryx2", "waitset"))?;
            let guard = waitset
                .attach_notification(&listener)
                .map_err(ipc_error("bench-peer iceoryx2", "attach"))?;
            let (mut received, mut failed) = (0, None);
            let mut last = Instant::now();
            // Messages lost to a full queue never come: stop once the sender is quiet.
            while received < count && last.elapsed() < Duration::from_secs(5) {
                let before = received;
                waitset
                    .wait_and_process_once_with_timeout(
                        |id| {
                            if id.has_event_from(&guard) {
                                let _ = listener.try_wait(|_| {});
                                while let Ok(Some(sample)) = subscriber.receive() {
                                    received += 1;
                                    if let Err(err) = print(sample.user_header().sent_ns) {
                                        failed = Some(err);
                                    }
                                }
                            }
                            CallbackProgression::Continue
                        },
                        Duration::from_secs(2),
                    )
                    .map_err(ipc_error("bench-peer iceoryx2", "wait"))?;
                if let Some(err) = failed.take() {
                    return Err(err);
                }
                if received > before {
                    last = Instant::now();
                }
            }
            Ok(())
        }
        other => Err(format!("unknown bench peer `{other}` (socket or iceoryx2)")),
    }
}
