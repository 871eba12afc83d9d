use crate::msg::MsgKind;

/// Errors of one call into a stage. The runtime logs them and serves the next
/// message: a bad input costs that input, never the process.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    #[error("cloud of {len} points on output `{port}` exceeds the capacity of {capacity} points; not published")]
    CloudTooLarge {
        port: &'static str,
        len: usize,
        capacity: usize,
    },
    #[error("output `{port}` carries {expected}, not {got}")]
    WrongKind {
        port: &'static str,
        expected: MsgKind,
        got: MsgKind,
    },
    #[error("no output port {0}")]
    NoSuchPort(usize),
    #[error("output `{0}` is optional and the launch file does not connect it")]
    NotConnected(&'static str),
    #[error("invalid parameter `{key}`: {reason}")]
    InvalidParam { key: &'static str, reason: String },
    /// A value that breaks a rule of its library, named by its dotted key.
    #[error("invalid parameter `{}`: {}", .0.key, .0.reason())]
    Invalid(#[from] crate::invalid::Invalid),
    #[error("bad input: {0}")]
    BadInput(String),
    /// A bridge out of the pipeline (ROS 2, MAVLink) could not publish.
    #[error("publishing on `{port}` failed: {reason}")]
    Send { port: &'static str, reason: String },
    #[error("publishing on `{port}` failed: {source}")]
    Port {
        port: &'static str,
        source: super::ports::PortError,
    },
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

impl StageError {
    /// A parameter the stage cannot use (a map that does not load, a scenario
    /// that does not parse), with why.
    pub fn invalid_param(key: &'static str, reason: impl core::fmt::Display) -> Self {
        StageError::InvalidParam {
            key,
            reason: reason.to_string(),
        }
    }
}

/// Errors that keep a stage from starting or running at all.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    #[error("environment variable {var}: {reason}")]
    Env { var: &'static str, reason: String },
    /// `key` is the dotted path of the parameter, when one is to blame; the
    /// launcher finds it in the launch file by the words `invalid parameter`.
    #[error("parameters of stage `{stage}`: {}{reason}", key.as_ref().map_or(String::new(), |k| format!("invalid parameter `{k}`: ")))]
    Params {
        stage: String,
        key: Option<String>,
        reason: String,
    },
    #[error("stage `{stage}`: {source}")]
    Stage { stage: String, source: StageError },
    #[error("iceoryx2: {what}: {reason}")]
    Ipc { what: String, reason: String },
    #[error(transparent)]
    Domain(#[from] crate::domain::DomainError),
}

impl RuntimeError {
    pub(crate) fn ipc(what: impl Into<String>, reason: impl core::fmt::Debug) -> Self {
        RuntimeError::Ipc {
            what: what.into(),
            reason: format!("{reason:?}"),
        }
    }
}
