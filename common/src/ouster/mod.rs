//! The Ouster OS sensor's UDP stream: metadata, packet layouts, frame assembly and
//! projection to points and per-pixel returns. Plain functions and data; the `ouster` stage wires them to a
//! socket or a pcap file.

pub mod encode;
pub mod frame;
pub mod metadata;
pub mod packet;
pub mod publisher;
pub mod receiver;
pub mod returns;
pub mod sequence;
pub mod source;
pub mod stamp;
pub mod timing;
pub mod xyz;

pub use frame::{AssemblyStats, Frame, FrameAssembler};
pub use metadata::{MetadataError, SensorInfo};
pub use packet::{Field, LidarProfile, PacketFormat};
pub use publisher::FramePublisher;
pub use receiver::{Receiver, Stream};
pub use returns::returns;
pub use sequence::FrameSeq;
pub use source::{PacketSource, Received, SourceParams};
pub use stamp::{Capture, Clock, FrameStamper};
pub use xyz::{Intensity, XyzLut};
