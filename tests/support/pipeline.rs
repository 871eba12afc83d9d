//! A pipeline under test: the real launcher in its own domain and folder, its
//! status and topics read through its CLI (`pylonloc status`, `pylonloc echo`).

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use super::*;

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
