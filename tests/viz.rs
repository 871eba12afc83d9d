//! The viz stage seen from outside: Foxglove's own WebSocket client
//! (`@foxglove/ws-protocol`, run by Node.js) subscribes to a running flight and
//! decodes what it gets with the schemas the server advertises.

mod support;

use std::time::{Duration, Instant};

use support::{Echo, JsonClient, Pipeline};

/// The main job with its viz stage started on `port`, flown in real time so a
/// client has time to watch.
fn flight_with_viz(test: &str, port: u16) -> Pipeline {
    let toml = viz_launch(port);
    Pipeline::start(
        test,
        &toml,
        &[
            "--set",
            "sim.pacing=realtime",
            "--set",
            r#"sim.set=["duration_s=60"]"#,
        ],
    )
}

/// Every topic `docs/foxglove_layout.json` reads: the 3D panel's topics, the plots'
/// message paths, the log and raw-message panels' topics.
fn layout_topics() -> Vec<String> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/foxglove_layout.json");
    let layout: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let topic_of = |path: &str| path.split('.').next().unwrap_or_default().to_owned();
    let mut topics = Vec::new();
    for panel in layout["configById"].as_object().unwrap().values() {
        if let Some(t) = panel["topics"].as_object() {
            topics.extend(t.keys().cloned());
        }
        for p in panel["paths"].as_array().into_iter().flatten() {
            topics.push(topic_of(p["value"].as_str().unwrap()));
        }
        for key in ["topicToRender", "topicPath"] {
            if let Some(p) = panel[key].as_str() {
                topics.push(topic_of(p));
            }
        }
    }
    assert!(topics.len() >= 15, "{topics:?}");
    topics.sort();
    topics.dedup();
    topics
}

fn yaw_of(q: &serde_json::Value) -> f64 {
    let f = |k: &str| q[k].as_f64().unwrap_or(0.0);
    let (x, y, z, w) = (f("x"), f("y"), f("z"), f("w"));
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// The main job's launch file with the viz stage on, serving on `port`.
fn viz_launch(port: u16) -> String {
    support::LaunchFile::main()
        .set("stages.viz.enabled", true)
        .set("stages.viz.params.port", i64::from(port))
        .text()
}

#[test]
fn an_independent_foxglove_client_decodes_the_scan_the_frames_and_the_estimate_echo_prints() {
    let Some(modules) = support::node_modules(&["@foxglove/ws-protocol", "ws", "protobufjs"])
    else {
        return;
    };
    if !support::emi_data() {
        return;
    }
    let port = support::free_tcp_port();
    let mut p = flight_with_viz("viz-foxglove", port);
    let echo = Echo::start(&p, "estimate");
    let started = Instant::now();
    while echo.len() == 0 {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "no estimate on echo"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let url = format!("ws://127.0.0.1:{port}");
    let client = JsonClient::spawn_with(
        "node",
        &[("NODE_PATH", modules.as_os_str())],
        "foxglove_client.js",
        &[&url, "50", "60"],
    );
    let got = client.finish();
    // What echo printed by then, and a little after (it reads the same topic).
    std::thread::sleep(Duration::from_millis(500));
    let echoed: std::collections::HashMap<String, serde_json::Value> = echo
        .lines
        .lock()
        .unwrap()
        .iter()
        .map(|(_, v)| (v["stamp_ns"].to_string(), v["payload"].clone()))
        .collect();
    let of = |topic: &'static str| got.iter().filter(move |m| m["topic"] == topic);

    let scan = of("/scan").next().expect("a scan");
    assert_eq!(scan["schema"], "foxglove.PointCloud");
    assert_eq!(scan["frame_id"], "uav1/os_sensor", "{scan}");
    assert_eq!(
        scan["fields"],
        serde_json::json!(["x", "y", "z", "intensity"])
    );
    let points = scan["points"].as_f64().unwrap();
    // Thinned (0.4 m voxels, at most 40,000), but a real scan.
    assert!((1000.0..=40_000.0).contains(&points), "{points} points");

    let edges: Vec<(String, String)> = of("/tf")
        .flat_map(|m| m["transforms"].as_array().unwrap().clone())
        .map(|t| {
            (
                t["parent"].as_str().unwrap().into(),
                t["child"].as_str().unwrap().into(),
            )
        })
        .collect();
    for edge in [
        ("uav1/pylonloc_origin", "uav1/fcu"),
        ("uav1/fcu", "uav1/os_sensor"),
        ("uav1/os_sensor", "uav1/os_sensor_untilted"),
    ] {
        assert!(
            edges.contains(&(edge.0.into(), edge.1.into())),
            "no transform {edge:?} in {:?}",
            &edges[..edges.len().min(10)]
        );
    }

    // Every decoded estimate pose is the estimate echo printed with its stamp.
    let mut matched = 0;
    for m in of("/estimate") {
        assert_eq!(m["schema"], "foxglove.PoseInFrame");
        assert_eq!(m["frame_id"], "uav1/pylonloc_origin");
        let stamp = m["stamp_ns"].as_str().unwrap();
        let Some(e) = echoed.get(stamp) else {
            continue;
        };
        matched += 1;
        for (axis, key) in [("x", "x"), ("y", "y"), ("z", "z")] {
            let (a, b) = (
                m["position"][axis].as_f64().unwrap_or(0.0),
                e[key].as_f64().unwrap(),
            );
            assert!((a - b).abs() < 1e-9, "{axis} at {stamp}: {a} vs echo {b}");
        }
        let (yaw, heading) = (yaw_of(&m["orientation"]), e["heading"].as_f64().unwrap());
        let d = (yaw - heading + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        assert!(
            d.abs() < 1e-9,
            "heading at {stamp}: {yaw} vs echo {heading}"
        );
    }
    let decoded = of("/estimate").count();
    assert!(
        matched >= decoded / 2 && matched >= 20,
        "{matched} of {decoded} decoded estimates found among {} echoed",
        echoed.len()
    );

    // The repository's Foxglove layout shows only channels the stage has.
    let advertised: Vec<String> = of("(advertise)")
        .flat_map(|m| m["channels"].as_array().unwrap().clone())
        .map(|c| c["topic"].as_str().unwrap().to_owned())
        .collect();
    for topic in layout_topics() {
        assert!(
            advertised.contains(&topic),
            "docs/foxglove_layout.json shows {topic}, which the viz stage does not have: {advertised:?}"
        );
    }

    // The page's own channel: the map's three towers and the fused pose.
    let view = &of("/pylonloc/view").next_back().expect("a page update")["view"];
    assert_eq!(view["towers"].as_array().map(Vec::len), Some(3));
    assert!(view["fused"]["x"].is_f64());
    assert!(
        view["errors"]["fused_m"].as_f64().is_some_and(|e| e < 5.0),
        "{view}"
    );
    p.stop();
}

/// `pylonloc view` serving the page for the viz stage on `ws_port`: the child and
/// the page's address, from the line it prints once it listens.
fn view_page(ws_port: u16) -> (std::process::Child, String) {
    use std::io::{BufRead, BufReader};
    let listen = format!("127.0.0.1:{}", support::free_tcp_port());
    let mut child = std::process::Command::new(support::PYLONLOC)
        .args(["view", "--connect", &format!("ws://127.0.0.1:{ws_port}")])
        .args(["--listen", &listen])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("start pylonloc view");
    let mut line = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.contains(&format!("http://{listen}/")), "{line}");
    (child, format!("http://{listen}/"))
}

#[test]
fn the_built_in_page_draws_the_estimate_moving_and_lists_every_stage_in_headless_chromium() {
    let Some(modules) = support::node_modules(&["playwright-core"]) else {
        return;
    };
    let Some(chromium) = support::chromium() else {
        return;
    };
    if !support::emi_data() {
        return;
    }
    let port = support::free_tcp_port();
    let mut p = flight_with_viz("viz-page", port);
    let (mut server, url) = view_page(port);
    let shot = p.path("view.png");
    let browser = JsonClient::spawn_with(
        "node",
        &[("NODE_PATH", modules.as_os_str())],
        "view_page.js",
        &[
            chromium.to_str().unwrap(),
            &url,
            shot.to_str().unwrap(),
            p.path("chromium-profile").to_str().unwrap(),
            "90",
        ],
    );
    let got = browser.finish();
    let _ = server.kill();
    let _ = server.wait();
    let r = &got[0];
    assert_eq!(r["errors"], serde_json::json!([]), "script errors: {r}");
    assert_eq!(r["connection"], "connected", "{r}");
    // The estimate moves: the orbit flies at about 2 m/s.
    let at = |k: &str| (r[k]["fused"]["x"].as_f64(), r[k]["fused"]["y"].as_f64());
    let ((Some(x0), Some(y0)), (Some(x1), Some(y1))) = (at("first"), at("second")) else {
        panic!("no fused position drawn: {r}");
    };
    let moved = (x1 - x0).hypot(y1 - y0);
    assert!(
        moved > 0.5,
        "the fused position moved {moved:.2} m in 1.5 s: {r}"
    );
    assert!(
        r["second"]["path"].as_u64() > r["first"]["path"].as_u64(),
        "{r}"
    );
    // And is on the canvas, not only in the page's state.
    assert!(r["green"].as_u64().unwrap_or(0) > 30, "{r}");
    // Every stage of the launch file, running.
    let rows: Vec<(String, String)> = r["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|row| {
            (
                row["stage"].as_str().unwrap().into(),
                row["state"].as_str().unwrap().into(),
            )
        })
        .collect();
    let mut names: Vec<&str> = rows.iter().map(|(n, _)| n.as_str()).collect();
    names.sort_unstable();
    assert_eq!(
        names,
        ["eval", "filter", "fuse", "icp", "segment", "sim", "viz"]
    );
    assert!(rows.iter().all(|(_, s)| s == "running"), "{rows:?}");
    let png = std::fs::metadata(&shot).expect("a screenshot").len();
    assert!(png > 10_000, "{png} bytes");
    p.stop();
}

#[test]
fn a_viewer_that_stops_reading_never_holds_the_flight() {
    let Some(modules) = support::node_modules(&["@foxglove/ws-protocol", "ws"]) else {
        return;
    };
    if !support::emi_data() {
        return;
    }
    let port = support::free_tcp_port();
    // Lockstep, as fast as the pipeline goes: a stage waiting for the viewer
    // would show as the flight not ending, or as gaps.
    let toml = viz_launch(port);
    let mut p = Pipeline::start(
        "viz-stalled",
        &toml,
        &["--set", r#"sim.set=["duration_s=30"]"#],
    );
    let client = JsonClient::spawn_with(
        "node",
        &[("NODE_PATH", modules.as_os_str())],
        "stalled_client.js",
        &[&format!("ws://127.0.0.1:{port}"), "300"],
    );
    let status = p.wait_exit(Duration::from_secs(300));
    assert!(status.success(), "the flight did not end well");
    // A viewer that does not read does not see the server go either.
    let subscribed = client.kill();
    assert!(
        subscribed[0]["subscribed"].as_u64() >= Some(10),
        "{subscribed:?}"
    );
    let report = p.final_report();
    let stages = report["status"]["stages"].as_array().unwrap();
    for s in stages {
        let t = &s["totals"];
        assert_eq!(t["gaps"].as_u64(), Some(0), "{}: {t}", s["name"]);
        assert_eq!(t["errors"].as_u64(), Some(0), "{}: {t}", s["name"]);
    }
    // The viz stage took every message the flight published to it, and the
    // Foxglove server dropped the stalled viewer's oldest instead (it says so).
    let viz = Pipeline::stage(&report["status"], "viz");
    let fuse = Pipeline::stage(&report["status"], "fuse");
    let estimates = fuse["totals"]["published"].as_u64().unwrap();
    assert!(
        viz["totals"]["received"].as_u64().unwrap() > estimates / 2,
        "{viz}"
    );
    let stopped = p.stop_exited();
    assert!(
        stopped.stderr.contains("outbox for client") && stopped.stderr.contains("full"),
        "the viewer never fell behind, so this proved nothing:\n{}",
        stopped
            .stderr
            .lines()
            .filter(|l| l.starts_with("[viz]"))
            .collect::<Vec<_>>()
            .join("\n")
    );
}
