//! Perception steps on full simulated OS0-128 2048x128 scans of the tower scene,
//! single-threaded: filter (crop, untilt, voxel, ground), segment (clusters, PCA)
//! and icp. Goals from the issue: filter <= 3.5 ms, segment <= 1.8 ms, icp <= 5 ms.
//! `cargo bench --bench perception`.

use std::path::Path;

use pylonloc_common::eval::timing::{simulated_scans, time_stages, TimedScan};
use pylonloc_common::io::cloud;
use pylonloc_common::msg::Pose;
use pylonloc_common::perception::model::to_points;
use pylonloc_common::perception::tower_map::TowerMap;
use pylonloc_common::runtime::Percentiles;

fn median_p99(ms: &[f64]) -> (f64, f64) {
    let mut p = Percentiles::default();
    for &v in ms {
        p.record_ns((v * 1e6) as u64);
    }
    let [a, b] = p.quantiles_us([0.5, 0.99]);
    (a / 1e3, b / 1e3)
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // Scans from files (the PCL side-by-side script) or simulated in place.
    let scans: Vec<TimedScan> = match std::env::var_os("PYLONLOC_SCANS") {
        Some(dir) => {
            let mut files: Vec<_> = std::fs::read_dir(&dir)
                .expect("PYLONLOC_SCANS folder")
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|e| e == "pcd"))
                .collect();
            files.sort();
            files
                .iter()
                .enumerate()
                .map(|(i, f)| {
                    let file = cloud::read(f).expect("a scan file");
                    // Far apart in time: every scan is an acquisition, as for PCL.
                    TimedScan {
                        points: to_points(&file.points),
                        seq: i as u64 * 100,
                        prior: file.viewpoint.map_or(Pose::default(), |v| v.pose()),
                    }
                })
                .collect()
        }
        None => match simulated_scans(&root.join("scenarios/emi.toml"), 30, 1) {
            Ok(scans) => scans,
            Err(e) => {
                println!("skipped: {e}");
                return;
            }
        },
    };
    let n = scans.len();
    let returns: usize = scans
        .iter()
        .map(|s| s.points.iter().filter(|p| p.is_finite()).count())
        .sum::<usize>()
        / n;
    let map = TowerMap::load(&root.join("scenarios/emi.toml")).expect("the emi tower map");
    // The benchmark measures one thread, as the goals are stated; scans 4 s apart
    // make every one a new acquisition (all yaw starts), the icp step's worst case.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let times = pool.install(|| time_stages(&scans, map, &|| 0));
    let (kept, clusters_found, fixes) = (times.kept, times.clusters, times.fixes);
    let (f50, f99) = median_p99(&times.filter_ms);
    let (s50, s99) = median_p99(&times.segment_ms);
    let (i50, i99) = median_p99(&times.icp_ms);
    println!(
        "perception on {n} scans (262,144 beams, {returns} returns on average, voxel 0.25 m):"
    );
    println!("  filter  (crop, untilt, voxel, ground): median {f50:.2} ms, p99 {f99:.2} ms; {} points kept on average", kept / n);
    println!("  segment (clusters 0.8 m, PCA):         median {s50:.2} ms, p99 {s99:.2} ms; {:.1} clusters per scan", clusters_found as f64 / n as f64);
    println!("  icp     (associate, align, gate):      median {i50:.2} ms, p99 {i99:.2} ms; {fixes} fixes in {n} scans");
    let (w50, _) = median_p99(&times.widest_m);
    println!(
        "  largest cluster: median horizontal extent {w50:.1} m (a Danube tower alone is 14 m)"
    );
    let dir = root.join("target/bench");
    std::fs::create_dir_all(&dir).unwrap();
    let json = format!("{{\"filter_p50_ms\":{f50:.3},\"filter_p99_ms\":{f99:.3},\"segment_p50_ms\":{s50:.3},\"segment_p99_ms\":{s99:.3},\"icp_p50_ms\":{i50:.3},\"icp_p99_ms\":{i99:.3},\"fixes\":{fixes},\"scans\":{n},\"returns\":{returns}}}");
    std::fs::write(dir.join("perception.json"), format!("{json}\n")).unwrap();
    // Last line: for benches/pcl_side_by_side.sh.
    println!("{json}");
}
