//! pylonloc's library: message types, the stage runtime and, as plain functions,
//! the algorithms. Nothing outside `runtime` talks to iceoryx2.

pub mod alloc_count;
pub mod angle;
pub mod clock;
pub mod control;
pub mod domain;
pub mod eval;
pub mod fcu;
pub mod fusion;
pub mod geo;
pub mod invalid;
pub mod io;
pub mod map_file;
pub mod msg;
pub mod noise;
pub mod ouster;
pub mod overrides;
pub mod perception;
pub mod pose_history;
pub mod remote;
pub mod ros;
pub mod runtime;
pub mod sim;
pub mod text_position;
pub mod thin;
pub mod toml_file;
pub mod topic;
pub mod viz;
