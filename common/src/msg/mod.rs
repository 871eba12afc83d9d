//! Every message that crosses a process boundary. iceoryx2 matches types by their
//! `type_name`, so all of them live here, in the one crate every stage links.

mod candidates;
mod estimate;
mod frame_id;
mod ground_truth;
mod header;
mod kind;
mod odometry;
mod point;
mod returns;
mod stage_stats;
mod tower_fix;

pub use candidates::{Candidate, Candidates, Verdict, MAX_CANDIDATES};
pub use estimate::Estimate;
pub use frame_id::FrameId;
pub use ground_truth::GroundTruth;
pub use header::{CloudLayout, Header, Pose, Trace, TraceEntry, TRACE_CAPACITY};
pub use kind::MsgKind;
pub use odometry::{Odometry, OdometrySource};
pub use point::{PointXYZI, CLOUD_CAPACITY};
pub use returns::LidarReturn;
pub use stage_stats::StageStats;
pub use tower_fix::{FixStatus, TowerFix};
