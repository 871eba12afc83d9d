//! The two forms a recorded message takes in an MCAP file: its ROS 2 message (what
//! Foxglove and `ros2 bag play` read) and pylonloc's exact payload (`native.rs`,
//! from which a replay publishes what the live run published). The record stage
//! writes what this gives.

use super::mcap_file::RosType;
use super::native::NativePayload;
use crate::msg::Header;
use crate::ros::convert;
use crate::ros::msgs::Header as RosHeader;
use crate::ros::pointcloud2::{returns_cloud, xyzi_cloud};
use crate::runtime::Payload;

/// A message's forms; either may be missing (a rejected fix has no ROS pose,
/// nothing replays returns).
pub struct Forms {
    pub native: Option<NativePayload>,
    pub ros: Option<(RosType, Vec<u8>)>,
}

/// The forms of `payload` under header `h`; poses in `world_frame`. `bytes` is the
/// cloud encoder's buffer, kept between messages. `Err` names a kind that cannot
/// be recorded.
pub fn forms(
    payload: Payload<'_>,
    h: &Header,
    world_frame: &str,
    bytes: &mut Vec<u8>,
) -> Result<Forms, String> {
    let header = |frame: &str| RosHeader {
        stamp_ns: h.stamp_ns,
        frame_id: frame.to_owned(),
    };
    // Organised as the header says, else one row.
    let shape = Some((h.layout.width, h.layout.height));
    let (native, ros) = match payload {
        Payload::Cloud(points) => {
            let cloud = xyzi_cloud(header(h.frame_id.as_str()), points, shape, bytes);
            let points = points.len() as u32;
            (
                Some(NativePayload::Cloud { points }),
                Some((RosType::PointCloud2, cloud.encode())),
            )
        }
        // Nothing replays them: the ROS form only.
        Payload::Returns(returns) => {
            let cloud = returns_cloud(header(h.frame_id.as_str()), returns, shape, bytes);
            (None, Some((RosType::PointCloud2, cloud.encode())))
        }
        Payload::Odometry(o) => (
            Some(NativePayload::Odometry(*o)),
            Some((
                RosType::Odometry,
                convert::to_ros_odometry(o, header(world_frame), h.frame_id.as_str()).encode(),
            )),
        ),
        Payload::Estimate(e) => (
            Some(NativePayload::Estimate(Box::new(*e))),
            Some((
                RosType::Odometry,
                convert::estimate(e, header(world_frame)).encode(),
            )),
        ),
        // No tower, or rejected: only the native form says so.
        Payload::TowerFix(f) => (
            Some(NativePayload::TowerFix(*f)),
            convert::tower_fix(f, header(world_frame))
                .map(|pose| (RosType::PoseWithCovarianceStamped, pose.encode())),
        ),
        other => return Err(format!("{} cannot be recorded", other.kind())),
    };
    Ok(Forms { native, ros })
}
