//! The stage runtime: everything a stage needs from the outside world. A stage is a
//! plain struct implementing [`Stage`]; [`run`] opens its iceoryx2 services, wakes it
//! on events, carries headers forward, keeps statistics and stops it on SIGTERM.

mod env;
mod error;
mod gate;
mod handoff;
mod join;
mod outputs;
mod pacing;
mod params;
mod ports;
mod reader;
mod run;
mod seq;
mod services;
mod source_clock;
mod stage;
mod stale;
mod stats;
pub mod usage;
mod watermark;

pub use env::{
    is_restart, results_dir, stage_names, StageEnv, StagePorts, ENV_CAPACITIES, ENV_CHECK,
    ENV_DEADLINE_MS, ENV_EPOCH_NS, ENV_INPUTS, ENV_OUTPUTS, ENV_PARAMS, ENV_RESTARTS, ENV_RESULTS,
    ENV_SPIN_US, ENV_STAGE, ENV_STAGE_ID, ENV_STAGE_NAMES, ENV_STATS_TOPIC, EXIT_CONFIG,
};
pub use error::{RuntimeError, StageError};
pub use gate::{Expected, StartGate, ENV_START_GATE};
pub use handoff::{Handoff, HandoffSender};
pub use join::SeqJoin;
pub use outputs::Outputs;
pub use pacing::{Next, Paced, PacedSource, Pacer, Pacing, PacingParams};
pub use params::{parse_params, ParamsError};
pub use ports::{FixedMessage, PortError};
pub use reader::{tool_node, TopicReader};
pub use run::{run, run_main, CHECK_OK_MARKER, FINISHED_MARKER, READY_MARKER};
pub use seq::SeqTracker;
pub use services::{create_topic, open_event, stats_topic_name, TopicFactory};
pub use stage::{Input, Payload, PortSpec, Stage, Tick};
pub use stale::remove_stale_resources;
pub use stats::Percentiles;
pub use watermark::{
    create_page as create_watermark_page, inherit as inherit_watermark_page, ENV_WATERMARKS_FD,
};
