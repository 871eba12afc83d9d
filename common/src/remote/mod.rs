//! The pipeline beyond one machine: chosen topics off the UAV and back over zenoh
//! (the bridge stage; `pylonloc echo/status --remote`). `wire.rs` is the format
//! (no zenoh in it), `session.rs` the zenoh session from launch.toml's endpoints
//! and the receiving side's decoding, `outlet.rs` one topic out, `uplink.rs`
//! every bridged topic out, `inbox.rs` other pipelines' estimates in, `status.rs`
//! the status report served, `bridge.rs` the bridge stage's parameters and the
//! link it opens from them.

pub mod wire;

#[cfg(feature = "remote")]
pub mod bridge;
#[cfg(feature = "remote")]
pub mod inbox;
#[cfg(feature = "remote")]
pub mod outlet;
#[cfg(feature = "remote")]
pub mod session;
#[cfg(feature = "remote")]
pub mod status;
#[cfg(feature = "remote")]
pub mod uplink;
