//! Trajectory evaluation as plain functions: TUM/KITTI files, association,
//! alignment, absolute and relative errors, in evo's and rpg's conventions.

pub mod align;
pub mod flight;
pub mod metrics;
pub mod plot;
pub mod real_scene;
pub mod results;
pub mod rpe;
pub mod spill;
pub mod timing;
pub mod tum;
