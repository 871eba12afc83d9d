//! Trajectory evaluation as plain functions: TUM files and error statistics.

pub mod metrics;
pub mod tum;
