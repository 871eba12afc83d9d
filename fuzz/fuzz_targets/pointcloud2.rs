//! Any bytes as a sensor_msgs/PointCloud2 in both wire encodings, then its points:
//! an error (with the byte offset or the field at fault) or a cloud; never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pylonloc_common::ros::msgs::PointCloud2;
use pylonloc_common::ros::pointcloud2::decode_points;
use pylonloc_common::ros::Encoding;

fuzz_target!(|data: &[u8]| {
    let mut points = Vec::new();
    for enc in [Encoding::Ros1, Encoding::Cdr] {
        match PointCloud2::decode(data, enc) {
            Ok(cloud) => {
                if let Ok(shape) = decode_points(&cloud, 1 << 20, &mut points) {
                    assert_eq!(
                        points.len() as u64,
                        u64::from(shape.width) * u64::from(shape.height)
                    );
                }
            }
            Err(e) => assert!(e.offset <= data.len(), "{e}"),
        }
    }
});
