//! Point-cloud files.

pub mod pcd;
