//! Stages on chosen CPUs with a chosen scheduling policy (launch.toml `cpus`,
//! `priority`, `nice`): what the kernel says of the stage's process, read back
//! from `/proc/<pid>/status` and `sched_getscheduler`, after a start, a kill -9
//! restart and a swap; and what a launch file the machine refuses gets. Real
//! processes, one iceoryx2 domain per test.

mod support;

use std::time::Duration;

use support::{assert_launch_refused, chain_file, launch_file, signal, Pipeline};

/// The CPUs a process may run on, as `/proc/<pid>/status` lists them.
fn cpus_allowed(pid: u64) -> String {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find_map(|l| l.strip_prefix("Cpus_allowed_list:"))
        .map(|s| s.trim().to_owned())
        .unwrap()
}

fn policy(pid: u64) -> (i32, i32) {
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: queries of another process, errors as -1.
    let policy = unsafe { libc::sched_getscheduler(pid as libc::pid_t) };
    unsafe { libc::sched_getparam(pid as libc::pid_t, &mut param) };
    (policy, param.sched_priority)
}

/// The highest CPU this test may use: a stage pinned there is not where it would
/// run anyway on a machine with more than one.
fn last_cpu() -> usize {
    let list = cpus_allowed(std::process::id() as u64);
    list.split(',')
        .filter_map(|r| r.rsplit('-').next()?.parse().ok())
        .max()
        .unwrap()
}

fn relay_pid(s: &serde_json::Value) -> Option<u64> {
    Pipeline::stage(s, "relay")["pid"].as_u64()
}

#[test]
fn a_stage_keeps_its_cpus_and_policy_across_a_kill_and_a_swap() {
    let cpu = last_cpu();
    // The real-time policy needs CAP_SYS_NICE (CI runs as root); without it the
    // test asks for what any user may: a higher nice value.
    let root = unsafe { libc::geteuid() } == 0;
    let (file, expected) = if root {
        let rr: toml_edit::InlineTable = [
            ("policy", toml_edit::Value::from("rr")),
            ("level", 5.into()),
        ]
        .into_iter()
        .collect();
        (
            chain_file(20.0, "").set("stages.relay.priority", rr),
            (libc::SCHED_RR, 5),
        )
    } else {
        (
            chain_file(20.0, "").set("stages.relay.nice", 5),
            (libc::SCHED_OTHER, 0),
        )
    };
    let toml = file.text();
    // The CPUs come from the command line, as any other key can.
    let cpus_arg = format!("relay.cpus={cpu}");
    let mut p = Pipeline::start("placement", &toml, &["--set", &cpus_arg]);
    let check = |pid: u64, when: &str| {
        assert_eq!(cpus_allowed(pid), cpu.to_string(), "{when}");
        assert_eq!(policy(pid), expected, "{when}");
    };
    let first = p.wait_for("the relay running", Duration::from_secs(20), |s| {
        relay_pid(s).is_some()
    });
    let pid = relay_pid(&first).unwrap();
    check(pid, "at start");
    // The launcher's status shows what the kernel has, the unpinned source too.
    let shown = Pipeline::stage(&first, "relay")["placement"]
        .as_str()
        .unwrap();
    let sched_shown = if root { "rr 5" } else { "nice 5" };
    assert_eq!(shown, format!("cpus {cpu} {sched_shown}"), "{first}");
    let source = Pipeline::stage(&first, "source")["placement"]
        .as_str()
        .unwrap();
    assert!(
        source.starts_with("cpus ") && !source.contains("rr"),
        "{source}"
    );

    signal(pid as u32, libc::SIGKILL);
    let after = p.wait_for("the relay restarted", Duration::from_secs(20), |s| {
        relay_pid(s).is_some_and(|q| q != pid)
    });
    let restarted = relay_pid(&after).unwrap();
    check(restarted, "after a kill -9 restart");

    let out = p.cli(&["swap", "relay", "--set", "tag=v2"]);
    assert!(
        out.status.success(),
        "swap failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let swapped = p.wait_for("the relay swapped", Duration::from_secs(20), |s| {
        Pipeline::stage(s, "relay")["swaps"].as_u64() == Some(1)
            && relay_pid(s).is_some_and(|q| q != restarted)
    });
    check(relay_pid(&swapped).unwrap(), "after a swap");
    let out = p.stop();
    assert!(out.status.success(), "{}", out.stderr);
    assert!(
        out.stderr
            .contains(&format!("stage `relay` placed: cpus {cpu}")),
        "{}",
        out.stderr
    );
}

#[test]
fn a_cpu_the_machine_lacks_is_refused_naming_the_stage_and_line() {
    let toml = support::chain_file(20.0, "")
        .set("stages.relay.cpus", support::ints(&[1000]))
        .text();
    assert_launch_refused(
        "placement-missing-cpu",
        &toml,
        "cpus = [1000]",
        &[
            "stages.relay",
            "CPU [1000] not available",
            "sched_required = false",
        ],
    );
    // A malformed set is refused as it is read.
    let toml = support::chain_file(20.0, "")
        .set("stages.relay.cpus", "3-1")
        .text();
    assert_launch_refused(
        "placement-bad-cpus",
        &toml,
        "cpus = \"3-1\"",
        &["stages.relay.cpus", "backwards"],
    );
}

#[test]
fn a_refused_placement_that_is_not_required_is_a_warning_and_the_stage_runs() {
    let toml = support::chain_file(20.0, "")
        .set("stages.relay.cpus", support::ints(&[1000]))
        .set("stages.relay.sched_required", false)
        .text();
    let (out, _domain, dir) = launch_file("placement-fallback", &toml, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("broken.toml:")
            && err.contains("stages.relay: cpus = \"1000\"")
            && err.contains("runs without it"),
        "no warning: {err}"
    );
    // The relay ran and passed scans on.
    let seqs = support::read_seq_log(&dir.path().join("seq.log"));
    assert!(
        seqs.len() >= 5,
        "{} scans reached the sink: {err}",
        seqs.len()
    );
}
