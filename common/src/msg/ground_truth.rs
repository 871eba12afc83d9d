use iceoryx2::prelude::ZeroCopySend;

/// The true UAV state, published by simulated and replayed sources for evaluation.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("pylonloc::GroundTruth")]
#[repr(C)]
pub struct GroundTruth {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub vx: f64,
    pub vy: f64,
    pub vz: f64,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}
