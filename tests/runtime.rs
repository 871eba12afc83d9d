//! The dataflow runtime end to end: real processes, real iceoryx2 services, each
//! test in its own domain.

mod support;

use std::time::{Duration, Instant};

use support::{alive, assert_contiguous, chain, stale_files, Pipeline};

#[test]
fn every_stage_runs_in_its_own_process_and_every_scan_arrives() {
    let mut p = Pipeline::start("processes", &chain(20.0, ""), &[]);
    let status = p.wait_for("20 scans at the sink", Duration::from_secs(30), |s| {
        Pipeline::stage(s, "sink")["totals"]["received"].as_u64() >= Some(20)
    });
    let pids: Vec<u64> = status["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["pid"].as_u64().unwrap())
        .collect();
    let mut unique = pids.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), 3, "pids {pids:?}");
    assert!(!pids.contains(&(p.launcher_pid() as u64)));

    let stopped = p.stop();
    assert!(stopped.status.success(), "{}", stopped.stderr);
    assert_contiguous(&p.seq_log());
    // The final report names every stage with its latency.
    let report = p.final_report();
    let sink = Pipeline::stage(&report["status"], "sink");
    assert!(sink["stats"]["latency_samples"].as_u64().unwrap() >= 20);
    assert!(sink["stats"]["latency_p50_us"].as_f64().unwrap() > 0.0);
    assert_eq!(sink["totals"]["gaps"].as_u64(), Some(0));
}

#[test]
fn a_killed_middle_stage_is_restarted_while_source_and_sink_keep_running() {
    let mut p = Pipeline::start("kill", &chain(20.0, ""), &[]);
    let before = p.status().unwrap();
    let pid = |s: &serde_json::Value, name| Pipeline::stage(s, name)["pid"].as_u64().unwrap();
    let relay = pid(&before, "relay");
    let sink_received = Pipeline::stage(&before, "sink")["totals"]["received"]
        .as_u64()
        .unwrap();

    support::signal(relay as u32, libc::SIGKILL);
    let killed = Instant::now();
    let after = p.wait_for("relay restarted", Duration::from_secs(5), |s| {
        Pipeline::stage(s, "relay")["pid"]
            .as_u64()
            .is_some_and(|p| p != relay)
    });
    let restart = killed.elapsed();
    assert!(restart < Duration::from_secs(1), "restart took {restart:?}");
    assert_eq!(
        Pipeline::stage(&after, "relay")["restarts"].as_u64(),
        Some(1)
    );
    assert_eq!(pid(&after, "source"), pid(&before, "source"));
    assert_eq!(pid(&after, "sink"), pid(&before, "sink"));

    // Scans flow again through the new relay.
    p.wait_for("scans after the restart", Duration::from_secs(10), |s| {
        Pipeline::stage(s, "sink")["totals"]["received"].as_u64() > Some(sink_received + 20)
    });
    let seqs = p.seq_log();
    let stopped = p.stop();
    assert!(stopped.status.success(), "{}", stopped.stderr);
    assert!(
        stopped.stderr.contains("killed by signal 9"),
        "{}",
        stopped.stderr
    );
    // Scans lost while the relay was down are gaps, never repeats.
    assert!(
        seqs.windows(2).all(|w| w[1] > w[0]),
        "sink saw a repeat or reordering"
    );
}

#[test]
fn a_swap_during_a_run_loses_no_scan_and_duplicates_none() {
    let mut p = Pipeline::start("swap", &chain(20.0, ""), &[]);
    p.wait_for("scans flowing", Duration::from_secs(20), |s| {
        Pipeline::stage(s, "sink")["totals"]["received"].as_u64() >= Some(10)
    });
    let old = Pipeline::stage(&p.status().unwrap(), "relay")["pid"]
        .as_u64()
        .unwrap();
    let out = p.cli(&["swap", "relay", "--set", "tag=v2"]);
    assert!(
        out.status.success(),
        "swap failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let said = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(said.contains(&format!("pid {old} ->")), "{said}");

    let after = p.wait_for("scans after the swap", Duration::from_secs(20), |s| {
        let relay = Pipeline::stage(s, "relay");
        relay["swaps"].as_u64() == Some(1)
            && relay["pid"].as_u64() != Some(old)
            && relay["stats"]["received"].as_u64() >= Some(20)
    });
    assert!(!alive(old as u32), "the old relay still runs");
    assert_eq!(
        Pipeline::stage(&after, "relay")["restarts"].as_u64(),
        Some(0)
    );
    let stopped = p.stop();
    assert!(
        stopped.stderr.contains("relay tag: v2"),
        "the new relay did not get its parameter"
    );
    assert_contiguous(&p.seq_log());
}

#[test]
fn ctrl_c_leaves_no_child_process_and_nothing_stale_in_shared_memory() {
    let mut p = Pipeline::start("ctrlc", &chain(20.0, ""), &[]);
    let domain = p.domain.clone();
    let status = p.status().unwrap();
    let pids: Vec<u32> = status["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["pid"].as_u64().unwrap() as u32)
        .collect();
    assert!(pids.iter().all(|&pid| alive(pid)));
    assert!(
        !stale_files(&domain).is_empty(),
        "the running pipeline should have shared memory"
    );

    let stopped = p.stop();
    assert!(stopped.status.success(), "{}", stopped.stderr);
    for pid in pids {
        assert!(!alive(pid), "stage pid {pid} survived Ctrl-C");
    }
    assert_eq!(stale_files(&domain), Vec::<String>::new());
    // Stopped in reverse start order.
    let order: Vec<&str> = stopped
        .stderr
        .lines()
        .filter(|l| l.contains("stopping:"))
        .collect();
    assert_eq!(order.len(), 3, "{}", stopped.stderr);
    assert!(
        order[0].starts_with("[sink]") && order[2].starts_with("[source]"),
        "{order:?}"
    );
}

#[test]
fn a_cloud_larger_than_the_capacity_is_refused_and_the_pipeline_keeps_running() {
    let mut p = Pipeline::start("oversize", &chain(20.0, "oversize_every = 4"), &[]);
    p.wait_for(
        "scans past several oversized ones",
        Duration::from_secs(30),
        |s| {
            Pipeline::stage(s, "source")["totals"]["errors"].as_u64() >= Some(3)
                && Pipeline::stage(s, "sink")["totals"]["received"].as_u64() >= Some(12)
        },
    );
    let status = p.status().unwrap();
    assert_eq!(
        Pipeline::stage(&status, "source")["restarts"].as_u64(),
        Some(0)
    );
    let stopped = p.stop();
    assert!(
        stopped.stderr.contains(
            "cloud of 262145 points on output `out` exceeds the capacity of 262144 points"
        ),
        "{}",
        stopped.stderr
    );
    // Exactly the oversized scans are missing downstream.
    let seqs = p.seq_log();
    assert!(
        seqs.iter().all(|s| s % 4 != 0),
        "an oversized scan got through"
    );
    for w in seqs.windows(2) {
        let expected = if (w[0] + 1) % 4 == 0 {
            w[0] + 2
        } else {
            w[0] + 1
        };
        assert_eq!(w[1], expected, "unexpected hole after {}", w[0]);
    }
}

#[test]
fn a_restarted_source_continues_the_sequence_instead_of_restarting_it() {
    let mut p = Pipeline::start("source-restart", &chain(20.0, ""), &[]);
    p.wait_for("scans flowing", Duration::from_secs(20), |s| {
        Pipeline::stage(s, "sink")["totals"]["received"].as_u64() >= Some(10)
    });
    let source = Pipeline::stage(&p.status().unwrap(), "source")["pid"]
        .as_u64()
        .unwrap();
    let before = *p.seq_log().last().unwrap();
    support::signal(source as u32, libc::SIGKILL);
    p.wait_for("scans from the new source", Duration::from_secs(10), |s| {
        let src = Pipeline::stage(s, "source");
        src["pid"].as_u64() != Some(source) && src["stats"]["published"].as_u64() >= Some(10)
    });
    p.stop();
    let seqs = p.seq_log();
    assert!(
        seqs.windows(2).all(|w| w[1] > w[0]),
        "the sequence went back: {seqs:?}"
    );
    let after: Vec<_> = seqs.iter().filter(|&&s| s > before).collect();
    assert!(after.len() >= 10, "{seqs:?}");
}

#[test]
fn a_stage_past_its_restart_limit_fails_for_good_and_the_launcher_says_so() {
    let toml = support::chain_file(20.0, "")
        .set("stages.relay.restart.max_restarts", 1)
        .text();
    let mut p = Pipeline::start("give-up", &toml, &[]);
    for round in 0..2 {
        let status = p.status().unwrap();
        let relay = Pipeline::stage(&status, "relay")["pid"].as_u64().unwrap();
        support::signal(relay as u32, libc::SIGKILL);
        p.wait_for("relay gone or back", Duration::from_secs(10), |s| {
            let r = Pipeline::stage(s, "relay");
            if round == 0 {
                r["state"] == "running" && r["pid"].as_u64() != Some(relay)
            } else {
                r["state"] == "failed"
            }
        });
    }
    // The rest keeps running: the source still publishes.
    let published = |s: &serde_json::Value| {
        Pipeline::stage(s, "source")["totals"]["published"]
            .as_u64()
            .unwrap()
    };
    let before = published(&p.status().unwrap());
    p.wait_for(
        "the source still publishing",
        Duration::from_secs(10),
        |s| published(s) > before + 5,
    );
    let stopped = p.stop();
    assert!(
        !stopped.status.success(),
        "exit code 0 although relay failed for good"
    );
    assert!(
        stopped.stderr.contains("failed for good: relay"),
        "{}",
        stopped.stderr
    );
}

#[test]
fn echo_prints_the_headers_of_a_topic_live() {
    let mut p = Pipeline::start("echo", &chain(20.0, ""), &[]);
    let out = p.cli(&["echo", "relayed", "-n", "3"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3, "{text}");
    let seqs: Vec<u64> = lines
        .iter()
        .map(|l| {
            assert!(l.starts_with("uav1/relayed seq="), "{l}");
            assert!(l.contains("262144 points"), "{l}");
            // Two stages passed: source (0) and relay (1).
            assert!(l.contains("trace=[0:") && l.contains(" 1:"), "{l}");
            l.split("seq=")
                .nth(1)
                .unwrap()
                .split(' ')
                .next()
                .unwrap()
                .parse()
                .unwrap()
        })
        .collect();
    assert!(seqs.windows(2).all(|w| w[1] > w[0]), "{seqs:?}");
    p.stop();
}

#[test]
fn a_cloud_topic_with_its_own_capacity_carries_larger_clouds_and_refuses_beyond_it() {
    let launch = r#"
[topics]
big = { kind = "cloud", capacity = 400000 }

[stages.source]
executable = "synth-source"
outputs = { out = "big" }
params = { points = 300000, rate_hz = 20.0, oversize_every = 3 }

[stages.sink]
executable = "sink"
inputs = { in = "big" }
params = { seq_log = "{dir}/seq.log" }
"#;
    let mut p = Pipeline::start("capacity", launch, &[]);
    p.wait_for("clouds past oversized ones", Duration::from_secs(30), |s| {
        Pipeline::stage(s, "source")["totals"]["errors"].as_u64() >= Some(2)
            && Pipeline::stage(s, "sink")["totals"]["received"].as_u64() >= Some(6)
    });
    let stopped = p.stop();
    assert!(
        stopped.stderr.contains(
            "cloud of 400001 points on output `out` exceeds the capacity of 400000 points"
        ),
        "{}",
        stopped.stderr
    );
    let lines = p.sink_clouds();
    assert!(lines.len() >= 6, "{lines:?}");
    // Larger than the default capacity (262,144), whole, and never an oversized one.
    assert!(lines.iter().all(|&(_, n)| n == 300_000), "{lines:?}");
    assert!(lines.iter().all(|&(seq, _)| seq % 3 != 0), "{lines:?}");
}

#[test]
fn a_spinning_stage_receives_every_scan_in_order() {
    // The spinning sink keeps a core busy, which leaves the source and the relay one
    // core between them on a 2-core machine running other tests: at 20 Hz, a relay
    // starved for 100 ms overflowed its two-scan buffer (safe overflow, a gap) and
    // failed CI once. At 5 Hz the buffer covers 400 ms, and the sink still spins
    // through each whole period.
    let launch = support::chain_file(5.0, "")
        .set("stages.sink.spin_us", 200_000)
        .text();
    let mut p = Pipeline::start("spin", &launch, &[]);
    p.wait_for(
        "scans through the spinning sink",
        Duration::from_secs(30),
        |s| Pipeline::stage(s, "sink")["totals"]["received"].as_u64() >= Some(20),
    );
    let status = p.status().unwrap();
    let sink = Pipeline::stage(&status, "sink");
    assert_eq!(sink["restarts"].as_u64(), Some(0));
    // Polling instead of sleeping shows as CPU time of the sink process.
    let cpu = sink["stats"]["cpu_s"].as_f64().unwrap();
    let source_cpu = Pipeline::stage(&status, "source")["stats"]["cpu_s"]
        .as_f64()
        .unwrap();
    assert!(
        cpu > source_cpu,
        "spinning sink {cpu} s, source {source_cpu} s"
    );
    p.stop();
    assert_contiguous(&p.seq_log());
}
