//! Perception steps on full simulated OS0-128 2048x128 scans of the tower scene,
//! single-threaded: filter (crop, untilt, voxel, ground), segment (clusters, PCA)
//! and icp. Goals from the issue: filter <= 3.5 ms, segment <= 1.8 ms, icp <= 5 ms.
//! `cargo bench --bench perception`.

use std::path::Path;
use std::time::Instant;

use pylonloc_common::io::cloud_file;
use pylonloc_common::msg::{Candidates, PointXYZI, Pose};
use pylonloc_common::perception::filter::{filter_scan, FilterParams, FilterScratch};
use pylonloc_common::perception::model::to_points;
use pylonloc_common::perception::segment::{pack, segment, SegmentParams};
use pylonloc_common::perception::tower_localizer::{LocalizerParams, TowerLocalizer};
use pylonloc_common::perception::tower_map::TowerMap;
use pylonloc_common::sim::load_with_overrides;

fn median_p99(mut ms: Vec<f64>) -> (f64, f64) {
    ms.sort_by(f64::total_cmp);
    let q = |q: f64| ms[((q * ms.len() as f64).ceil() as usize).clamp(1, ms.len()) - 1];
    (q(0.5), q(0.99))
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    // Scans from files (the PCL side-by-side script) or simulated in place.
    let scans: Vec<(Vec<PointXYZI>, f64, f64, u64, Pose)> = match std::env::var_os("PYLONLOC_SCANS")
    {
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
                    let file = cloud_file::read(f).expect("a scan file");
                    let prior = file.viewpoint.map_or(Pose::default(), |v| v.pose());
                    // Far apart in time: every scan is an acquisition, as for PCL.
                    (
                        to_points(&file.points),
                        prior.roll,
                        prior.pitch,
                        i as u64 * 100,
                        prior,
                    )
                })
                .collect()
        }
        None => {
            let sim = match load_with_overrides(&root.join("scenarios/emi.toml"), &[]) {
                Ok(sim) => sim,
                Err(e) => {
                    println!("skipped: {e}");
                    return;
                }
            };
            let n = 30u64;
            let step = sim.scans() / n;
            (0..n)
                .map(|i| {
                    let k = i * step;
                    let mut points = vec![PointXYZI::default(); sim.lidar.points_per_scan()];
                    sim.scan_into(k, &mut points);
                    let prior = Pose::from_isometry(&sim.reported_sensor_pose(sim.scan_time(k)));
                    (points, prior.roll, prior.pitch, k, prior)
                })
                .collect()
        }
    };
    let n = scans.len();
    let returns: usize = scans
        .iter()
        .map(|s| s.0.iter().filter(|p| p.is_finite()).count())
        .sum::<usize>()
        / scans.len();
    // The benchmark measures one thread, as the goals are stated.
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let params = FilterParams::default();
    let mut scratch = FilterScratch::default();
    let mut out = Vec::new();
    let (mut filter_ms, mut segment_ms, mut kept, mut clusters_found) =
        (Vec::new(), Vec::new(), 0, 0);
    let mut widest = Vec::new();
    let mut localizer = TowerLocalizer::new(
        TowerMap::load(&root.join("scenarios/emi.toml")).expect("the emi tower map"),
        LocalizerParams::default(),
    );
    let (mut candidates, mut clusters) = (Candidates::default(), Vec::new());
    let (mut icp_ms, mut fixes) = (Vec::new(), 0);
    pool.install(|| {
        for (points, roll, pitch, seq, prior) in &scans {
            let t = Instant::now();
            let report = filter_scan(points, *roll, *pitch, &params, &mut scratch, &mut out);
            filter_ms.push(t.elapsed().as_secs_f64() * 1e3);
            kept += report.after_ground;
            let t = Instant::now();
            let found = segment(&out, &SegmentParams::default());
            pack(&out, &found, &mut candidates, &mut clusters);
            segment_ms.push(t.elapsed().as_secs_f64() * 1e3);
            clusters_found += found.len();
            // How wide the largest cluster is: conductors can chain towers together.
            if let Some((big, _)) = found.first() {
                widest.push((big.max[0] - big.min[0]).max(big.max[1] - big.min[1]) as f64);
            }
            // Scans are 4 s apart: every one is a new acquisition (all yaw starts),
            // the icp step's worst case; tracked scans need one start.
            let t = Instant::now();
            let outcomes = localizer.update(*seq, prior, candidates.as_slice(), &clusters);
            icp_ms.push(t.elapsed().as_secs_f64() * 1e3);
            fixes += outcomes.iter().filter(|o| o.fix.is_some()).count();
        }
    });
    let (f50, f99) = median_p99(filter_ms);
    let (s50, s99) = median_p99(segment_ms);
    let (i50, i99) = median_p99(icp_ms);
    println!(
        "perception on {n} scans (262,144 beams, {returns} returns on average, voxel 0.25 m):"
    );
    println!("  filter  (crop, untilt, voxel, ground): median {f50:.2} ms, p99 {f99:.2} ms; {} points kept on average", kept / n);
    println!("  segment (clusters 0.8 m, PCA):         median {s50:.2} ms, p99 {s99:.2} ms; {:.1} clusters per scan", clusters_found as f64 / n as f64);
    println!("  icp     (associate, align, gate):      median {i50:.2} ms, p99 {i99:.2} ms; {fixes} fixes in {n} scans");
    let (w50, _) = median_p99(widest);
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
