//! Test harness: runs the real `pylonloc` launcher and stage binaries, each test in
//! its own iceoryx2 domain and temporary folder, and talks to it through its CLI.
#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

mod skip;
#[allow(unused_imports)]
pub use skip::{chromium, data, emi_data, node_modules, pymavlink_python, python_with, skip};

pub const PYLONLOC: &str = env!("CARGO_BIN_EXE_pylonloc");

/// The stage binaries live in other workspace packages; build them (same profile)
/// once per test process, so `cargo test` alone is enough.
pub fn build_stage_binaries() {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut cmd = Command::new(cargo);
        cmd.args(["build", "--workspace", "--bins"])
            .current_dir(env!("CARGO_MANIFEST_DIR"));
        if !cfg!(debug_assertions) {
            cmd.arg("--release");
        }
        let status = cmd.status().expect("run cargo build");
        assert!(status.success(), "building the stage binaries failed");
    });
}

/// A unique iceoryx2 domain for one test.
pub fn domain(test: &str) -> String {
    format!("t{}-{}", std::process::id(), test)
}

pub struct Pipeline {
    pub domain: String,
    pub dir: tempfile::TempDir,
    child: Option<Child>,
    pub stdout: Arc<Mutex<Vec<String>>>,
    pub stderr: Arc<Mutex<Vec<String>>>,
}

pub struct Stopped {
    pub status: ExitStatus,
    pub stdout: String,
    pub stderr: String,
}

impl Pipeline {
    /// Starts `pylonloc launch` on `launch_toml` (with `{dir}` replaced by the test's
    /// folder) and waits until every stage reports `running`.
    pub fn start(test: &str, launch_toml: &str, args: &[&str]) -> Self {
        let p = Self::spawn(test, launch_toml, args);
        p.wait_all_running();
        p
    }

    fn wait_all_running(&self) {
        self.wait_for("all stages running", Duration::from_secs(30), |s| {
            s["stages"]
                .as_array()
                .is_some_and(|st| st.iter().all(|x| x["state"] == "running"))
        });
    }

    pub fn spawn(test: &str, launch_toml: &str, args: &[&str]) -> Self {
        Self::spawn_in(None, test, launch_toml, args)
    }

    /// [`Pipeline::start`] inside the network namespace `netns` (`ip netns exec`,
    /// which execs the launcher, so its pid is the launcher's).
    pub fn start_in(netns: &str, test: &str, launch_toml: &str, args: &[&str]) -> Self {
        let p = Self::spawn_in(Some(netns), test, launch_toml, args);
        p.wait_all_running();
        p
    }

    /// [`Pipeline::spawn`], inside the network namespace `netns` if one is given.
    pub fn spawn_in(netns: Option<&str>, test: &str, launch_toml: &str, args: &[&str]) -> Self {
        Self::spawn_with(netns, test, launch_toml, args, &[])
    }

    /// [`Pipeline::spawn`] with `env` set for the launcher and its stages.
    pub fn spawn_env(
        test: &str,
        launch_toml: &str,
        args: &[&str],
        env: &[(&str, &std::ffi::OsStr)],
    ) -> Self {
        Self::spawn_with(None, test, launch_toml, args, env)
    }

    fn spawn_with(
        netns: Option<&str>,
        test: &str,
        launch_toml: &str,
        args: &[&str],
        env: &[(&str, &std::ffi::OsStr)],
    ) -> Self {
        build_stage_binaries();
        let domain = domain(test);
        let dir = tempfile::tempdir().expect("temp dir");
        let file = dir.path().join("launch.toml");
        std::fs::write(
            &file,
            launch_toml.replace("{dir}", &dir.path().display().to_string()),
        )
        .unwrap();
        let mut cmd = match netns {
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns, PYLONLOC]);
                c
            }
            None => Command::new(PYLONLOC),
        };
        let mut child = cmd
            .arg("launch")
            .arg(&file)
            .arg("--out")
            .arg(dir.path().join("out"))
            .args(args)
            .env("PYLONLOC_DOMAIN", &domain)
            .envs(env.iter().copied())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start pylonloc launch");
        let stdout = collect(child.stdout.take().unwrap());
        let stderr = collect(child.stderr.take().unwrap());
        Self {
            domain,
            dir,
            child: Some(child),
            stdout,
            stderr,
        }
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    pub fn launcher_pid(&self) -> u32 {
        self.child.as_ref().map(|c| c.id()).unwrap_or(0)
    }

    /// Runs a `pylonloc` subcommand against this pipeline's domain.
    pub fn cli(&self, args: &[&str]) -> std::process::Output {
        Command::new(PYLONLOC)
            .args(args)
            .arg("--domain")
            .arg(&self.domain)
            .output()
            .expect("run pylonloc")
    }

    pub fn status(&self) -> Option<serde_json::Value> {
        let out = self.cli(&["status", "--json"]);
        out.status
            .success()
            .then(|| serde_json::from_slice(&out.stdout).ok())
            .flatten()
    }

    /// The launcher's end-of-run report (`out/report.json`), once it has exited.
    pub fn final_report(&self) -> serde_json::Value {
        let path = self.path("out/report.json");
        let text =
            std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        serde_json::from_str(&text).unwrap()
    }

    pub fn stage<'a>(status: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
        status["stages"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["name"] == name)
            .unwrap()
    }

    /// Polls `pylonloc status` until `pred` holds; panics with the logs after `timeout`.
    pub fn wait_for(
        &self,
        what: &str,
        timeout: Duration,
        pred: impl Fn(&serde_json::Value) -> bool,
    ) -> serde_json::Value {
        let start = Instant::now();
        loop {
            if let Some(s) = self.status() {
                if pred(&s) {
                    return s;
                }
            }
            if start.elapsed() > timeout {
                panic!(
                    "timed out waiting for {what}\nstatus: {:?}\nstderr:\n{}",
                    self.status(),
                    self.stderr.lock().unwrap().join("\n")
                );
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The launcher's exit status, if it has exited.
    pub fn try_wait(&mut self) -> Option<ExitStatus> {
        self.child
            .as_mut()
            .and_then(|c| c.try_wait().ok().flatten())
    }

    /// Waits for the launcher to end by itself (a stage with `ends_run` finished).
    pub fn wait_exit(&mut self, timeout: Duration) -> ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(status) = self.try_wait() {
                return status;
            }
            assert!(
                start.elapsed() < timeout,
                "the run did not end within {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// The launcher's output once it has exited by itself.
    pub fn stop_exited(&mut self) -> Stopped {
        let mut child = self.child.take().expect("the launcher was already stopped");
        let status = child.wait().expect("wait for the launcher");
        std::thread::sleep(Duration::from_millis(100));
        Stopped {
            status,
            stdout: self.stdout.lock().unwrap().join("\n"),
            stderr: self.stderr.lock().unwrap().join("\n"),
        }
    }

    /// Sends SIGINT (as Ctrl-C does) and waits for the launcher to exit.
    pub fn stop(&mut self) -> Stopped {
        let mut child = self.child.take().unwrap();
        signal(child.id(), libc::SIGINT);
        let deadline = Instant::now() + Duration::from_secs(30);
        let status = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break status;
            }
            assert!(
                Instant::now() < deadline,
                "launcher did not stop after SIGINT"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        // Let the output threads drain.
        std::thread::sleep(Duration::from_millis(100));
        Stopped {
            status,
            stdout: self.stdout.lock().unwrap().join("\n"),
            stderr: self.stderr.lock().unwrap().join("\n"),
        }
    }

    /// Sequence numbers the sink logged (`seq_log = "{dir}/seq.log"`).
    pub fn seq_log(&self) -> Vec<u64> {
        read_seq_log(&self.path("seq.log"))
    }

    /// Every field of every line the sink logged (`seq points latency_us stamp_ns x y
    /// z yaw`).
    pub fn sink_lines(&self) -> Vec<Vec<f64>> {
        std::fs::read_to_string(self.path("seq.log"))
            .unwrap_or_default()
            .lines()
            .map(|l| {
                l.split_whitespace()
                    .filter_map(|f| f.parse().ok())
                    .collect()
            })
            .collect()
    }

    /// `(seq, points)` of every cloud the sink logged.
    pub fn sink_clouds(&self) -> Vec<(u64, usize)> {
        std::fs::read_to_string(self.path("seq.log"))
            .unwrap_or_default()
            .lines()
            .filter_map(|l| {
                let mut f = l.split_whitespace();
                Some((f.next()?.parse().ok()?, f.next()?.parse().ok()?))
            })
            .collect()
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        // A failed test must not leave a pipeline running: the stages follow the
        // launcher (parent-death signal).
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

pub fn read_seq_log(path: &Path) -> Vec<u64> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.split_whitespace().next()?.parse().ok())
        .collect()
}

/// Asserts that `seqs` is strictly increasing by one: nothing lost, nothing twice.
pub fn assert_contiguous(seqs: &[u64]) {
    assert!(!seqs.is_empty(), "no scan arrived");
    for w in seqs.windows(2) {
        assert!(w[1] != w[0], "scan {} arrived twice", w[0]);
        assert_eq!(w[1], w[0] + 1, "scans {}..{} lost", w[0] + 1, w[1]);
    }
}

pub fn signal(pid: u32, sig: i32) {
    unsafe {
        libc::kill(pid as libc::pid_t, sig);
    }
}

pub fn alive(pid: u32) -> bool {
    // Zombies count as gone: /proc/<pid>/stat state Z.
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => !stat
            .rsplit(')')
            .next()
            .unwrap_or("")
            .trim_start()
            .starts_with('Z'),
        Err(_) => false,
    }
}

/// Files of `domain` in /dev/shm and in iceoryx2's root directory, except the
/// domain's management segment, which iceoryx2 keeps by design and reuses.
pub fn stale_files(domain: &str) -> Vec<String> {
    let prefix = format!("pyl_{domain}_");
    let mut found = Vec::new();
    let mut scan = |dir: &Path| {
        let mut stack = vec![dir.to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
                let name = e.file_name().to_string_lossy().to_string();
                if e.path().is_dir() {
                    stack.push(e.path());
                } else if name.starts_with(&prefix) && !name.ends_with(".global_mgmt") {
                    found.push(e.path().display().to_string());
                }
            }
        }
    };
    scan(Path::new("/dev/shm"));
    scan(&std::env::temp_dir().join("iceoryx2"));
    found
}

fn collect(stream: impl std::io::Read + Send + 'static) -> Arc<Mutex<Vec<String>>> {
    let lines = Arc::new(Mutex::new(Vec::new()));
    let sink = lines.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines().map_while(Result::ok) {
            sink.lock().unwrap().push(line);
        }
    });
    lines
}

/// `pylonloc echo TOPIC --json` on a running pipeline: every message with the
/// moment it arrived here.
pub struct Echo {
    child: Child,
    pub lines: Arc<Mutex<Vec<(Instant, serde_json::Value)>>>,
}

impl Echo {
    pub fn start(p: &Pipeline, topic: &str) -> Self {
        let mut child = Command::new(PYLONLOC)
            .args(["echo", topic, "--json", "--timeout", "600", "--domain"])
            .arg(&p.domain)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start pylonloc echo");
        let stdout = child.stdout.take().unwrap();
        let lines = Arc::new(Mutex::new(Vec::new()));
        let sink = lines.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Ok(v) = serde_json::from_str(&line) {
                    sink.lock().unwrap().push((Instant::now(), v));
                }
            }
        });
        Self { child, lines }
    }

    pub fn len(&self) -> usize {
        self.lines.lock().unwrap().len()
    }

    /// `(arrival, seq)` of every message so far.
    pub fn seqs(&self) -> Vec<(Instant, u64)> {
        self.lines
            .lock()
            .unwrap()
            .iter()
            .map(|(t, v)| (*t, v["seq"].as_u64().unwrap()))
            .collect()
    }
}

impl Drop for Echo {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The main job's launch file (`launch.toml`), runnable from a test's folder, with
/// `replace` applied as (from, to) pairs.
pub fn main_launch_file(replace: &[(&str, &str)]) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut toml = std::fs::read_to_string(root.join("launch.toml"))
        .unwrap()
        .replace(
            "\"scenarios/emi.toml\"",
            &format!("{:?}", root.join("scenarios/emi.toml")),
        );
    for (from, to) in replace {
        assert!(toml.contains(from), "launch.toml has no `{from}`");
        toml = toml.replace(from, to);
    }
    toml
}

/// A `record` stage writing the simulated flight's topics to `{dir}/flight.mcap`,
/// passing fuse's `scan_done` on as `recorded`.
pub const RECORD_STAGE: &str = r#"
[stages.record]
executable = "record"
inputs = { scan = "scan", gps = "gps", fcu = "fcu", estimate = "estimate", gps_only = "gps_only", clusters = "clusters", fix = "fix", scan_done = "scan_done" }
outputs = { recorded = "recorded" }
[stages.record.params]
file = "{dir}/flight.mcap"
"#;

/// `main_launch_file` replacements that pace the lockstep simulator by the
/// recorder's `recorded` (with `RECORD_STAGE`): a recorder starved of CPU under the
/// suite's load then slows the flight instead of losing messages from its full
/// input buffers, so the file holds every one.
pub const PACED_BY_RECORDER: [(&str, &str); 2] = [
    (
        "scan_done = \"estimate\"",
        "scan_done = \"estimate\"\nrecorded = \"estimate\"",
    ),
    (
        "inputs = { done = \"scan_done\" }",
        "inputs = { done = \"recorded\" }",
    ),
];

/// source -> relay -> sink, full-size clouds at `rate_hz`.
pub fn chain(rate_hz: f64, extra_source_params: &str) -> String {
    format!(
        r#"
[pipeline]
namespace = "uav1"
stop_timeout_ms = 3000

[topics]
scan = "cloud"
relayed = "cloud"

[stages.source]
executable = "synth-source"
outputs = {{ out = "scan" }}
[stages.source.params]
points = 262144
rate_hz = {rate_hz}
{extra_source_params}

[stages.relay]
executable = "relay"
inputs = {{ in = "scan" }}
outputs = {{ out = "relayed" }}
restart = {{ policy = "on-failure", max_restarts = 5, backoff_ms = 100 }}
[stages.relay.params]
tag = "v1"

[stages.sink]
executable = "sink"
inputs = {{ in = "relayed" }}
[stages.sink.params]
seq_log = "{{dir}}/seq.log"
"#
    )
}

/// A loopback UDP port nothing listens on (free when asked; tests bind it at once).
pub fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free loopback port")
        .port()
}

/// Launches `toml` (as `broken.toml` in a new temporary folder, `{dir}` replaced by
/// that folder) for 2 s with `args`, in its own domain.
pub fn launch_file(
    test: &str,
    toml: &str,
    args: &[&str],
) -> (std::process::Output, String, tempfile::TempDir) {
    build_stage_binaries();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("broken.toml");
    std::fs::write(
        &file,
        toml.replace("{dir}", &dir.path().display().to_string()),
    )
    .unwrap();
    let domain = domain(test);
    let out = Command::new(PYLONLOC)
        .arg("launch")
        .arg(&file)
        .args(["--duration", "2", "--out"])
        .arg(dir.path().join("out"))
        .args(args)
        .env("PYLONLOC_DOMAIN", &domain)
        .output()
        .unwrap();
    (out, domain, dir)
}

/// Launches `toml` as [`launch_file`] does and expects a refusal that names the
/// line of the first line containing `needle` and every one of `expect`, with no
/// stage started and no shared memory created.
pub fn assert_launch_refused(test: &str, toml: &str, needle: &str, expect: &[&str]) {
    let (out, domain, _dir) = launch_file(test, toml, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "`{needle}` was accepted: {err}");
    let line = toml
        .lines()
        .position(|l| l.contains(needle))
        .unwrap_or_else(|| panic!("`{needle}` is not in the launch file"))
        + 1;
    assert!(err.contains(&format!("broken.toml:{line}:")), "{err}");
    for e in expect {
        assert!(err.contains(e), "expected `{e}` in: {err}");
    }
    assert!(!err.contains("started `"), "a stage was started: {err}");
    assert!(stale_files(&domain).is_empty(), "shared memory was created");
}

/// A loopback TCP port nothing listens on (free when asked).
pub fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free loopback port")
        .port()
}

/// A Python client from `tests/fixtures` that prints `ready` once it listens, then
/// one JSON object per line of what it received. Its output is read as it comes:
/// a client blocked on a full pipe (64 KiB, about a hundred estimates) would stop
/// taking samples and lose the rest.
pub struct JsonClient {
    child: Child,
    lines: std::thread::JoinHandle<Vec<serde_json::Value>>,
}

impl JsonClient {
    /// Starts `tests/fixtures/<fixture>` with `args` and waits for its `ready`.
    pub fn spawn(python: &str, fixture: &str, args: &[&str]) -> Self {
        Self::spawn_with(python, &[], fixture, args)
    }

    /// The same with any interpreter (`node`) and environment.
    pub fn spawn_with(
        program: &str,
        env: &[(&str, &std::ffi::OsStr)],
        fixture: &str,
        args: &[&str],
    ) -> Self {
        let script = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures")
            .join(fixture);
        let mut child = Command::new(program)
            .envs(env.iter().copied())
            .arg(script)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        assert_eq!(
            lines.next().and_then(Result::ok).as_deref(),
            Some("ready"),
            "{fixture} did not start"
        );
        let lines = std::thread::spawn(move || {
            lines
                .map_while(Result::ok)
                .map(|l| serde_json::from_str(&l).unwrap())
                .collect()
        });
        Self { child, lines }
    }

    /// Ends a client that would not end by itself; what it printed after `ready`.
    pub fn kill(mut self) -> Vec<serde_json::Value> {
        let _ = self.child.kill();
        let _ = self.child.wait();
        self.lines.join().unwrap()
    }

    /// Everything it printed after `ready`, once it has exited successfully.
    pub fn finish(self) -> Vec<serde_json::Value> {
        let received = self.lines.join().unwrap();
        let out = self.child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        received
    }
}

/// Checks that `m`, an Odometry decoded by an independent client (`position`,
/// `orientation` as x, y, z, w, `pose_covariance`), is the estimate `r` of the
/// run's TUM file.
pub fn assert_odometry_is(r: &pylonloc_common::eval::tum::Stamped, m: &serde_json::Value) {
    use nalgebra::{Quaternion, UnitQuaternion};
    for i in 0..3 {
        let v = m["position"][i].as_f64().unwrap();
        assert!((r.p[i] - v).abs() < 2e-6, "{r:?} vs {m}");
    }
    let q: Vec<f64> = (0..4)
        .map(|i| m["orientation"][i].as_f64().unwrap())
        .collect();
    let q = UnitQuaternion::from_quaternion(Quaternion::new(q[3], q[0], q[1], q[2]));
    let dyaw = q.euler_angles().2 - r.rpy[2];
    assert!(dyaw.sin().abs() < 1e-5 && dyaw.cos() > 0.0, "{r:?} vs {m}");
    let cov = m["pose_covariance"].as_array().unwrap();
    assert_eq!(cov.len(), 36);
    let var = |i: usize| cov[i].as_f64().unwrap();
    assert!(var(0) > 0.0 && var(7) > 0.0 && var(35) > 0.0, "{m}");
}

/// Runs `cmd` and returns its standard output, failing with its standard error
/// when it does not succeed.
pub fn output_of(cmd: &mut Command) -> Vec<u8> {
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// The JSON a successful command printed; its stderr when it failed.
pub fn stdout_json(out: &std::process::Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}
