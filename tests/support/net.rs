//! Loopback ports and clients on them that print what they receive as JSON.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// A loopback UDP port nothing listens on (free when asked; tests bind it at once).
pub fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free loopback port")
        .port()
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
