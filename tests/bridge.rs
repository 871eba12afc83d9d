//! The link beyond one machine: a simulated UAV's bridge and a ground station's,
//! two pylonloc pipelines in separate iceoryx2 domains joined over zenoh on
//! loopback; the remote `echo` and `status`; an independent zenoh client (Python's
//! eclipse-zenoh, decoding with rosbags' own message definitions).

mod support;

use std::process::Command;
use std::time::{Duration, Instant};

use pylonloc_common::eval::tum::{self, Stamped};
use support::{Echo, JsonClient, LaunchFile, Pipeline, PYLONLOC};

/// The main job with a bridge on the estimate, baseline, fixes and scan, as
/// `uav7`, listening on `listen` and connecting to `connect` (HOST:PORT, "":
/// nowhere).
fn uav(listen: &str, connect: &str) -> LaunchFile {
    let connect = if connect.is_empty() {
        String::new()
    } else {
        format!("\"tcp/{connect}\"")
    };
    let inputs = ["estimate", "gps_only", "fix", "scan"].map(|t| (t, t));
    LaunchFile::main()
        .stage("bridge", "bridge", &inputs, &[])
        .params(
            "bridge",
            &format!(
                "uav = \"uav7\"\nlink = {{ mode = \"peer\", listen = [\"tcp/{listen}\"], connect = [{connect}] }}"
            ),
        )
}

/// `uav`'s flight in real time, shortened to `duration_s` with a quarter of the
/// scan's columns.
fn in_real_time(file: LaunchFile, duration_s: u32) -> String {
    file.set("stages.sim.params.pacing", "realtime")
        .set(
            "stages.sim.params.set",
            support::array(&[&format!("duration_s={duration_s}"), "lidar.columns=512"]),
        )
        .text()
}

/// A ground station whose bridge listens on `listen` (HOST:PORT) and publishes
/// uav7's estimate on its own topic `uav7_estimate`.
fn ground(listen: &str) -> String {
    LaunchFile::new()
        .set("pipeline.namespace", "ground")
        .topic("uav7_estimate", "estimate")
        .stage(
            "bridge",
            "bridge",
            &[],
            &[("remote_estimate", "uav7_estimate")],
        )
        // The test stops this process on purpose (a link that stalls).
        .set("stages.bridge.liveness_ms", 0)
        .params(
            "bridge",
            &format!(
                "uav = \"ground\"\nlink = {{ mode = \"peer\", listen = [\"tcp/{listen}\"] }}\n\
                 status_hz = 0.0\nreceive = {{ remote_estimate = \"uav7/estimate\" }}"
            ),
        )
        .text()
}

/// `127.0.0.1:port`.
fn lo(port: u16) -> String {
    format!("127.0.0.1:{port}")
}

/// Waits for `pred`; on a timeout, fails with the logs of `pipelines`.
fn wait_until(what: &str, timeout: Duration, pipelines: &[&Pipeline], pred: impl Fn() -> bool) {
    let start = Instant::now();
    while !pred() {
        if start.elapsed() > timeout {
            let logs: Vec<String> = pipelines
                .iter()
                .map(|p| format!("--- {}:\n{}", p.domain, p.stderr.lock().unwrap().join("\n")))
                .collect();
            panic!("timed out waiting for {what}\n{}", logs.join("\n"));
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits for `n` more messages on `echo` than it has now, then checks that after
/// the first second of them (at 100 Hz; the link may still be settling: zenoh peers
/// that connect to each other both ways keep one of the two connections) they
/// arrived in order, at the published rate: at most 1 % lost. The link is best
/// effort by design, and with the whole suite on two cores zenoh's sending thread
/// can be starved long enough to drop one; alone here, none is lost.
fn receives_in_order(
    what: &str,
    echo: &Echo,
    n: usize,
    timeout: Duration,
    pipelines: &[&Pipeline],
) {
    let from = echo.len();
    wait_until(what, timeout, pipelines, || echo.len() >= from + n);
    let seqs: Vec<u64> = echo.seqs().into_iter().map(|(_, s)| s).collect();
    let settled = &seqs[from + 100..];
    assert!(
        settled.windows(2).all(|w| w[0] < w[1]),
        "out of order or repeated: {settled:?}"
    );
    at_most_one_percent_lost(settled);
}

/// Of the sequence numbers from the first of `seqs` to its last, at most 1 % are
/// missing.
fn at_most_one_percent_lost(seqs: &[u64]) {
    let sent = seqs[seqs.len() - 1] - seqs[0] + 1;
    let lost = sent - seqs.len() as u64;
    assert!(lost * 100 <= sent, "{lost} of {sent} lost: {seqs:?}");
}

/// Whatever happened to the link, the bridge kept up with the pipeline: it sent
/// (at least 99 % of) every estimate the run made, as the eval stage recorded them,
/// and it was never restarted. (Its downsampled clouds are best effort on a loaded
/// machine, as every cloud input is.)
fn assert_uav_missed_nothing(flight: &Pipeline, stderr: &str) {
    let report = flight.final_report();
    assert_eq!(
        Pipeline::stage(&report["status"], "bridge")["restarts"],
        0,
        "{stderr}"
    );
    let estimates = tum::read(&flight.path("out/stamped_traj_estimate.txt"))
        .unwrap()
        .len() as u64;
    let sent: u64 = stderr
        .split("bridge: estimate sent ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no estimate count from the bridge: {stderr}"));
    assert!(
        sent * 100 >= estimates * 99,
        "the bridge sent {sent} of {estimates} estimates\n{stderr}"
    );
}

#[test]
fn a_ground_station_gets_the_estimate_live_and_the_link_comes_back_by_itself() {
    support::build_stage_binaries();
    let (ground_port, uav_port) = (support::free_tcp_port(), support::free_tcp_port());
    let mut ground_a = Pipeline::start("bridge-ground-a", &ground(&lo(ground_port)), &[]);
    let echo_a = Echo::start(&ground_a, "uav7_estimate");
    let mut flight = Pipeline::spawn(
        "bridge-uav",
        &in_real_time(uav(&lo(uav_port), &lo(ground_port)), 30),
        &[],
    );
    // At the published rate: after the first ones, every estimate, in order.
    receives_in_order(
        "300 estimates at the ground station",
        &echo_a,
        300,
        Duration::from_secs(90),
        &[&ground_a, &flight],
    );
    let first = echo_a.lines.lock().unwrap()[0].1.clone();
    assert_eq!(first["topic"], "ground/uav7_estimate", "{first}");
    assert_eq!(first["frame_id"], "uav1/pylonloc_origin", "{first}");
    assert!(
        first["payload"]["x"].as_f64().unwrap().is_finite(),
        "{first}"
    );

    // The UAV's status and topics, asked of its bridge from here.
    let remote = format!("tcp/127.0.0.1:{uav_port}");
    let out = support::output_of(
        Command::new(PYLONLOC).args(["status", "--remote", &remote, "--uav", "uav7", "--json"]),
    );
    let status: serde_json::Value = serde_json::from_slice(&out).unwrap();
    assert_eq!(status["domain"], flight.domain.as_str());
    for stage in ["sim", "filter", "segment", "icp", "fuse", "bridge"] {
        assert_eq!(
            Pipeline::stage(&status, stage)["state"],
            "running",
            "{stage}"
        );
    }
    let out = support::output_of(
        Command::new(PYLONLOC)
            .args(["echo", "estimate", "--remote", &remote, "--uav", "uav7"])
            .args(["-n", "5", "--json"]),
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 5);
    for l in &lines {
        assert_eq!(l["key"], "pylonloc/uav7/estimate");
        assert_eq!(l["schema"], "nav_msgs/msg/Odometry");
        assert_eq!(l["payload"]["header"]["frame_id"], "uav1/pylonloc_origin");
        assert_eq!(l["payload"]["child_frame_id"], "uav1/fcu");
        assert!(l["published_ns"].as_u64().unwrap() > 0, "{l}");
    }

    // A stalled link: the ground station's bridge stops reading for 2 s.
    let pid = |p: &Pipeline| {
        let s = p.status().unwrap();
        Pipeline::stage(&s, "bridge")["pid"].as_u64().unwrap() as u32
    };
    let ground_bridge = pid(&ground_a);
    support::signal(ground_bridge, libc::SIGSTOP);
    std::thread::sleep(Duration::from_secs(2));
    support::signal(ground_bridge, libc::SIGCONT);
    let before = echo_a.len();
    wait_until(
        "estimates after the stall",
        Duration::from_secs(30),
        &[&ground_a, &flight],
        || echo_a.len() >= before + 100,
    );

    // A lost link: the ground station goes away, and a new one takes its address.
    ground_a.stop();
    drop(echo_a);
    std::thread::sleep(Duration::from_secs(2));
    let mut ground_b = Pipeline::start("bridge-ground-b", &ground(&lo(ground_port)), &[]);
    let echo_b = Echo::start(&ground_b, "uav7_estimate");
    receives_in_order(
        "the UAV to reconnect by itself",
        &echo_b,
        300,
        Duration::from_secs(30),
        &[&ground_b, &flight],
    );

    let status = flight.wait_exit(Duration::from_secs(120));
    let out = flight.stop_exited();
    ground_b.stop();
    assert!(status.success(), "{}", out.stderr);
    // Through the stall and the loss, the UAV's own consumers missed nothing.
    assert_uav_missed_nothing(&flight, &out.stderr);
}

#[test]
fn eclipse_zenoh_from_python_receives_and_decodes_the_estimate() {
    let Some(python) = support::python_with(&["zenoh", "rosbags"]) else {
        return;
    };
    support::build_stage_binaries();
    let port = support::free_tcp_port();
    // In real time, at the rate the estimate is published; a lockstep flight
    // publishes faster than a Python callback takes samples, and a best-effort link
    // rightly drops what its reader cannot keep up with.
    let toml = in_real_time(uav(&lo(port), ""), 8);
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut p = Pipeline::spawn("bridge-python", &toml, &[]);
    // The UAV listens; the client may only connect once the bridge runs.
    p.wait_for("the bridge running", Duration::from_secs(60), |s| {
        Pipeline::stage(s, "bridge")["state"] == "running"
    });
    let client = JsonClient::spawn(
        &python,
        "zenoh_estimate.py",
        &[&endpoint, "pylonloc/uav7/estimate", "300", "120"],
    );
    let received = client.finish();
    let status = p.wait_exit(Duration::from_secs(300));
    let run = p.stop_exited();
    assert!(status.success(), "{}", run.stderr);
    assert_eq!(received.len(), 300, "{}", run.stderr);

    // Each one is an estimate of the run, field for field (eval's TUM file).
    let rows = tum::read(&p.path("out/stamped_traj_estimate.txt")).unwrap();
    let mut seqs = Vec::new();
    for m in &received {
        assert_eq!(m["magic"], "PYL");
        assert_eq!(m["version"], 1);
        assert_eq!(m["encoding"], "application/cdr;nav_msgs/msg/Odometry");
        assert_eq!(m["stamp_ns"], m["ros_stamp_ns"]);
        assert_eq!(m["frame_id"], "uav1/pylonloc_origin");
        assert_eq!(m["child_frame_id"], "uav1/fcu");
        let t = m["stamp_ns"].as_u64().unwrap() as f64 * 1e-9;
        let r: &Stamped = rows
            .iter()
            .find(|r| (r.t - t).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no estimate at {t}: {m}"));
        support::assert_odometry_is(r, m);
        assert!(m["published_ns"].as_u64().unwrap() > 0);
        seqs.push(m["seq"].as_u64().unwrap());
    }
    // In order and, after its first second (the client's session settling), at
    // the published rate (best effort: at most 1 % lost with the whole suite on two
    // cores).
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "{seqs:?}");
    at_most_one_percent_lost(&seqs[100..]);
}

#[test]
fn a_bad_bridge_parameter_is_refused_with_its_line_before_anything_starts() {
    let receive: toml_edit::InlineTable = [("remote_fix", "uav2/fix")].into_iter().collect();
    for (key, value, needle, expect) in [
        (
            "uav",
            "uav*".into(),
            "uav*",
            "uav: `uav*` must be a non-empty run",
        ),
        (
            "link.listen",
            support::array(&["tcp/127.0.0.1"]),
            "\"tcp/127.0.0.1\"",
            "`tcp/127.0.0.1` is not a zenoh endpoint",
        ),
        (
            "link.mode",
            "server".into(),
            "\"server\"",
            "mode `server` is not one of peer, client, router",
        ),
        (
            "receive",
            toml_edit::Value::InlineTable(receive),
            "remote_fix",
            "receive.remote_fix: is not an output of the bridge",
        ),
    ] {
        let toml = uav(&lo(1), "")
            .set(&format!("stages.bridge.params.{key}"), value)
            .text();
        support::assert_launch_refused(
            "bridge-bad",
            &toml,
            needle,
            &["stages.bridge.params", expect],
        );
    }
}

/// Two network namespaces, a UAV and a ground station, joined by a veth pair
/// (10.213.0.1 and 10.213.0.2); removed on drop.
struct Hosts {
    uav: String,
    ground: String,
}

const UAV_IP: &str = "10.213.0.1";
const GROUND_IP: &str = "10.213.0.2";

impl Hosts {
    /// `None` (with the reason printed) where this test may not create them.
    fn create() -> Option<Self> {
        let id = std::process::id();
        let hosts = Hosts {
            uav: format!("pyl{id}u"),
            ground: format!("pyl{id}g"),
        };
        let made = Command::new("ip")
            .args(["netns", "add", &hosts.uav])
            .output();
        if !made.as_ref().is_ok_and(|o| o.status.success()) {
            let why = made.map_or_else(
                |e| e.to_string(),
                |o| String::from_utf8_lossy(&o.stderr).into_owned(),
            );
            support::skip(format_args!(
                "cannot create a network namespace ({})",
                why.trim()
            ));
            return None;
        }
        ip(&["netns", "add", &hosts.ground]);
        ip(&[
            "link",
            "add",
            "veth0",
            "netns",
            &hosts.uav,
            "type",
            "veth",
            "peer",
            "name",
            "veth0",
            "netns",
            &hosts.ground,
        ]);
        for (ns, addr) in [(&hosts.uav, UAV_IP), (&hosts.ground, GROUND_IP)] {
            ip(&[
                "-n",
                ns,
                "addr",
                "add",
                &format!("{addr}/30"),
                "dev",
                "veth0",
            ]);
            ip(&["-n", ns, "link", "set", "veth0", "up"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
        }
        Some(hosts)
    }

    /// Takes the UAV's end of the link down or up: nothing passes while it is down.
    fn link(&self, up: bool) {
        let state = if up { "up" } else { "down" };
        ip(&["-n", &self.uav, "link", "set", "veth0", state]);
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for ns in [&self.uav, &self.ground] {
            let _ = Command::new("ip").args(["netns", "del", ns]).output();
        }
    }
}

fn ip(args: &[&str]) {
    let out = Command::new("ip").args(args).output().unwrap();
    assert!(
        out.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn across_network_namespaces_a_cut_link_passes_nothing_and_comes_back_by_itself() {
    let Some(hosts) = Hosts::create() else {
        return;
    };
    support::build_stage_binaries();
    let mut ground = Pipeline::start_in(
        &hosts.ground,
        "bridge-ns-ground",
        &ground(&format!("{GROUND_IP}:7447")),
        &[],
    );
    let echo = Echo::start(&ground, "uav7_estimate");
    let mut flight = Pipeline::spawn_in(
        Some(&hosts.uav),
        "bridge-ns-uav",
        &in_real_time(
            uav(&format!("{UAV_IP}:7447"), &format!("{GROUND_IP}:7447")),
            50,
        ),
        &[],
    );
    receives_in_order(
        "300 estimates over the veth link",
        &echo,
        300,
        Duration::from_secs(90),
        &[&ground, &flight],
    );

    // Cut for longer than zenoh's 10 s lease, so both sides declare the session
    // lost; what was in flight when it went down has arrived after a second.
    hosts.link(false);
    std::thread::sleep(Duration::from_secs(1));
    let cut = echo.len();
    std::thread::sleep(Duration::from_secs(12));
    assert_eq!(echo.len(), cut, "estimates passed a link that was down");
    hosts.link(true);
    receives_in_order(
        "the UAV to reconnect by itself",
        &echo,
        300,
        Duration::from_secs(30),
        &[&ground, &flight],
    );

    let status = flight.wait_exit(Duration::from_secs(120));
    let out = flight.stop_exited();
    ground.stop();
    assert!(status.success(), "{}", out.stderr);
    assert_uav_missed_nothing(&flight, &out.stderr);
}
