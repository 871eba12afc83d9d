//! How the launcher tells a stage who it is: environment variables, so that the
//! stage's own command-line arguments stay free for the user.

use std::collections::BTreeMap;
use std::os::fd::RawFd;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use super::gate::ENV_START_GATE;
use super::stage::{PortSpec, Stage};
use super::watermark::ENV_WATERMARKS_FD;
use super::RuntimeError;
use crate::domain::{Domain, DEFAULT_DOMAIN, DOMAIN_ENV};
use crate::msg::CLOUD_CAPACITY;

pub const ENV_STAGE: &str = "PYLONLOC_STAGE";
pub const ENV_STAGE_ID: &str = "PYLONLOC_STAGE_ID";
/// The stage's parameter table, as TOML.
pub const ENV_PARAMS: &str = "PYLONLOC_PARAMS";
/// `port=service` lines.
pub const ENV_INPUTS: &str = "PYLONLOC_INPUTS";
pub const ENV_OUTPUTS: &str = "PYLONLOC_OUTPUTS";
/// `port=points` lines: the cloud capacity of output topics that do not use the default.
pub const ENV_CAPACITIES: &str = "PYLONLOC_CAPACITIES";
/// How long a stage polls its inputs after each message before it sleeps (µs).
pub const ENV_SPIN_US: &str = "PYLONLOC_SPIN_US";
/// Pipeline epoch, ns since the Unix epoch: sources count their periods from it.
pub const ENV_EPOCH_NS: &str = "PYLONLOC_EPOCH_NS";
pub const ENV_DEADLINE_MS: &str = "PYLONLOC_DEADLINE_MS";
/// How often the launcher has restarted this stage before this process (0: first start).
pub const ENV_RESTARTS: &str = "PYLONLOC_RESTARTS";

/// Whether this process is a restart of its stage (after a crash, hang or kill).
pub fn is_restart() -> bool {
    std::env::var(ENV_RESTARTS).is_ok_and(|n| n.parse::<u32>().is_ok_and(|n| n > 0))
}
pub const ENV_STATS_TOPIC: &str = "PYLONLOC_STATS_TOPIC";
/// When set, the stage only validates its environment and parameters, then exits:
/// the launcher's preflight check, run before any process of the pipeline starts.
pub const ENV_CHECK: &str = "PYLONLOC_CHECK";
/// The run's results folder (where evaluation stages write their files).
pub const ENV_RESULTS: &str = "PYLONLOC_RESULTS";
/// Every stage's name, comma separated, in the order of their ids.
pub const ENV_STAGE_NAMES: &str = "PYLONLOC_STAGE_NAMES";
/// Exit code of a stage whose configuration is wrong (sysexits EX_CONFIG): restarting will not help.
pub const EXIT_CONFIG: u8 = 78;

/// Everything the launcher tells a stage process, written into its environment by
/// [`StageEnv::apply_to`] and read back by [`StageEnv::from_env`]: one type for both
/// ends, so a variable cannot be written under one name and read under another.
#[derive(Debug, Clone)]
pub struct StageEnv {
    pub name: String,
    pub id: u32,
    pub domain: Domain,
    /// The stage's parameter table, as TOML.
    pub params: String,
    /// `(port, service)` of each input the launch file connects.
    pub inputs: Vec<(String, String)>,
    /// `(port, service)` of each output the launch file connects.
    pub outputs: Vec<(String, String)>,
    /// `(port, points)`: the cloud capacity of outputs whose topic does not use the default.
    pub capacities: Vec<(String, String)>,
    /// Busy-poll the inputs this long after each message before blocking (zero: block at once).
    pub spin: Duration,
    pub epoch_ns: u64,
    pub deadline: Duration,
    /// How often the launcher restarted this stage before this process.
    pub restarts: u32,
    pub stats_topic: String,
    /// The run's results folder.
    pub results: Option<PathBuf>,
    /// Every stage's name, in the order of their ids.
    pub stage_names: Vec<String>,
    /// The stage's watermark page, inherited across exec (see `watermark`).
    pub watermarks_fd: Option<RawFd>,
    /// Whether the stage waits for the launcher's start gate (only the first start does).
    pub start_gate: bool,
}

/// A stage's ports resolved against its declaration: the service of every input,
/// of every output (`None`: an optional output the launch file leaves unconnected,
/// not opened) and the largest cloud each output may publish, in declaration order.
#[derive(Debug, Clone)]
pub struct StagePorts {
    pub inputs: Vec<String>,
    pub outputs: Vec<Option<String>>,
    pub capacities: Vec<usize>,
}

impl StageEnv {
    /// What a stage started by hand (no launcher) gets: its binary's name, the
    /// default domain, its port names as topic names and default parameters.
    pub fn standalone(name: &str) -> Result<Self, RuntimeError> {
        Ok(Self {
            name: name.to_owned(),
            id: 0,
            domain: Domain::new(DEFAULT_DOMAIN)?,
            params: String::new(),
            inputs: Vec::new(),
            outputs: Vec::new(),
            capacities: Vec::new(),
            spin: Duration::ZERO,
            epoch_ns: 0,
            deadline: Duration::from_millis(1000),
            restarts: 0,
            stats_topic: super::stats_topic_name("", name),
            results: None,
            stage_names: Vec::new(),
            watermarks_fd: None,
            start_gate: false,
        })
    }

    /// Writes every variable into the environment of the stage's process.
    pub fn apply_to(&self, command: &mut Command) {
        let lines = |pairs: &[(String, String)]| {
            pairs
                .iter()
                .map(|(port, value)| format!("{port}={value}\n"))
                .collect::<String>()
        };
        command
            .env(DOMAIN_ENV, self.domain.name())
            .env(ENV_STAGE, &self.name)
            .env(ENV_STAGE_ID, self.id.to_string())
            .env(ENV_PARAMS, &self.params)
            .env(ENV_INPUTS, lines(&self.inputs))
            .env(ENV_OUTPUTS, lines(&self.outputs))
            .env(ENV_CAPACITIES, lines(&self.capacities))
            .env(ENV_SPIN_US, self.spin.as_micros().to_string())
            .env(ENV_EPOCH_NS, self.epoch_ns.to_string())
            .env(ENV_DEADLINE_MS, self.deadline.as_millis().to_string())
            .env(ENV_RESTARTS, self.restarts.to_string())
            .env(ENV_STATS_TOPIC, &self.stats_topic)
            .env(
                ENV_RESULTS,
                self.results.as_deref().unwrap_or(Path::new("")),
            )
            .env(ENV_STAGE_NAMES, self.stage_names.join(","))
            .env(
                ENV_WATERMARKS_FD,
                self.watermarks_fd
                    .map_or(String::new(), |fd| fd.to_string()),
            )
            .env(ENV_START_GATE, if self.start_gate { "1" } else { "" });
    }

    /// Reads the environment; what is not set keeps its [`standalone`](Self::standalone) value.
    pub fn from_env(default_name: &str) -> Result<Self, RuntimeError> {
        Self::from_vars(default_name, |key| std::env::var(key).ok())
    }

    /// [`from_env`](Self::from_env) over any source of variables (an empty one is unset).
    pub fn from_vars(
        default_name: &str,
        lookup: impl Fn(&str) -> Option<String>,
    ) -> Result<Self, RuntimeError> {
        let var = |key: &str| lookup(key).filter(|v| !v.is_empty());
        let name = var(ENV_STAGE).unwrap_or_else(|| default_name.to_owned());
        let deadline_ms = parse(ENV_DEADLINE_MS, var(ENV_DEADLINE_MS), 1000u64)?;
        let spin_us = parse(ENV_SPIN_US, var(ENV_SPIN_US), 0u64)?;
        let watermarks_fd = match var(ENV_WATERMARKS_FD) {
            None => None,
            Some(v) => Some(parse(ENV_WATERMARKS_FD, Some(v), 0)?),
        };
        Ok(Self {
            id: parse(ENV_STAGE_ID, var(ENV_STAGE_ID), 0u32)?,
            domain: Domain::new(&var(DOMAIN_ENV).unwrap_or_else(|| DEFAULT_DOMAIN.to_owned()))?,
            params: var(ENV_PARAMS).unwrap_or_default(),
            inputs: pairs(ENV_INPUTS, var(ENV_INPUTS))?,
            outputs: pairs(ENV_OUTPUTS, var(ENV_OUTPUTS))?,
            capacities: pairs(ENV_CAPACITIES, var(ENV_CAPACITIES))?,
            spin: Duration::from_micros(spin_us),
            epoch_ns: parse(ENV_EPOCH_NS, var(ENV_EPOCH_NS), 0u64)?,
            deadline: Duration::from_millis(deadline_ms.max(1)),
            restarts: parse(ENV_RESTARTS, var(ENV_RESTARTS), 0u32)?,
            stats_topic: var(ENV_STATS_TOPIC).unwrap_or_else(|| super::stats_topic_name("", &name)),
            results: var(ENV_RESULTS).map(PathBuf::from),
            stage_names: var(ENV_STAGE_NAMES)
                .map(|v| v.split(',').map(str::to_owned).collect())
                .unwrap_or_default(),
            watermarks_fd,
            start_gate: var(ENV_START_GATE).is_some(),
            name,
        })
    }

    /// The ports of `S`, each the service the launch file connects it to, or its
    /// own name when none is given; a port `S` does not declare is an error.
    pub fn ports<S: Stage>(&self) -> Result<StagePorts, RuntimeError> {
        let inputs = known(ENV_INPUTS, &self.inputs, S::INPUTS)?;
        let outputs = known(ENV_OUTPUTS, &self.outputs, S::OUTPUTS)?;
        let capacities = known(ENV_CAPACITIES, &self.capacities, S::OUTPUTS)?;
        let service = |map: &BTreeMap<&str, &str>, spec: &PortSpec| {
            map.get(spec.name).map_or(spec.name, |s| s).to_owned()
        };
        Ok(StagePorts {
            inputs: S::INPUTS
                .iter()
                .map(|spec| service(&inputs, spec))
                .collect(),
            outputs: S::OUTPUTS
                .iter()
                .map(|spec| {
                    (!spec.optional || outputs.contains_key(spec.name))
                        .then(|| service(&outputs, spec))
                })
                .collect(),
            capacities: S::OUTPUTS
                .iter()
                .map(|spec| match capacities.get(spec.name) {
                    None => Ok(CLOUD_CAPACITY),
                    Some(value) => match value.parse::<usize>() {
                        Ok(points) if points > 0 => Ok(points),
                        _ => Err(RuntimeError::Env {
                            var: ENV_CAPACITIES,
                            reason: format!(
                                "`{}={value}`: not a positive number of points",
                                spec.name
                            ),
                        }),
                    },
                })
                .collect::<Result<Vec<_>, _>>()?,
        })
    }

    pub fn params<S: Stage>(&self) -> Result<S::Params, RuntimeError> {
        super::parse_params(&self.params).map_err(|e| RuntimeError::Params {
            stage: self.name.clone(),
            key: e.key,
            reason: e.message,
        })
    }
}

/// The run's results folder, for a stage that writes files (`ENV_RESULTS`).
pub fn results_dir() -> Option<PathBuf> {
    std::env::var_os(ENV_RESULTS)
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
}

/// Every stage's name in the order of their ids, so trace entries can be named.
pub fn stage_names() -> Vec<String> {
    std::env::var(ENV_STAGE_NAMES)
        .unwrap_or_default()
        .split(',')
        .map(str::to_owned)
        .collect()
}

fn parse<T: std::str::FromStr>(
    var: &'static str,
    value: Option<String>,
    default: T,
) -> Result<T, RuntimeError>
where
    T::Err: std::fmt::Display,
{
    match value {
        None => Ok(default),
        Some(v) => v.parse().map_err(|e: T::Err| RuntimeError::Env {
            var,
            reason: format!("`{v}`: {e}"),
        }),
    }
}

/// `port=value` lines of a variable.
fn pairs(var: &'static str, value: Option<String>) -> Result<Vec<(String, String)>, RuntimeError> {
    value
        .as_deref()
        .unwrap_or("")
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|line| {
            line.split_once('=')
                .map(|(port, value)| (port.to_owned(), value.to_owned()))
                .ok_or_else(|| RuntimeError::Env {
                    var,
                    reason: format!("`{line}` is not `port=value`"),
                })
        })
        .collect()
}

/// `pairs` by port, each port one of `specs`.
fn known<'a>(
    var: &'static str,
    pairs: &'a [(String, String)],
    specs: &[PortSpec],
) -> Result<BTreeMap<&'a str, &'a str>, RuntimeError> {
    let mut map = BTreeMap::new();
    for (port, value) in pairs {
        if !specs.iter().any(|s| s.name == port) {
            let known: Vec<_> = specs.iter().map(|s| s.name).collect();
            return Err(RuntimeError::Env {
                var,
                reason: format!("unknown port `{port}`, the stage has {known:?}"),
            });
        }
        map.insert(port.as_str(), value.as_str());
    }
    Ok(map)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::MsgKind;

    struct Probe;

    impl Stage for Probe {
        type Params = ();
        const INPUTS: &'static [PortSpec] = &[
            PortSpec::new("scan", MsgKind::Cloud),
            PortSpec::new("odom", MsgKind::Odometry),
        ];
        const OUTPUTS: &'static [PortSpec] = &[
            PortSpec::new("out", MsgKind::Cloud),
            PortSpec::optional("debug", MsgKind::Cloud),
        ];
        fn new(_: ()) -> Result<Self, crate::runtime::StageError> {
            Ok(Probe)
        }
    }

    /// The variables `apply_to` gives a command, as the stage would read them.
    fn written(env: &StageEnv) -> BTreeMap<String, String> {
        let mut command = Command::new("true");
        env.apply_to(&mut command);
        command
            .get_envs()
            .filter_map(|(k, v)| Some((k.to_str()?.to_owned(), v?.to_str()?.to_owned())))
            .collect()
    }

    fn launched() -> StageEnv {
        StageEnv {
            name: "filter".into(),
            id: 3,
            domain: Domain::new("t42").unwrap(),
            params: "leaf_m = 0.25\n".into(),
            inputs: vec![("scan".into(), "uav1/scan".into())],
            outputs: vec![("out".into(), "uav1/filtered".into())],
            capacities: vec![("out".into(), "524288".into())],
            spin: Duration::from_micros(150),
            epoch_ns: 1_700_000_000_000_000_000,
            deadline: Duration::from_millis(250),
            restarts: 2,
            stats_topic: "uav1/stats/filter".into(),
            results: Some(PathBuf::from("/tmp/run")),
            stage_names: vec!["sim".into(), "filter".into()],
            watermarks_fd: Some(7),
            start_gate: true,
        }
    }

    #[test]
    fn what_the_launcher_writes_the_stage_reads_back() {
        let env = launched();
        let vars = written(&env);
        let back = StageEnv::from_vars("unused", |k| vars.get(k).cloned()).unwrap();
        assert_eq!(format!("{back:?}"), format!("{env:?}"));
        let ports = back.ports::<Probe>().unwrap();
        // Unconnected ports take their own names; an optional output is not opened.
        assert_eq!(ports.inputs, ["uav1/scan", "odom"]);
        assert_eq!(ports.outputs, [Some("uav1/filtered".to_owned()), None]);
        assert_eq!(ports.capacities, [524_288, CLOUD_CAPACITY]);
    }

    #[test]
    fn a_stage_started_by_hand_is_standalone() {
        let env = StageEnv::from_vars("segment", |_| None).unwrap();
        assert_eq!(
            format!("{env:?}"),
            format!("{:?}", StageEnv::standalone("segment").unwrap())
        );
        // Nothing written for a restart-free, ungated start reads as set.
        let vars = written(&StageEnv::standalone("segment").unwrap());
        let back = StageEnv::from_vars("other", |k| vars.get(k).cloned()).unwrap();
        assert_eq!(back.name, "segment");
        assert!(!back.start_gate && back.watermarks_fd.is_none() && back.results.is_none());
    }

    #[test]
    fn a_bad_variable_is_named_with_its_value() {
        let mut vars = written(&launched());
        vars.insert(ENV_INPUTS.into(), "lidar=uav1/scan\n".into());
        let env = StageEnv::from_vars("x", |k| vars.get(k).cloned()).unwrap();
        let e = env.ports::<Probe>().unwrap_err().to_string();
        assert!(e.contains(ENV_INPUTS) && e.contains("`lidar`"), "{e}");
        vars.insert(ENV_INPUTS.into(), "scan=uav1/scan\n".into());
        vars.insert(ENV_CAPACITIES.into(), "out=lots\n".into());
        let env = StageEnv::from_vars("x", |k| vars.get(k).cloned()).unwrap();
        let e = env.ports::<Probe>().unwrap_err().to_string();
        assert!(e.contains("out=lots"), "{e}");
        vars.insert(ENV_DEADLINE_MS.into(), "soon".into());
        let e = StageEnv::from_vars("x", |k| vars.get(k).cloned())
            .unwrap_err()
            .to_string();
        assert!(e.contains(ENV_DEADLINE_MS) && e.contains("soon"), "{e}");
    }
}
