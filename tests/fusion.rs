//! The whole pipeline on a short simulated flight, as processes: sim -> filter ->
//! segment -> icp -> fuse, and eval against ground truth. Skips with a message
//! when the data folder (the CTU tower model) is absent.

mod support;

use std::path::Path;

use pylonloc_common::eval::tum;

#[test]
fn a_short_lockstep_flight_through_every_stage_beats_gps_only() {
    if !support::emi_data() {
        return;
    }
    // The main job's own launch file, shortened to 12 s.
    let toml = support::LaunchFile::main()
        .set("stages.sim.params.set", support::array(&["duration_s=12"]))
        .text();
    let mut p = support::Pipeline::spawn("fusion-flight", &toml, &[]);
    assert!(p.wait_exit(std::time::Duration::from_secs(300)).success());
    let out = p.path("out");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let f = |k: &str| summary[k].as_f64().unwrap();
    eprintln!("{summary:#}");
    assert!(
        summary["samples"].as_u64().unwrap() > 1000,
        "100 Hz over 12 s"
    );
    assert!(f("fix_rate_hz") > 3.0, "tower fixes flow");
    assert!(
        f("ate_fused_m") < 0.5 * f("ate_gps_m"),
        "fused {} m vs GPS-only {} m",
        f("ate_fused_m"),
        f("ate_gps_m")
    );
    assert!(f("heading_rmse_fused_deg") < f("heading_rmse_compass_deg"));
    for k in [
        "latency_e2e_p50_ms",
        "latency_filter_p50_ms",
        "latency_icp_p50_ms",
        "latency_fuse_p50_ms",
    ] {
        assert!(f(k) > 0.0, "{k}");
    }
    // Every scan's way through the stages, in latency.csv: its largest time since
    // publication is the end-to-end figure, and the stages come in pipeline order.
    let csv = std::fs::read_to_string(out.join("latency.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("seq,stage,wait_ms,in_stage_ms,since_publication_ms")
    );
    let mut scans: std::collections::BTreeMap<u64, Vec<(String, [f64; 3])>> = Default::default();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let n = |i: usize| f[i].parse::<f64>().unwrap();
        scans
            .entry(f[0].parse().unwrap())
            .or_default()
            .push((f[1].to_owned(), [n(2), n(3), n(4)]));
    }
    assert_eq!(
        scans.len() as f64,
        f("latency_e2e_samples"),
        "one scan per e2e sample"
    );
    let mut worst: f64 = 0.0;
    for (seq, stages) in &scans {
        let names: Vec<&str> = stages.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["filter", "segment", "icp", "fuse"], "scan {seq}");
        let mut at = 0.0;
        for (name, [wait, in_stage, since]) in stages {
            at += wait + in_stage;
            assert!(
                (since - at).abs() < 0.01,
                "scan {seq} {name}: {since} vs {at}"
            );
        }
        worst = worst.max(at);
    }
    assert!((worst - f("latency_e2e_max_ms")).abs() < 0.01, "{worst}");

    // The TUM files evo reads, one pose per flight-controller sample.
    for name in [
        "stamped_groundtruth.txt",
        "stamped_traj_estimate.txt",
        "stamped_gps_only.txt",
    ] {
        let poses = tum::read(&out.join(name)).unwrap();
        assert!(poses.len() > 1000, "{name}: {}", poses.len());
        assert!(
            poses.windows(2).all(|w| w[1].t > w[0].t),
            "{name}: time-ordered"
        );
    }
    // The valid fixes, one pose each: at least those the summary paired with
    // the truth.
    let fixes = tum::read(&out.join("stamped_fixes.txt")).unwrap();
    let paired = summary["errors"]["fixes"]["horizontal_m"]["count"]
        .as_u64()
        .unwrap();
    assert!(
        paired > 0 && fixes.len() as u64 >= paired,
        "{} fixes, {paired} paired",
        fixes.len()
    );
    assert!(fixes.windows(2).all(|w| w[1].t >= w[0].t), "time-ordered");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("horizontal ATE RMSE"), "{report}");
    assert!(report.contains("relative error over"), "{report}");

    // The valid fixes themselves against ground truth at their stamps: when the
    // sweep passed the tower. Taken at the scan's stamp instead, the main job's
    // fixes were 0.19 m and 2.4 deg off (the UAV turns and flies 2.5 m/s); now
    // 0.12 m and 0.34 deg, and this short flight's 0.07 m and 0.25 deg.
    assert!(f("fix_error_m") < 1.0, "fix error {} m", f("fix_error_m"));
    assert!(
        f("fix_heading_error_deg") < 1.0,
        "fix heading error {} deg",
        f("fix_heading_error_deg")
    );
    let errors = &summary["errors"];
    for e in ["fused", "gps_only"] {
        for axis in ["x_m", "y_m", "z_m", "heading_deg"] {
            assert_eq!(errors[e][axis]["count"], summary["samples"], "{e} {axis}");
        }
        let rel = errors[e]["relative"].as_array().unwrap();
        assert_eq!(rel.len(), 5, "rpg's 10-50 % lengths");
        assert!(rel
            .iter()
            .all(|r| r["trans_m"]["count"].as_u64().unwrap() > 0));
    }
    // Each plot is a real PNG with the fused estimate's colour drawn in it.
    let plots = summary["plots"].as_array().expect("plots written");
    assert_eq!(plots.len(), 4, "{plots:?}");
    for plot in plots {
        let path = Path::new(plot.as_str().unwrap());
        let decoder =
            png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
        let mut reader = decoder.read_info().unwrap();
        let mut rgb = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut rgb).unwrap();
        assert!(info.width >= 1000 && info.height >= 300, "{path:?}");
        let fused_pixels = rgb
            .chunks(3)
            .filter(|p| p[0] < 60 && (70..110).contains(&p[1]) && p[2] > 180)
            .count();
        assert!(fused_pixels > 200, "{path:?}: {fused_pixels} fused pixels");
    }
}

#[test]
fn without_the_icp_stage_the_estimate_keeps_coming_from_gps_alone() {
    if !support::emi_data() {
        return;
    }
    let toml = support::LaunchFile::main()
        .set("stages.sim.params.set", support::array(&["duration_s=4"]))
        .set("stages.sim.params.lockstep_timeout_ms", 40)
        // No icp stage at all: nobody publishes on `fix`.
        .remove("stages.icp")
        .text();
    let mut p = support::Pipeline::spawn("fusion-no-icp", &toml, &[]);
    assert!(p.wait_exit(std::time::Duration::from_secs(300)).success());
    let out = p.path("out");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    // 100 Hz for the whole 4 s flight, from GPS and the compass alone.
    assert!(summary["samples"].as_u64().unwrap() >= 390, "{summary:#}");
    assert_eq!(summary["fixes_used"], 0);
    let (fused, gps) = (
        summary["ate_fused_m"].as_f64().unwrap(),
        summary["ate_gps_m"].as_f64().unwrap(),
    );
    assert!(
        (fused - gps).abs() < 1e-9,
        "without fixes both filters are the same: {fused} vs {gps}"
    );
}
