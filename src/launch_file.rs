//! `launch.toml`: which stages run, with which parameters, wired to which topics.
//! Every error names the file, line, column and key, and is found before any
//! process starts.

use std::path::{Path, PathBuf};

use indexmap::IndexMap;
use pylonloc_common::msg::{MsgKind, CLOUD_CAPACITY};
use pylonloc_common::text_position::line_column;
use serde::Deserialize;
use toml::Spanned;

use crate::sched::{CpuSet, Placement, Policy, Priority};

/// 16 Mi points (256 MiB per sample): far beyond any LiDAR, small enough that the
/// shared-memory preflight still means something.
pub const MAX_CLOUD_CAPACITY: usize = 1 << 24;

/// What is wrong with a launch file (or a `--set` for it).
pub use pylonloc_common::toml_file::TomlFileError as LaunchFileError;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[serde(default)]
    pipeline: Pipeline,
    #[serde(default)]
    topics: IndexMap<String, Spanned<RawTopic>>,
    #[serde(default)]
    stages: IndexMap<String, Spanned<RawStage>>,
}

/// `[pipeline]`
#[derive(Debug, Clone, Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Pipeline {
    /// iceoryx2 domain; `PYLONLOC_DOMAIN` overrides it (tests run one domain each).
    pub domain: String,
    /// Prefix of every topic, e.g. the UAV name.
    pub namespace: String,
    /// How long a stage gets between SIGTERM and SIGKILL.
    pub stop_timeout_ms: u64,
    /// Stop by itself after this long (0: run until Ctrl-C or SIGTERM).
    pub duration_s: f64,
}

impl Default for Pipeline {
    fn default() -> Self {
        Self {
            domain: "pylonloc".into(),
            namespace: String::new(),
            stop_timeout_ms: 3000,
            duration_s: 0.0,
        }
    }
}

/// `name = "kind"`, or `name = { kind = "cloud", capacity = POINTS }` for clouds
/// larger than the default capacity.
#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum RawTopic {
    Kind(String),
    Table { kind: String, capacity: Option<i64> },
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStage {
    executable: Spanned<String>,
    #[serde(default)]
    args: Vec<String>,
    #[serde(default)]
    env: IndexMap<String, String>,
    #[serde(default)]
    params: toml::Table,
    #[serde(default)]
    inputs: IndexMap<String, Spanned<String>>,
    #[serde(default)]
    outputs: IndexMap<String, Spanned<String>>,
    #[serde(default)]
    restart: Restart,
    /// Start order; stages without one start after those with one, in file order.
    order: Option<i64>,
    #[serde(default = "default_deadline_ms")]
    deadline_ms: u64,
    /// A running stage that sends no statistics (its 1 Hz heartbeat) for this long is
    /// hung (stopped, deadlocked, spinning in `process`): the launcher kills it and
    /// restarts it per `restart`. 0: never.
    #[serde(default = "default_liveness_ms")]
    liveness_ms: u64,
    /// When this stage finishes its work (a simulated flight, a recording), the run ends.
    #[serde(default)]
    ends_run: bool,
    /// A stage declared but not started unless `--set STAGE.enabled=true` (the
    /// main job's viz stage).
    #[serde(default = "yes")]
    enabled: bool,
    /// Only evaluation stages may read ground truth.
    #[serde(default)]
    evaluation: bool,
    /// Low-latency waiting: busy-poll the inputs this long after each message before
    /// sleeping (trades a core for the wake-up latency). 0: always sleep.
    #[serde(default)]
    spin_us: u64,
    /// The CPUs the stage may run on: `[1]`, `"1-3"` (`sched.rs`).
    cpus: Option<Spanned<RawCpus>>,
    /// A real-time policy: `{ policy = "fifo", level = 10 }` ...
    priority: Option<Spanned<Priority>>,
    /// ... or a nice value for the normal one.
    nice: Option<Spanned<i32>>,
    /// A placement the machine refuses is an error (true) or a warning (false).
    #[serde(default = "yes")]
    sched_required: bool,
}

fn yes() -> bool {
    true
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum RawCpus {
    List(Vec<i64>),
    Text(String),
}

impl RawCpus {
    fn parse(&self) -> Result<CpuSet, String> {
        match self {
            RawCpus::Text(t) => t.parse(),
            RawCpus::List(l) => CpuSet::new(
                l.iter()
                    .map(|&c| {
                        usize::try_from(c).map_err(|_| format!("CPU {c} is not a CPU number"))
                    })
                    .collect::<Result<_, _>>()?,
            ),
        }
    }
}

fn default_deadline_ms() -> u64 {
    500
}

fn default_liveness_ms() -> u64 {
    3000
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Never,
    OnFailure,
    Always,
}

#[derive(Debug, Clone, Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Restart {
    pub policy: RestartPolicy,
    pub max_restarts: u32,
    /// First back-off; doubles with every restart in a row, up to `max_backoff_ms`.
    pub backoff_ms: u64,
    pub max_backoff_ms: u64,
}

impl Default for Restart {
    fn default() -> Self {
        Self {
            policy: RestartPolicy::OnFailure,
            max_restarts: 10,
            backoff_ms: 100,
            max_backoff_ms: 5000,
        }
    }
}

/// A topic: its service name (namespace applied), message kind and, for clouds, the
/// largest cloud it carries.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Topic {
    pub name: String,
    pub service: String,
    pub kind: MsgKind,
    /// Points (clouds only; 1 for the fixed-size kinds).
    pub capacity: usize,
}

impl From<&Topic> for pylonloc_common::control::TopicInfo {
    fn from(t: &Topic) -> Self {
        Self {
            name: t.name.clone(),
            service: t.service.clone(),
            kind: t.kind.name().to_owned(),
        }
    }
}

/// One stage, validated and resolved.
#[derive(Debug, Clone)]
pub struct StageSpec {
    pub name: String,
    pub id: u32,
    pub executable: PathBuf,
    pub args: Vec<String>,
    pub env: IndexMap<String, String>,
    pub params: toml::Table,
    /// port -> topic name
    pub inputs: IndexMap<String, String>,
    pub outputs: IndexMap<String, String>,
    pub restart: Restart,
    pub deadline_ms: u64,
    pub liveness_ms: u64,
    pub ends_run: bool,
    /// Started at launch (`enabled = false` declares a stage that `--set STAGE.enabled=true` starts).
    pub enabled: bool,
    pub spin_us: u64,
    /// Its CPUs and scheduling (`sched.rs`), and the line that asks for them.
    pub placement: Placement,
    pub placement_line: usize,
}

#[derive(Debug, Clone)]
pub struct LaunchFile {
    pub path: PathBuf,
    /// The file as read, for locating errors found later (preflight) and for the run's record.
    pub text: String,
    pub pipeline: Pipeline,
    pub topics: IndexMap<String, Topic>,
    /// In start order.
    pub stages: Vec<StageSpec>,
}

impl LaunchFile {
    pub fn load(path: &Path) -> Result<Self, LaunchFileError> {
        let text = pylonloc_common::toml_file::read(path)?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Self, LaunchFileError> {
        let file = path.display().to_string();
        let at = |span: core::ops::Range<usize>, message: String| {
            LaunchFileError::at(&file, text, span.start, message)
        };
        let raw: RawFile = pylonloc_common::toml_file::parse(text, &file)?;
        if raw.stages.is_empty() {
            return Err(LaunchFileError::semantic(
                &file,
                "no [stages.<name>] table: nothing to launch",
            ));
        }
        pylonloc_common::domain::Domain::new(&raw.pipeline.domain)
            .map_err(|e| LaunchFileError::semantic(&file, format!("pipeline.domain: {e}")))?;

        let mut topics = IndexMap::new();
        for (name, topic) in &raw.topics {
            let span = topic.span();
            let (kind, capacity) = match topic.get_ref() {
                RawTopic::Kind(kind) => (kind, None),
                RawTopic::Table { kind, capacity } => (kind, *capacity),
            };
            let parsed: MsgKind = kind
                .parse()
                .map_err(|e: String| at(span.clone(), format!("topics.{name}: {e}")))?;
            if name.is_empty() || name.contains(['=', '\n']) {
                return Err(at(
                    span,
                    format!("topics.{name}: a topic name must be non-empty, without `=`"),
                ));
            }
            let capacity = match (parsed, capacity) {
                (kind, None) if kind.is_slice() => CLOUD_CAPACITY,
                (kind, Some(points)) if kind.is_slice() && (1..=MAX_CLOUD_CAPACITY as i64).contains(&points) => {
                    points as usize
                }
                (kind, Some(points)) if kind.is_slice() => {
                    return Err(at(
                        span,
                        format!(
                            "topics.{name}.capacity: {points} points is not in 1..={MAX_CLOUD_CAPACITY}"
                        ),
                    ))
                }
                (_, None) => 1,
                (kind, Some(_)) => {
                    return Err(at(
                        span,
                        format!("topics.{name}.capacity: only cloud and returns topics have a capacity, this one carries {kind}"),
                    ))
                }
            };
            let service = match raw.pipeline.namespace.as_str() {
                "" => name.clone(),
                ns => format!("{ns}/{name}"),
            };
            topics.insert(
                name.clone(),
                Topic {
                    name: name.clone(),
                    service,
                    kind: parsed,
                    capacity,
                },
            );
        }

        let base = path.parent().unwrap_or(Path::new("."));
        let mut stages = Vec::new();
        for (index, (name, stage)) in raw.stages.iter().enumerate() {
            let span = stage.span();
            let stage = stage.get_ref();
            if name.is_empty()
                || !name
                    .bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
            {
                return Err(at(
                    span,
                    format!("stages.{name}: a stage name is [A-Za-z0-9_-]"),
                ));
            }
            for (port, topic) in stage.inputs.iter().chain(&stage.outputs) {
                if !topics.contains_key(topic.get_ref()) {
                    let known: Vec<_> = topics.keys().cloned().collect();
                    return Err(at(
                        topic.span(),
                        format!(
                            "stages.{name}: port `{port}` uses topic `{}`, which is not declared in [topics] (declared: {known:?})",
                            topic.get_ref()
                        ),
                    ));
                }
            }
            for (port, topic) in &stage.inputs {
                if topics[topic.get_ref()].kind == MsgKind::GroundTruth && !stage.evaluation {
                    return Err(at(
                        topic.span(),
                        format!(
                            "stages.{name}: port `{port}` reads ground truth `{}`, which only stages with `evaluation = true` may do",
                            topic.get_ref()
                        ),
                    ));
                }
            }
            let executable = resolve_executable(stage.executable.get_ref(), base).ok_or_else(|| {
                at(
                    stage.executable.span(),
                    format!(
                        "stages.{name}.executable: `{}` not found (looked beside pylonloc and on PATH; build it with `cargo build --release --workspace`)",
                        stage.executable.get_ref()
                    ),
                )
            })?;
            let placement = Placement {
                cpus: match &stage.cpus {
                    Some(c) => Some(
                        c.get_ref()
                            .parse()
                            .map_err(|e| at(c.span(), format!("stages.{name}.cpus: {e}")))?,
                    ),
                    None => None,
                },
                priority: stage.priority.as_ref().map(|p| *p.get_ref()),
                nice: stage.nice.as_ref().map(|n| *n.get_ref()),
                required: stage.sched_required,
            };
            // Where `pylonloc status` says the placement was asked for.
            let placement_span = [
                stage.cpus.as_ref().map(|c| c.span()),
                stage.priority.as_ref().map(|p| p.span()),
                stage.nice.as_ref().map(|n| n.span()),
            ]
            .into_iter()
            .flatten()
            .next()
            .unwrap_or(span.clone());
            placement.validate().map_err(|e| {
                // At the value refused: `nice` or the priority table.
                let refused = if e.key.starts_with("nice") {
                    stage.nice.as_ref().map(|n| n.span())
                } else {
                    stage.priority.as_ref().map(|p| p.span())
                };
                at(
                    refused.unwrap_or(span.clone()),
                    format!("stages.{name}.{e}"),
                )
            })?;
            stages.push((
                stage.order.unwrap_or(i64::MAX),
                index,
                StageSpec {
                    name: name.clone(),
                    id: index as u32,
                    executable,
                    args: stage.args.clone(),
                    env: stage.env.clone(),
                    params: stage.params.clone(),
                    inputs: stage
                        .inputs
                        .iter()
                        .map(|(p, t)| (p.clone(), t.get_ref().clone()))
                        .collect(),
                    outputs: stage
                        .outputs
                        .iter()
                        .map(|(p, t)| (p.clone(), t.get_ref().clone()))
                        .collect(),
                    restart: stage.restart.clone(),
                    deadline_ms: stage.deadline_ms,
                    liveness_ms: stage.liveness_ms,
                    ends_run: stage.ends_run,
                    enabled: stage.enabled,
                    spin_us: stage.spin_us,
                    placement,
                    placement_line: line_column(text, placement_span.start).0,
                },
            ));
        }
        stages.sort_by_key(|(order, index, _)| (*order, *index));
        Ok(Self {
            path: path.to_owned(),
            text: text.to_owned(),
            pipeline: raw.pipeline,
            topics,
            stages: stages.into_iter().map(|(_, _, s)| s).collect(),
        })
    }

    #[cfg(test)]
    pub fn stage(&self, name: &str) -> Option<&StageSpec> {
        self.stages.iter().find(|s| s.name == name)
    }

    /// Applies `--set STAGE.KEY=VALUE` to the parameters.
    pub fn apply_override(&mut self, arg: &str) -> Result<(), LaunchFileError> {
        let err = |message: String| LaunchFileError::Override {
            arg: arg.to_owned(),
            message,
        };
        let (path, value) = arg
            .split_once('=')
            .ok_or_else(|| err("expected STAGE.KEY=VALUE".into()))?;
        let (stage, key) = path
            .split_once('.')
            .ok_or_else(|| err("expected STAGE.KEY=VALUE".into()))?;
        let known: Vec<_> = self.stages.iter().map(|s| s.name.clone()).collect();
        let spec = self
            .stages
            .iter_mut()
            .find(|s| s.name == stage)
            .ok_or_else(|| err(format!("unknown stage `{stage}` (stages: {known:?})")))?;
        match key {
            "cpus" | "priority" | "nice" | "sched_required" => {
                set_placement(&mut spec.placement, key, value).map_err(err)
            }
            "enabled" => {
                spec.enabled = parse_bool(value).map_err(err)?;
                Ok(())
            }
            _ => set_param(&mut spec.params, key, value).map_err(err),
        }
    }

    /// Leaves out the stages declared with `enabled = false` (after `--set`): what
    /// is launched is what remains.
    pub fn drop_disabled(&mut self) {
        self.stages.retain(|s| s.enabled);
    }

    /// Asks the machine for every stage's placement before any stage starts: a
    /// part it refuses is an error naming the stage and line, or, where the stage
    /// says `sched_required = false`, dropped with a warning (returned).
    pub fn check_placements(&mut self) -> Result<Vec<String>, LaunchFileError> {
        let mut warnings = Vec::new();
        for spec in &mut self.stages {
            for (part, why) in spec.placement.probe() {
                let refused = |then: &str| LaunchFileError::Invalid {
                    file: self.path.display().to_string(),
                    line: spec.placement_line,
                    column: 1,
                    message: format!("stages.{}: {why}{then}", spec.name),
                };
                if spec.placement.required {
                    return Err(refused(" (sched_required = false runs it without)"));
                }
                warnings.push(refused("; runs without it (sched_required = false)").to_string());
                spec.placement = spec.placement.without(part);
            }
        }
        Ok(warnings)
    }
}

/// `--set STAGE.cpus=1-3`, `STAGE.nice=-5`, `STAGE.priority=fifo:10` or `none`,
/// `STAGE.sched_required=false`.
fn set_placement(p: &mut Placement, key: &str, value: &str) -> Result<(), String> {
    let none = value.is_empty() || value == "none";
    match key {
        "cpus" => p.cpus = if none { None } else { Some(value.parse()?) },
        "nice" => {
            p.nice = if none {
                None
            } else {
                Some(
                    value
                        .parse()
                        .map_err(|_| format!("`{value}` is not a nice value"))?,
                )
            }
        }
        "priority" => {
            p.priority = if none {
                None
            } else {
                let (policy, level) = value
                    .split_once(':')
                    .ok_or_else(|| format!("`{value}`: expected POLICY:LEVEL (fifo:10, rr:5)"))?;
                let policy = match policy {
                    "fifo" => Policy::Fifo,
                    "rr" => Policy::Rr,
                    other => return Err(format!("policy `{other}`: expected fifo or rr")),
                };
                let level = level
                    .parse()
                    .map_err(|_| format!("`{level}` is not a priority level"))?;
                Some(Priority { policy, level })
            }
        }
        _ => p.required = parse_bool(value)?,
    }
    p.validate().map_err(|e| e.to_string())
}

fn parse_bool(value: &str) -> Result<bool, String> {
    value
        .parse()
        .map_err(|_| format!("`{value}` is not true or false"))
}

/// Sets `key` (which must exist in `params`; `a.b` reaches into the table `a`) to
/// `value`, typed like the existing value.
pub fn set_param(params: &mut toml::Table, key: &str, value: &str) -> Result<(), String> {
    use pylonloc_common::overrides::{set, Missing};
    set(params, key, value, Missing::Refuse).map_err(|e| e.to_string())
}

/// A workspace binary name is looked up beside the running `pylonloc`, then on PATH;
/// a path is taken relative to the launch file.
fn resolve_executable(name: &str, base: &Path) -> Option<PathBuf> {
    let is_file = |p: &Path| p.is_file();
    if name.contains('/') {
        let p = if Path::new(name).is_absolute() {
            PathBuf::from(name)
        } else {
            base.join(name)
        };
        return is_file(&p).then_some(p);
    }
    let beside = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|d| d.join(name)));
    if let Some(p) = beside.filter(|p| is_file(p)) {
        return Some(p);
    }
    std::env::var_os("PATH")
        .map(|paths| {
            std::env::split_paths(&paths)
                .map(|d| d.join(name))
                .find(|p| is_file(p))
        })
        .unwrap_or(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
[pipeline]
namespace = "uav1"

[topics]
scan = "cloud"

[stages.src]
executable = "/bin/true"
outputs = { out = "scan" }
params = { points = 10, rate_hz = 10.0 }

[stages.snk]
executable = "/bin/true"
order = -1
inputs = { in = "scan" }
"#;

    #[test]
    fn a_good_file_resolves_topics_and_start_order() {
        let f = LaunchFile::parse(GOOD, Path::new("t.toml")).unwrap();
        assert_eq!(f.topics["scan"].service, "uav1/scan");
        assert_eq!(f.stages[0].name, "snk");
        assert_eq!(f.stages[1].id, 0);
    }

    #[test]
    fn an_unknown_key_is_reported_with_line_and_name() {
        let bad = GOOD.replace("order = -1", "ordr = -1");
        let msg = LaunchFile::parse(&bad, Path::new("t.toml"))
            .unwrap_err()
            .to_string();
        assert!(msg.starts_with("t.toml:"), "{msg}");
        assert!(msg.contains("ordr"), "{msg}");
    }

    #[test]
    fn an_undeclared_topic_names_its_line() {
        let bad = GOOD.replace("in = \"scan\"", "in = \"scna\"");
        let msg = LaunchFile::parse(&bad, Path::new("t.toml"))
            .unwrap_err()
            .to_string();
        assert!(msg.starts_with("t.toml:16:17:"), "{msg}");
        assert!(msg.contains("scna"), "{msg}");
    }

    #[test]
    fn an_override_reaches_into_nested_tables() {
        let mut t: toml::Table = toml::from_str("[filter]\nscale = 1.0\nname = \"a\"").unwrap();
        set_param(&mut t, "filter.scale", "40").unwrap();
        assert_eq!(t["filter"]["scale"].as_float(), Some(40.0));
        let e = set_param(&mut t, "filtre.scale", "1").unwrap_err();
        assert!(e.contains("filtre") && e.contains("filter"), "{e}");
        let e = set_param(&mut t, "filter.name.x", "1").unwrap_err();
        assert!(e.contains("`name` is not a table"), "{e}");
        assert!(set_param(&mut t, "filter.scael", "1")
            .unwrap_err()
            .contains("scael"));
    }

    #[test]
    fn overrides_keep_the_type_of_the_file() {
        let mut f = LaunchFile::parse(GOOD, Path::new("t.toml")).unwrap();
        f.apply_override("src.points=20").unwrap();
        assert_eq!(
            f.stage("src").unwrap().params["points"].as_integer(),
            Some(20)
        );
        assert!(f.apply_override("src.points=many").is_err());
        assert!(f
            .apply_override("src.pionts=1")
            .unwrap_err()
            .to_string()
            .contains("pionts"));
        assert!(f
            .apply_override("nope.points=1")
            .unwrap_err()
            .to_string()
            .contains("unknown stage"));
    }

    #[test]
    fn a_disabled_stage_is_left_out_unless_the_command_line_enables_it() {
        let text = GOOD.replace("order = -1", "order = -1\nenabled = false");
        let names = |f: &LaunchFile| f.stages.iter().map(|s| s.name.clone()).collect::<Vec<_>>();
        let mut f = LaunchFile::parse(&text, Path::new("t.toml")).unwrap();
        f.drop_disabled();
        assert_eq!(names(&f), ["src"]);
        let mut f = LaunchFile::parse(&text, Path::new("t.toml")).unwrap();
        f.apply_override("snk.enabled=true").unwrap();
        f.drop_disabled();
        assert_eq!(names(&f), ["snk", "src"]);
        let e = f.apply_override("snk.enabled=yes").unwrap_err().to_string();
        assert!(e.contains("`yes` is not true or false"), "{e}");
    }

    #[test]
    fn a_placement_is_read_from_the_file_and_set_from_the_command_line() {
        let text = GOOD.replace("order = -1", "order = -1\ncpus = \"0-1,3\"\nnice = 5");
        let mut f = LaunchFile::parse(&text, Path::new("t.toml")).unwrap();
        let snk = &f.stage("snk").unwrap().placement;
        assert_eq!(snk.to_string(), "cpus 0-1,3 nice 5");
        assert_eq!(f.stage("snk").unwrap().placement_line, 16);
        assert!(snk.required);
        // Nice and a real-time policy exclude each other, from either side.
        let e = f
            .apply_override("snk.priority=fifo:10")
            .unwrap_err()
            .to_string();
        assert!(e.contains("exclude"), "{e}");
        f.apply_override("snk.nice=none").unwrap();
        f.apply_override("snk.priority=fifo:10").unwrap();
        f.apply_override("src.cpus=[1]").unwrap_err();
        f.apply_override("src.cpus=1").unwrap();
        f.apply_override("src.sched_required=false").unwrap();
        assert_eq!(
            f.stage("snk").unwrap().placement.to_string(),
            "cpus 0-1,3 fifo 10"
        );
        let src = &f.stage("src").unwrap().placement;
        assert_eq!((src.to_string().as_str(), src.required), ("cpus 1", false));
        for bad in [
            "snk.priority=fifo",
            "snk.priority=idle:3",
            "snk.priority=rr:0",
        ] {
            assert!(f.apply_override(bad).is_err(), "{bad} was accepted");
        }
        // In the file, an out-of-range level names its line.
        let text = GOOD.replace(
            "order = -1",
            "order = -1\npriority = { policy = \"rr\", level = 120 }",
        );
        let msg = LaunchFile::parse(&text, Path::new("t.toml"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.starts_with("t.toml:16:") && msg.contains("1..=99"),
            "{msg}"
        );
    }

    #[test]
    fn a_cloud_topic_may_have_its_own_capacity_and_nothing_else_may() {
        let big = GOOD.replace(
            "scan = \"cloud\"",
            "scan = { kind = \"cloud\", capacity = 1048576 }",
        );
        let f = LaunchFile::parse(&big, Path::new("t.toml")).unwrap();
        assert_eq!(f.topics["scan"].capacity, 1 << 20);
        let default = LaunchFile::parse(GOOD, Path::new("t.toml")).unwrap();
        assert_eq!(default.topics["scan"].capacity, CLOUD_CAPACITY);
        for (bad, expected) in [
            (
                "scan = { kind = \"cloud\", capacity = 0 }",
                "topics.scan.capacity: 0 points",
            ),
            (
                "scan = { kind = \"odometry\", capacity = 10 }",
                "only cloud and returns topics have a capacity",
            ),
        ] {
            let text = GOOD.replace("scan = \"cloud\"", bad);
            let msg = LaunchFile::parse(&text, Path::new("t.toml"))
                .unwrap_err()
                .to_string();
            assert!(msg.starts_with("t.toml:6:"), "{msg}");
            assert!(msg.contains(expected), "{msg}");
        }
    }
}
