//! The ouster driver's work per frame, split: assembling a frame from its packets
//! (receive copy included) and projecting it into an organised cloud, for each
//! lidar profile at 512, 1024 and 2048 columns of 128 beams (goal at 2048x128: both
//! together <= 2 ms); then the same with the `returns` output connected (every
//! field decoded, per-pixel returns filled).
//! `cargo bench --bench ouster`.

use pylonloc_common::ouster::encode::{frame_packets, plain_sensor};
use pylonloc_common::ouster::timing::time_frames;
use pylonloc_common::ouster::LidarProfile;
use pylonloc_common::runtime::Percentiles;

fn median_ms(samples: &[f64]) -> f64 {
    let mut p = Percentiles::default();
    for &v in samples {
        p.record_ns((v * 1e6) as u64);
    }
    p.quantiles_us([0.5])[0] / 1e3
}

fn main() {
    let (beams, frames) = (128, 300);
    println!(
        "profile | columns | assemble p50 ms | project p50 ms | cloud p50 ms | with returns: assemble | returns fill | all p50 ms ({beams} beams, {frames} frames)"
    );
    for (profile, columns) in LidarProfile::ALL
        .into_iter()
        .flat_map(|p| [512, 1024, 2048].map(|c| (p, c)))
    {
        let info = plain_sensor(profile, columns, beams);
        // Ranges 1-100 m with a tenth of the pixels without a return.
        let ranges: Vec<u32> = (0..columns * beams)
            .map(|i| {
                if i % 10 == 3 {
                    0
                } else {
                    1000 + (i as u32 * 7919) % 99_000
                }
            })
            .collect();
        let packets = frame_packets(&info, 0, 0, &ranges);
        let cloud = time_frames(&info, &packets, frames, false, &|| 0).expect("frames");
        let all = time_frames(&info, &packets, frames, true, &|| 0).expect("frames");
        println!(
            "{profile} | {columns} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3}",
            median_ms(&cloud.assemble_ms),
            median_ms(&cloud.project_ms),
            median_ms(&cloud.total_ms().collect::<Vec<_>>()),
            median_ms(&all.assemble_ms),
            median_ms(&all.returns_ms),
            median_ms(&all.total_ms().collect::<Vec<_>>()),
        );
    }
}
