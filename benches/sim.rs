//! How long one simulated OS0-128 scan takes (the budget is 50 ms, so the simulator
//! keeps up with 10 Hz), per scenario and column count. `cargo bench --bench sim`.

use std::path::Path;
use std::time::Instant;

use pylonloc_common::msg::PointXYZI;
use pylonloc_common::sim::load_with_overrides;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut rows = Vec::new();
    for scenario in ["emi", "corridor"] {
        for columns in [512, 1024, 2048] {
            let path = root.join(format!("scenarios/{scenario}.toml"));
            let sim = match load_with_overrides(&path, &[format!("lidar.columns={columns}")]) {
                Ok(sim) => sim,
                Err(e) => {
                    println!("{scenario}: skipped ({e})");
                    continue;
                }
            };
            let mut out = vec![PointXYZI::default(); sim.lidar.points_per_scan()];
            // Scans spread over the flight, after one warm-up.
            sim.scan_into(0, &mut out);
            let n = 40u64;
            let step = (sim.scans() / n).max(1);
            let mut ms: Vec<f64> = (0..n)
                .map(|i| {
                    let start = Instant::now();
                    sim.scan_into(i * step, &mut out);
                    start.elapsed().as_secs_f64() * 1e3
                })
                .collect();
            ms.sort_by(f64::total_cmp);
            let q = |q: f64| ms[((q * ms.len() as f64).ceil() as usize).clamp(1, ms.len()) - 1];
            let line = format!(
                "sim/{scenario}/{columns}x128 ({} points, {} primitives): median {:.1} ms, p99 {:.1} ms over {n} scans",
                out.len(),
                sim.scene.primitives(),
                q(0.5),
                q(0.99)
            );
            println!("{line}");
            rows.push(format!(
                "{{\"scenario\":\"{scenario}\",\"columns\":{columns},\"points\":{},\"p50_ms\":{:.3},\"p99_ms\":{:.3}}}",
                out.len(),
                q(0.5),
                q(0.99)
            ));
        }
    }
    let dir = root.join("target/bench");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("sim.json"), format!("[{}]\n", rows.join(",\n"))).unwrap();
}
