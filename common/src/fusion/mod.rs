//! Fusion of GPS, the flight controller and tower fixes: linear Kalman filters on
//! faer, plain code without IPC. The fuse stage wires them to topics.

pub mod baseline;
pub mod fix;
pub mod fuser;
pub mod kalman;
pub mod messages;
pub mod models;
