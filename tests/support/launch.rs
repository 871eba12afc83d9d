//! Launch files for tests, built and edited by key (`LaunchFile`): the main job's,
//! the runtime's test chain, and one that must be refused before anything starts.

use std::path::Path;
use std::process::Command;

use super::*;

/// A launch file for a test, edited by key rather than by text: a key that is not
/// where the test expects it fails the test instead of leaving the file unchanged.
/// Comments and layout of what is not edited stay as they were.
#[derive(Clone)]
pub struct LaunchFile {
    doc: toml_edit::DocumentMut,
}

impl Default for LaunchFile {
    fn default() -> Self {
        Self::new()
    }
}

impl LaunchFile {
    /// The pipeline table the tests' own chains share, and nothing else.
    pub fn new() -> Self {
        let doc = "[pipeline]\nnamespace = \"uav1\"\nstop_timeout_ms = 3000\n\n[topics]\n"
            .parse()
            .unwrap();
        Self { doc }
    }

    /// The main job's launch file (`launch.toml`), runnable from a test's folder:
    /// its maps and scenario given by absolute path.
    pub fn main() -> Self {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let doc = std::fs::read_to_string(root.join("launch.toml"))
            .unwrap()
            .parse()
            .unwrap();
        Self { doc }.scenario(&root.join("scenarios/emi.toml"))
    }

    /// Flies `scenario` and gives its map to every stage that reads one.
    pub fn scenario(self, scenario: &Path) -> Self {
        let path = scenario.display().to_string();
        let mut file = self.set("stages.sim.params.scenario", path.as_str());
        for stage in ["segment", "icp", "viz"] {
            if file.has(&format!("stages.{stage}.params.map")) {
                file = file.set(&format!("stages.{stage}.params.map"), path.as_str());
            }
        }
        file
    }

    /// A topic of message kind `kind`.
    pub fn topic(self, name: &str, kind: &str) -> Self {
        self.set(&format!("topics.{name}"), kind)
    }

    /// A stage running `executable`, its ports as (port, topic) pairs.
    pub fn stage(
        mut self,
        name: &str,
        executable: &str,
        inputs: &[(&str, &str)],
        outputs: &[(&str, &str)],
    ) -> Self {
        let stages = self.doc["stages"].or_insert(toml_edit::table());
        stages.as_table_mut().unwrap().set_implicit(true);
        let mut stage = toml_edit::Table::new();
        stage.insert("executable", toml_edit::value(executable));
        for (key, ports) in [("inputs", inputs), ("outputs", outputs)] {
            if !ports.is_empty() {
                let table: toml_edit::InlineTable = ports.iter().copied().collect();
                stage.insert(key, toml_edit::value(table));
            }
        }
        stages[name] = toml_edit::Item::Table(stage);
        self
    }

    /// Adds the TOML `text` (keys and values, as a launch file writes them) to
    /// `stages.<stage>.params`.
    pub fn params(mut self, stage: &str, text: &str) -> Self {
        let given: toml_edit::DocumentMut = text
            .parse()
            .unwrap_or_else(|e| panic!("params of `{stage}`: {e}"));
        let params = self.doc["stages"][stage]["params"].or_insert(toml_edit::table());
        let params = params.as_table_mut().unwrap();
        for (key, item) in given.iter() {
            params.insert(key, item.clone());
        }
        self
    }

    /// Sets the dotted `key` (every table above it must exist; inline tables too).
    pub fn set(mut self, key: &str, value: impl Into<toml_edit::Value>) -> Self {
        let (parent, leaf) = key.rsplit_once('.').unwrap_or(("", key));
        let table = self.table_mut(parent, key);
        table.insert(leaf, toml_edit::Item::Value(value.into()));
        self
    }

    /// Removes the dotted `key`, a value or a whole table; it must exist.
    pub fn remove(mut self, key: &str) -> Self {
        let (parent, leaf) = key.rsplit_once('.').unwrap_or(("", key));
        let table = self.table_mut(parent, key);
        assert!(
            table.remove(leaf).is_some(),
            "the launch file has no `{key}`"
        );
        self
    }

    /// Whether the dotted `key` exists.
    pub fn has(&self, key: &str) -> bool {
        let mut item = self.doc.as_item();
        for part in key.split('.') {
            match item.as_table_like().and_then(|t| t.get(part)) {
                Some(next) => item = next,
                None => return false,
            }
        }
        true
    }

    /// The file's text.
    pub fn text(&self) -> String {
        self.doc.to_string()
    }

    fn table_mut(&mut self, path: &str, key: &str) -> &mut dyn toml_edit::TableLike {
        let mut table: &mut dyn toml_edit::TableLike = self.doc.as_table_mut();
        for part in path.split('.').filter(|p| !p.is_empty()) {
            table = table
                .get_mut(part)
                .and_then(toml_edit::Item::as_table_like_mut)
                .unwrap_or_else(|| panic!("the launch file has no table `{path}` for `{key}`"));
        }
        table
    }
}

/// A TOML array of integers (a stage's `cpus`, say).
/// An inline table of (key, string) pairs, as a stage's ports are written.
pub fn inline(pairs: &[(&str, &str)]) -> toml_edit::Value {
    toml_edit::Value::InlineTable(pairs.iter().copied().collect())
}

pub fn ints(items: &[i64]) -> toml_edit::Value {
    toml_edit::Value::Array(items.iter().copied().collect())
}

/// A TOML array of strings (a stage's `set`, say).
pub fn array(items: &[&str]) -> toml_edit::Value {
    toml_edit::Value::Array(items.iter().copied().collect())
}

/// Adds a `record` stage writing the simulated flight's topics to
/// `{dir}/flight.mcap`, passing fuse's `scan_done` on as `recorded`.
pub fn with_recorder(file: LaunchFile) -> LaunchFile {
    let topics = [
        "scan",
        "gps",
        "fcu",
        "estimate",
        "gps_only",
        "clusters",
        "fix",
        "scan_done",
    ];
    let inputs: Vec<(&str, &str)> = topics.iter().map(|t| (*t, *t)).collect();
    file.stage("record", "record", &inputs, &[("recorded", "recorded")])
        .params("record", "file = \"{dir}/flight.mcap\"")
}

/// The main job's launch file with the lockstep simulator paced by the recorder's
/// `recorded` (with [`with_recorder`]): a recorder starved of CPU under the suite's load
/// then slows the flight instead of losing messages from its full input buffers, so
/// the file holds every one.
pub fn paced_by_recorder(file: LaunchFile) -> LaunchFile {
    file.topic("recorded", "estimate")
        .set("stages.sim.inputs.done", "recorded")
}

/// source -> relay -> sink, full-size clouds at `rate_hz`; `extra_source_params` is
/// TOML added to the source's parameters.
pub fn chain(rate_hz: f64, extra_source_params: &str) -> String {
    chain_file(rate_hz, extra_source_params).text()
}

/// [`chain`] as a [`LaunchFile`], to edit by key.
pub fn chain_file(rate_hz: f64, extra_source_params: &str) -> LaunchFile {
    LaunchFile::new()
        .topic("scan", "cloud")
        .topic("relayed", "cloud")
        .stage("source", "synth-source", &[], &[("out", "scan")])
        .params(
            "source",
            &format!("points = 262144\nrate_hz = {rate_hz}\n{extra_source_params}"),
        )
        .stage("relay", "relay", &[("in", "scan")], &[("out", "relayed")])
        .set(
            "stages.relay.restart",
            toml_edit::Value::InlineTable(
                [
                    ("policy", toml_edit::Value::from("on-failure")),
                    ("max_restarts", 5.into()),
                    ("backoff_ms", 100.into()),
                ]
                .into_iter()
                .collect(),
            ),
        )
        .params("relay", "tag = \"v1\"")
        .stage("sink", "sink", &[("in", "relayed")], &[])
        .params("sink", "seq_log = \"{dir}/seq.log\"")
}

/// Launches `toml` (as `broken.toml` in a new temporary folder, `{dir}` replaced by
/// that folder) for 2 s with `args`, in its own domain.
pub fn launch_file(
    test: &str,
    toml: &str,
    args: &[&str],
) -> (std::process::Output, String, tempfile::TempDir) {
    build_stage_binaries();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("broken.toml");
    std::fs::write(
        &file,
        toml.replace("{dir}", &dir.path().display().to_string()),
    )
    .unwrap();
    let domain = domain(test);
    let out = Command::new(PYLONLOC)
        .arg("launch")
        .arg(&file)
        .args(["--duration", "2", "--out"])
        .arg(dir.path().join("out"))
        .args(args)
        .env("PYLONLOC_DOMAIN", &domain)
        .output()
        .unwrap();
    (out, domain, dir)
}

/// Launches `toml` as [`launch_file`] does and expects a refusal that names the
/// line of the first line containing `needle` and every one of `expect`, with no
/// stage started and no shared memory created.
pub fn assert_launch_refused(test: &str, toml: &str, needle: &str, expect: &[&str]) {
    let (out, domain, _dir) = launch_file(test, toml, &[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "`{needle}` was accepted: {err}");
    let line = toml
        .lines()
        .position(|l| l.contains(needle))
        .unwrap_or_else(|| panic!("`{needle}` is not in the launch file"))
        + 1;
    assert!(err.contains(&format!("broken.toml:{line}:")), "{err}");
    for e in expect {
        assert!(err.contains(e), "expected `{e}` in: {err}");
    }
    assert!(!err.contains("started `"), "a stage was started: {err}");
    assert!(stale_files(&domain).is_empty(), "shared memory was created");
}
