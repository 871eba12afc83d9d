//! How the launcher tells a stage who it is: environment variables, so that the
//! stage's own command-line arguments stay free for the user.

use std::collections::BTreeMap;
use std::time::Duration;

use super::stage::{PortSpec, Stage};
use super::RuntimeError;
use crate::domain::{Domain, DEFAULT_DOMAIN};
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

/// Everything a stage process learns from its environment.
#[derive(Debug, Clone)]
pub struct StageEnv {
    pub name: String,
    pub id: u32,
    pub domain: Domain,
    pub params: String,
    pub inputs: Vec<String>,
    /// `None`: an optional output the launch file leaves unconnected (not opened).
    pub outputs: Vec<Option<String>>,
    /// Largest cloud each output port may publish (points).
    pub capacities: Vec<usize>,
    /// Busy-poll the inputs this long after each message before blocking (zero: block at once).
    pub spin: Duration,
    pub epoch_ns: u64,
    pub deadline: Duration,
    pub stats_topic: String,
}

impl StageEnv {
    /// Reads the environment. A stage started by hand (no launcher) gets its binary's
    /// name, the default domain, its port names as topic names and default parameters.
    pub fn from_env<S: Stage>(default_name: &str) -> Result<Self, RuntimeError> {
        let var = |key: &str| std::env::var(key).ok().filter(|v| !v.is_empty());
        let name = var(ENV_STAGE).unwrap_or_else(|| default_name.to_owned());
        let id = parse(ENV_STAGE_ID, var(ENV_STAGE_ID), 0u32)?;
        let epoch_ns = parse(ENV_EPOCH_NS, var(ENV_EPOCH_NS), 0u64)?;
        let deadline_ms = parse(ENV_DEADLINE_MS, var(ENV_DEADLINE_MS), 1000u64)?;
        let inputs = resolve_ports(ENV_INPUTS, var(ENV_INPUTS), S::INPUTS)?;
        let mapped = port_values(ENV_OUTPUTS, var(ENV_OUTPUTS), S::OUTPUTS)?;
        let outputs = resolve_ports(ENV_OUTPUTS, var(ENV_OUTPUTS), S::OUTPUTS)?
            .into_iter()
            .zip(S::OUTPUTS)
            .map(|(service, spec)| {
                (!spec.optional || mapped.contains_key(spec.name)).then_some(service)
            })
            .collect();
        let capacities = port_values(ENV_CAPACITIES, var(ENV_CAPACITIES), S::OUTPUTS)?;
        let capacities = S::OUTPUTS
            .iter()
            .map(|spec| match capacities.get(spec.name) {
                None => Ok(CLOUD_CAPACITY),
                Some(value) => match value.parse::<usize>() {
                    Ok(points) if points > 0 => Ok(points),
                    _ => Err(RuntimeError::Env {
                        var: ENV_CAPACITIES,
                        reason: format!("`{}={value}`: not a positive number of points", spec.name),
                    }),
                },
            })
            .collect::<Result<Vec<_>, _>>()?;
        let spin_us = parse(ENV_SPIN_US, var(ENV_SPIN_US), 0u64)?;
        let stats_topic =
            var(ENV_STATS_TOPIC).unwrap_or_else(|| super::stats_topic_name("", &name));
        Ok(Self {
            id,
            domain: Domain::from_env_or(DEFAULT_DOMAIN)?,
            params: var(ENV_PARAMS).unwrap_or_default(),
            inputs,
            outputs,
            capacities,
            spin: Duration::from_micros(spin_us),
            epoch_ns,
            deadline: Duration::from_millis(deadline_ms.max(1)),
            stats_topic,
            name,
        })
    }

    pub fn params<S: Stage>(&self) -> Result<S::Params, RuntimeError> {
        toml::from_str(&self.params).map_err(|e| RuntimeError::Params {
            stage: self.name.clone(),
            reason: e.to_string(),
        })
    }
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

/// Service name of each declared port, in declaration order.
fn resolve_ports(
    var: &'static str,
    value: Option<String>,
    specs: &[PortSpec],
) -> Result<Vec<String>, RuntimeError> {
    let map = port_values(var, value, specs)?;
    Ok(specs
        .iter()
        .map(|s| {
            map.get(s.name)
                .cloned()
                .unwrap_or_else(|| s.name.to_owned())
        })
        .collect())
}

/// `port=value` lines of a variable, each port one of `specs`.
fn port_values(
    var: &'static str,
    value: Option<String>,
    specs: &[PortSpec],
) -> Result<BTreeMap<String, String>, RuntimeError> {
    let mut map = BTreeMap::new();
    for line in value
        .as_deref()
        .unwrap_or("")
        .lines()
        .filter(|l| !l.trim().is_empty())
    {
        let (port, value) = line.split_once('=').ok_or_else(|| RuntimeError::Env {
            var,
            reason: format!("`{line}` is not `port=value`"),
        })?;
        if !specs.iter().any(|s| s.name == port) {
            let known: Vec<_> = specs.iter().map(|s| s.name).collect();
            return Err(RuntimeError::Env {
                var,
                reason: format!("unknown port `{port}`, the stage has {known:?}"),
            });
        }
        map.insert(port.to_owned(), value.to_owned());
    }
    Ok(map)
}
