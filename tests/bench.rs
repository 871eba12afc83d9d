//! `pylonloc bench --quick` runs every part of the benchmark on tiny sizes (real
//! processes, real iceoryx2 services in domains of its own) and writes a
//! well-formed report. The figures themselves are for people, not asserted here.

mod support;

use std::process::Command;

use serde_json::Value;

fn positive(v: &Value, what: &str) -> f64 {
    let x = v
        .as_f64()
        .unwrap_or_else(|| panic!("{what}: not a number: {v}"));
    assert!(x.is_finite() && x > 0.0, "{what}: {x}");
    x
}

#[test]
fn the_quick_bench_writes_a_complete_report() {
    support::build_stage_binaries();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("bench");
    let run = Command::new(support::PYLONLOC)
        .args(["bench", "--quick", "--out"])
        .arg(&out)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");

    let bench: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bench.json")).unwrap()).unwrap();
    let transport = bench["transport"].as_array().unwrap();
    assert_eq!(
        transport
            .iter()
            .map(|r| r["bytes"].as_u64().unwrap())
            .collect::<Vec<_>>(),
        [1024, 65536]
    );
    for r in transport {
        for key in [
            "iceoryx2_p50_us",
            "iceoryx2_p99_us",
            "socket_p50_us",
            "socket_p99_us",
            "spin_p50_us",
            "bare_iceoryx2_p50_us",
            "pinned_p50_us",
            "pinned_two_p50_us",
            "bare_pinned_p50_us",
        ] {
            positive(&r[key], key);
        }
        assert!(r["pinned_p50_us"].as_f64() <= r["pinned_p99_us"].as_f64());
        assert!(r["iceoryx2_p50_us"].as_f64() <= r["iceoryx2_p99_us"].as_f64());
        assert!(r["samples"].as_u64().unwrap() >= 10, "{r}");
    }
    let wake = bench["wake_up"].as_array().unwrap();
    assert_eq!(wake.len(), 1);
    for key in ["iceoryx2_p50_us", "bare_iceoryx2_p50_us"] {
        positive(&wake[0][key], key);
    }
    assert_eq!(wake[0]["rate_hz"].as_f64(), Some(500.0));
    for stage in ["filter", "segment", "icp", "fuse"] {
        let rows = bench["stages"][stage]
            .as_array()
            .unwrap_or_else(|| panic!("no stages.{stage}"));
        assert!(!rows.is_empty());
        for r in rows {
            assert!(r["points"].as_u64().unwrap() > 0);
            assert!(r["p50_ms"].as_f64().unwrap() >= 0.0);
            assert!(r["p50_ms"].as_f64() <= r["p99_ms"].as_f64(), "{stage}: {r}");
        }
    }
    let sizes: Vec<u64> = bench["stages"]["filter"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["points"].as_u64().unwrap())
        .collect();
    assert_eq!(sizes, [32_768, 65_536]);
    // The filter always has work: it is the one stage whose time is never near zero.
    positive(&bench["stages"]["filter"][0]["p50_ms"], "filter p50");

    let e2e = &bench["e2e"];
    let (p50, p99, max) = (
        positive(&e2e["p50_ms"], "e2e p50"),
        positive(&e2e["p99_ms"], "e2e p99"),
        positive(&e2e["max_ms"], "e2e max"),
    );
    assert!(p50 <= p99 && p99 <= max, "{e2e}");
    assert!(e2e["scans"].as_u64().unwrap() >= 5, "{e2e}");
    positive(&e2e["shm_budget_mb"], "shm budget");
    // The wake-up limit, and the same flight with its chain on one core.
    let limit = &bench["wake_limit"];
    positive(&limit["p50_us"], "wake-up limit");
    positive(&limit["pinned_p50_us"], "pinned wake-up limit");
    let pinned = &bench["e2e_pinned"];
    positive(&pinned["p99_ms"], "pinned e2e p99");
    let chain: Vec<&str> = pinned["stages"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|s| s.as_str())
        .collect();
    assert_eq!(chain, ["filter", "segment", "icp", "fuse"], "{pinned}");
    positive(&e2e["shm_used_mb"], "shm used");
    for stage in ["sim", "filter", "segment", "icp", "fuse", "eval"] {
        positive(&bench["rss_mb"][stage], &format!("rss_mb.{stage}"));
    }
    // Every stage's private memory is part of its resident set, never all of it
    // (its shared-memory pages and the executable's are resident too).
    for st in e2e["stages"].as_array().unwrap() {
        let private = positive(&st["private_mb"], "private_mb");
        assert!(private < st["rss_mb"].as_f64().unwrap(), "{st}");
    }

    // The bridge: every estimate topic went over zenoh, with its latency.
    let topics = bench["bridge"]["topics"].as_array().unwrap();
    let topic = |name: &str| {
        topics
            .iter()
            .find(|t| t["topic"] == name)
            .unwrap_or_else(|| panic!("no bridge topic `{name}`: {topics:?}"))
    };
    for name in ["estimate", "gps_only"] {
        let t = topic(name);
        assert!(t["messages"].as_u64().unwrap() > 50, "{t}");
        positive(&t["kbytes_per_s"], "bridge kB/s");
        let (p50, p99) = (
            positive(&t["latency_p50_ms"], "bridge p50"),
            positive(&t["latency_p99_ms"], "bridge p99"),
        );
        assert!(p50 <= p99, "{t}");
    }
    positive(&topic("scan")["bytes_per_message"], "bridge scan bytes");
    // And the UAV's own latency with the link live and with it stalled.
    let uav = bench["bridge"]["uav"].as_array().unwrap();
    assert_eq!(uav.len(), 2, "{uav:?}");
    for u in uav {
        assert!(u["scans"].as_u64().unwrap() > 10, "{u}");
        let p50 = positive(&u["e2e_p50_ms"], "uav e2e p50");
        assert!(p50 <= positive(&u["e2e_p99_ms"], "uav e2e p99"), "{u}");
    }

    let md = std::fs::read_to_string(out.join("bench.md")).unwrap();
    for section in [
        "## Transport",
        "## Stages",
        "## End to end",
        "### Pinned (launch.toml `cpus`)",
        "p99 pinned / unpinned",
        "## Bridge",
        "| stalled subscriber |",
        "| 65536 |",
    ] {
        assert!(md.contains(section), "bench.md lacks `{section}`:\n{md}");
    }
    for png in ["transport.png", "stages.png"] {
        match std::fs::read(out.join(png)) {
            Ok(bytes) => assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{png}"),
            // Plots need a TrueType font; the bench says so and writes the rest.
            Err(_) => assert!(stderr.contains("no plots"), "no {png}: {stderr}"),
        }
    }
}
