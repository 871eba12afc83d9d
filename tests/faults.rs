//! Faults of the processes themselves: a hung stage, a launcher killed with
//! SIGKILL, a /dev/shm too small for the topics. Real processes, one iceoryx2
//! domain per test.

mod support;

use std::time::{Duration, Instant};

use support::{alive, chain, chain_file, signal, stale_files, Echo, Pipeline};

fn pid(status: &serde_json::Value, stage: &str) -> Option<u64> {
    Pipeline::stage(status, stage)["pid"].as_u64()
}

fn received(status: &serde_json::Value, stage: &str) -> u64 {
    Pipeline::stage(status, stage)["totals"]["received"]
        .as_u64()
        .unwrap_or(0)
}

#[test]
fn a_stopped_stage_is_noticed_by_its_silence_killed_and_restarted() {
    let toml = support::chain_file(20.0, "")
        .set("stages.relay.liveness_ms", 1000)
        .text();
    let mut p = Pipeline::start("hang", &toml, &[]);
    let before = p.wait_for("scans flowing", Duration::from_secs(20), |s| {
        received(s, "sink") >= 10
    });
    let relay = pid(&before, "relay").unwrap();
    let source = pid(&before, "source");

    // A hang, not a crash: the process exists but does nothing.
    signal(relay as u32, libc::SIGSTOP);
    let stopped_at = Instant::now();
    let after = p.wait_for("the hung relay replaced", Duration::from_secs(10), |s| {
        pid(s, "relay").is_some_and(|p| p != relay)
    });
    let noticed = stopped_at.elapsed();
    // Heartbeats come once a second; the limit is 1 s of silence.
    assert!(
        noticed < Duration::from_millis(3500),
        "took {noticed:?} to replace"
    );
    let relay_status = Pipeline::stage(&after, "relay");
    assert_eq!(relay_status["hangs"].as_u64(), Some(1), "{relay_status}");
    assert_eq!(relay_status["restarts"].as_u64(), Some(1), "{relay_status}");
    assert!(!alive(relay as u32), "the hung process is still there");
    assert_eq!(pid(&after, "source"), source, "the source was left alone");

    let flowing = received(&after, "sink");
    p.wait_for("scans after the restart", Duration::from_secs(10), |s| {
        received(s, "sink") >= flowing + 20
    });
    let seqs = p.seq_log();
    let out = p.stop();
    assert!(out.status.success(), "{}", out.stderr);
    assert!(
        out.stderr
            .contains(&format!("`relay` (pid {relay}) is hung: no heartbeat for")),
        "{}",
        out.stderr
    );
    // The scans of the silent second are gaps downstream, never repeats.
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "a repeat or reorder");
    let lost: u64 = seqs.windows(2).map(|w| w[1] - w[0] - 1).sum();
    assert!(lost > 0, "a second of silence at 20 Hz loses scans");
    assert!(lost <= 20 * 4, "lost {lost} scans: more than the hang");
    // And the launcher's log says so, not only `pylonloc status`.
    assert!(
        out.stderr.contains("`sink` lost "),
        "no warning of the lost scans: {}",
        out.stderr
    );
}

#[test]
fn a_stage_stopped_and_continued_within_its_liveness_goes_on_as_the_same_process() {
    // SIGCONT interrupts the stage's wait (EINTR); that is no reason to stop.
    let mut p = Pipeline::start("stop-cont", &chain(20.0, ""), &[]);
    let before = p.wait_for("scans flowing", Duration::from_secs(20), |s| {
        received(s, "sink") >= 10
    });
    let relay = pid(&before, "relay").unwrap();
    signal(relay as u32, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(500));
    signal(relay as u32, libc::SIGCONT);
    let flowing = received(&before, "sink");
    let after = p.wait_for("scans after the pause", Duration::from_secs(10), |s| {
        received(s, "sink") >= flowing + 40
    });
    let relay_status = Pipeline::stage(&after, "relay");
    assert_eq!(pid(&after, "relay"), Some(relay), "{relay_status}");
    assert_eq!(relay_status["state"], "running", "{relay_status}");
    assert_eq!(relay_status["restarts"].as_u64(), Some(0), "{relay_status}");
    let out = p.stop();
    assert!(out.status.success(), "{}", out.stderr);
}

#[test]
fn a_restarted_stage_does_not_publish_again_what_its_predecessor_published() {
    // One scan every two seconds: the relay killed right after relaying scan k is
    // back long before k + 1, and the first thing it receives is the source's
    // history, scan k, which it must not relay a second time.
    let mut p = Pipeline::start("no-repeats", &chain(0.5, ""), &[]);
    let relayed = Echo::start(&p, "relayed");
    let wait_len = |n: usize, what: &str| {
        let start = Instant::now();
        while relayed.len() < n {
            assert!(start.elapsed() < Duration::from_secs(20), "{what}");
            std::thread::sleep(Duration::from_millis(5));
        }
    };
    wait_len(2, "scans relayed before the kill");
    let relay = pid(&p.status().unwrap(), "relay").unwrap();
    wait_len(relayed.len() + 1, "a scan just relayed");
    signal(relay as u32, libc::SIGKILL);
    p.wait_for("the relay restarted", Duration::from_secs(10), |s| {
        pid(s, "relay").is_some_and(|p| p != relay)
    });
    wait_len(relayed.len() + 2, "scans relayed after the restart");
    let out = p.stop();
    assert!(out.status.success(), "{}", out.stderr);

    let seqs: Vec<u64> = relayed.seqs().iter().map(|(_, s)| *s).collect();
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "a repeat: {seqs:?}");
    // The history did reach the new relay, and was held back there.
    assert!(
        out.stderr
            .contains("was published by an earlier process of this stage; not sent again"),
        "{}",
        out.stderr
    );
}

#[test]
fn a_killed_launcher_takes_its_stages_along_and_a_new_launch_starts_cleanly() {
    let p = Pipeline::start("orphans", &chain(20.0, ""), &[]);
    let status = p.wait_for("scans flowing", Duration::from_secs(20), |s| {
        received(s, "sink") >= 5
    });
    let stages: Vec<u32> = ["source", "relay", "sink"]
        .iter()
        .map(|s| pid(&status, s).unwrap() as u32)
        .collect();
    signal(p.launcher_pid(), libc::SIGKILL);
    let killed = Instant::now();
    while stages.iter().any(|&s| alive(s)) {
        assert!(
            killed.elapsed() < Duration::from_secs(3),
            "stages outlived their launcher: {:?}",
            stages.iter().filter(|&&s| alive(s)).collect::<Vec<_>>()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(p);
    let domain = support::domain("orphans");
    let mut again = Pipeline::start("orphans", &chain(20.0, ""), &[]);
    again.wait_for(
        "scans through the new pipeline",
        Duration::from_secs(20),
        |s| received(s, "sink") >= 20,
    );

    // Worse: the launcher and every stage killed at once (a power cut of the
    // computer's processes) leaves everything behind for the next launch to clean.
    let status = again.status().unwrap();
    signal(again.launcher_pid(), libc::SIGKILL);
    for s in ["source", "relay", "sink"] {
        signal(pid(&status, s).unwrap() as u32, libc::SIGKILL);
    }
    let out = again.stop_exited();
    assert!(!out.stderr.contains("corrupted"), "{}", out.stderr);
    assert!(
        !stale_files(&domain).is_empty(),
        "the killed pipeline left nothing behind, so the cleanup below proves nothing"
    );
    drop(again);

    let mut third = Pipeline::start("orphans", &chain(20.0, ""), &[]);
    third.wait_for("scans after the cleanup", Duration::from_secs(20), |s| {
        received(s, "sink") >= 20
    });
    let seqs = third.seq_log();
    let out = third.stop();
    assert!(out.status.success(), "{}", out.stderr);
    assert!(
        out.stderr.contains("removed the resources of"),
        "{}",
        out.stderr
    );
    assert!(!out.stderr.contains("corrupted"), "{}", out.stderr);
    support::assert_contiguous(&seqs[1..]);
    assert_eq!(stale_files(&domain), Vec::<String>::new());
}

#[test]
fn a_dev_shm_too_small_for_the_topics_is_refused_before_anything_starts() {
    // Each topic of the largest capacity (2^24 points) takes about 7.5 GB: declare
    // enough of them to need more than /dev/shm has free.
    let free = shm_free_bytes();
    let topics = free / 7_000_000_000 + 2;
    let toml = (0..topics)
        .fold(chain_file(20.0, ""), |file, i| {
            let topic: toml_edit::InlineTable = [
                ("kind", toml_edit::Value::from("cloud")),
                ("capacity", (1i64 << 24).into()),
            ]
            .into_iter()
            .collect();
            file.set(&format!("topics.big{i}"), topic)
        })
        .text();
    let mut p = Pipeline::spawn("shm-small", &toml, &[]);
    let status = p.wait_exit(Duration::from_secs(30));
    let out = p.stop_exited();
    assert!(!status.success());
    assert!(
        out.stderr.contains("/dev/shm has") && out.stderr.contains("the pipeline needs up to"),
        "{}",
        out.stderr
    );
    assert!(
        !out.stderr.contains("started `"),
        "a stage started: {}",
        out.stderr
    );
    assert_eq!(stale_files(&p.domain), Vec::<String>::new());
}

fn shm_free_bytes() -> u64 {
    let mut st: libc::statvfs = unsafe { std::mem::zeroed() };
    // SAFETY: a NUL-terminated path and a valid out-pointer.
    assert_eq!(unsafe { libc::statvfs(c"/dev/shm".as_ptr(), &mut st) }, 0);
    st.f_bavail as u64 * st.f_frsize as u64
}
