//! Any bytes as a recorded log (ROS 1 bag or MCAP, by their magic): every message
//! until an error naming the file, and each message decoded as the type its
//! connection declares; never a panic, never an allocation the file cannot back.
#![no_main]

mod file;

use libfuzzer_sys::fuzz_target;
use pylonloc_common::io::log;
use pylonloc_common::ros::msgs::{self, NavSatFix, Odometry, PointCloud2};
use pylonloc_common::ros::pointcloud2::decode_points;

fuzz_target!(|data: &[u8]| {
    let input = file::write(data, "log");
    let reader = match log::open(&input.path) {
        Ok(r) => r,
        Err(e) => {
            assert!(e.to_string().contains("input.log"), "{e}");
            return;
        }
    };
    let mut points = Vec::new();
    for m in reader {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                assert!(e.to_string().contains("input.log"), "{e}");
                return;
            }
        };
        let Some(enc) = m.encoding else { continue };
        match &*m.datatype {
            msgs::POINT_CLOUD2 => {
                if let Ok(c) = PointCloud2::decode(&m.data, enc) {
                    let _ = decode_points(&c, 1 << 20, &mut points);
                }
            }
            msgs::ODOMETRY => {
                let _ = Odometry::decode(&m.data, enc);
            }
            msgs::NAV_SAT_FIX => {
                let _ = NavSatFix::decode(&m.data, enc);
            }
            _ => {}
        }
    }
});
