//! The ros2 stage: the fused estimate, live on ROS 2 as nav_msgs/Odometry for the
//! flight controller's loop (the MRS estimation manager takes it as a correction),
//! through a native DDS node (`ros::dds`): no ROS installation needed. Publishing
//! never blocks the pipeline: a full send window drops the message, counted.

use std::process::ExitCode;

use pylonloc_common::msg::MsgKind;
use pylonloc_common::ros::convert;
use pylonloc_common::ros::dds::{DdsParams, OdometryPublisher};
use pylonloc_common::ros::msgs::Header;
use pylonloc_common::runtime::{run_main, Input, Outputs, Payload, PortSpec, Stage, StageError};

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// Frame of the pose (`header.frame_id`).
    frame_id: String,
    /// Frame of the body (`child_frame_id`); empty: the estimate's own (fuse's
    /// `child_frame_id`).
    child_frame_id: String,
    #[serde(flatten)]
    dds: DdsParams,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            frame_id: "uav1/pylonloc_origin".into(),
            child_frame_id: String::new(),
            dds: DdsParams::default(),
        }
    }
}

struct Ros2 {
    frame_id: String,
    child_frame_id: String,
    publisher: OdometryPublisher,
    dropped: u64,
}

impl Stage for Ros2 {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("estimate", MsgKind::Estimate)];
    const OUTPUTS: &'static [PortSpec] = &[];

    fn new(p: Params) -> Result<Self, StageError> {
        let publisher = OdometryPublisher::open(&p.dds)?;
        tracing::info!(
            "publishing nav_msgs/Odometry on {} (DDS domain {})",
            p.dds.topic,
            publisher.domain_id
        );
        Ok(Self {
            frame_id: p.frame_id,
            child_frame_id: p.child_frame_id,
            publisher,
            dropped: 0,
        })
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let Payload::Estimate(e) = input.payload else {
            return Err(StageError::BadInput(format!(
                "{} is not an estimate",
                input.payload.kind()
            )));
        };
        let header = Header {
            stamp_ns: input.header.stamp_ns,
            frame_id: self.frame_id.clone(),
        };
        let mut odom = convert::estimate(e, header);
        if !self.child_frame_id.is_empty() {
            odom.child_frame_id.clone_from(&self.child_frame_id);
        }
        if let Err(err) = self.publisher.publish(&odom) {
            self.dropped += 1;
            return Err(StageError::Send {
                port: "ros2",
                reason: format!("{err} ({} dropped so far)", self.dropped),
            });
        }
        Ok(())
    }

    fn stop(&mut self) {
        tracing::info!("ros2: {} estimates dropped", self.dropped);
    }
}

fn main() -> ExitCode {
    run_main::<Ros2>("ros2")
}
