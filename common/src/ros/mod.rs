//! ROS interop without a ROS installation: the wire encodings, the few message types
//! pylonloc exchanges, and PointCloud2 decoding.

pub mod convert;
#[cfg(feature = "dds")]
pub mod dds;
pub mod msgs;
pub mod pointcloud2;
pub mod schemas;
pub mod wire;

pub use wire::{Encoding, WireError};
