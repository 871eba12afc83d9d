//! The main job on a machine that has only the repository: with `PYLONLOC_DATA`
//! pointing at an empty folder, `pylonloc launch` flies the embedded default (the
//! procedural lattice tower, the nominal OS0-128 beams), says so, and localises.

mod support;

use std::time::Duration;

#[test]
fn the_main_job_flies_the_repository_default_without_the_data_folder() {
    let empty = tempfile::tempdir().unwrap();
    let toml = support::LaunchFile::main().text();
    let mut p = support::Pipeline::spawn_env(
        "without_data",
        &toml,
        &[],
        &[("PYLONLOC_DATA", empty.path().as_os_str())],
    );
    assert!(p.wait_exit(Duration::from_secs(600)).success());
    let stderr = p.stderr.lock().unwrap().join("\n");
    let said = stderr
        .lines()
        .find(|l| l.contains("emi_lattice.toml"))
        .unwrap_or_else(|| panic!("no line names the default:\n{stderr}"));
    assert!(said.contains("not found"), "{said}");
    assert!(
        stderr.contains("nominal OS0-128"),
        "the beam table is not named:\n{stderr}"
    );
    let text = std::fs::read_to_string(p.path("out").join("summary.json")).unwrap();
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    let f = |k: &str| s[k].as_f64().unwrap();
    let (ate, gps, heading) = (
        f("ate_fused_m"),
        f("ate_gps_m"),
        f("heading_rmse_fused_deg"),
    );
    eprintln!("without data: ATE {ate:.3} m (GPS-only {gps:.3}), heading {heading:.2} deg");
    assert!(
        ate <= 0.3 && ate <= 0.2 * gps,
        "ATE {ate} m, GPS-only {gps} m"
    );
    assert!(heading <= 3.0, "heading RMSE {heading} deg");
    let stdout = p.stdout.lock().unwrap().join("\n");
    assert!(
        stdout.contains("horizontal ATE RMSE"),
        "no accuracy table:\n{stdout}"
    );
}
