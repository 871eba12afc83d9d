//! A broken launch.toml, a missing executable or a bad override is reported with
//! file, line and key before any process starts.

mod support;

use support::{chain, launch_file};

fn stderr(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Launches the test chain with `from` replaced by `to` and expects a refusal that
/// names the line of `to` and contains every one of `expect`, with nothing started.
fn assert_refused(test: &str, from: &str, to: &str, expect: &[&str]) {
    let toml = chain(10.0, "").replace(from, to);
    assert_ne!(toml, chain(10.0, ""), "`{from}` is not in the test file");
    support::assert_launch_refused(test, &toml, to, expect);
}

#[test]
fn a_misspelt_key_names_file_line_and_key_and_starts_nothing() {
    assert_refused(
        "misspelt",
        "restart = {",
        "restrat = {",
        &["unknown field `restrat`"],
    );
}

#[test]
fn a_toml_syntax_error_names_its_line() {
    assert_refused("syntax", "rate_hz = 10", "rate_hz = = 10", &[]);
}

#[test]
fn a_wrongly_typed_value_names_the_key() {
    assert_refused(
        "typed",
        "stop_timeout_ms = 3000",
        "stop_timeout_ms = \"soon\"",
        &["invalid type"],
    );
}

#[test]
fn a_missing_executable_is_reported_before_anything_starts() {
    assert_refused(
        "noexec",
        "executable = \"relay\"",
        "executable = \"no-such-stage\"",
        &["stages.relay.executable", "not found"],
    );
}

#[test]
fn an_undeclared_topic_is_an_error() {
    assert_refused(
        "topic",
        "inputs = { in = \"relayed\" }",
        "inputs = { in = \"relayd\" }",
        &["`relayd`", "not declared"],
    );
}

#[test]
fn an_override_of_an_unknown_stage_or_key_or_with_the_wrong_type_is_an_error() {
    let toml = chain(10.0, "");
    for (arg, expect) in [
        ("nosuch.points=1", "unknown stage `nosuch`"),
        ("source.pionts=1", "unknown parameter `pionts`"),
        ("source.points=many", "`many` is not a integer"),
    ] {
        let (out, _, _dir) = launch_file("override", &toml, &["--set", arg]);
        assert!(!out.status.success(), "{arg} was accepted");
        assert!(stderr(&out).contains(expect), "{arg}: {}", stderr(&out));
    }
}

#[test]
fn an_override_reaches_the_stage() {
    let toml = chain(20.0, "");
    let (out, _, dir) = launch_file("override-ok", &toml, &["--set", "source.points=1000"]);
    assert!(out.status.success(), "{}", stderr(&out));
    let log = std::fs::read_to_string(dir.path().join("seq.log")).unwrap();
    assert!(!log.is_empty());
    assert!(
        log.lines()
            .all(|l| l.split_whitespace().nth(1) == Some("1000")),
        "{log}"
    );
    // The run's folder records the file and the override.
    let used = std::fs::read_to_string(dir.path().join("out/launch.toml")).unwrap();
    assert!(used.contains("# --set source.points=1000"));
}

#[test]
fn a_parameter_the_stage_rejects_is_reported_against_the_launch_file() {
    for (from, to, expect) in [
        (
            "rate_hz = 10",
            "rate_hz = \"fast\"",
            "invalid type: string \"fast\", expected f64",
        ),
        (
            "points = 262144",
            "pionts = 262144",
            "unknown field `pionts`",
        ),
        ("rate_hz = 10", "rate_hz = -1", "-1 is not in (0, 1000]"),
    ] {
        let key = format!("stages.source.params.{}:", to.split(' ').next().unwrap());
        assert_refused("params", from, to, &[&key, expect]);
    }
}

#[test]
fn only_an_evaluation_stage_may_read_ground_truth() {
    let toml = chain(10.0, "")
        .replace(
            "relayed = \"cloud\"",
            "relayed = \"cloud\"\ntruth = \"ground_truth\"",
        )
        .replace(
            "inputs = { in = \"relayed\" }",
            "inputs = { in = \"relayed\", truth = \"truth\" }",
        );
    let (out, _, _dir) = launch_file("truth", &toml, &[]);
    assert!(!out.status.success());
    let err = stderr(&out);
    assert!(
        err.contains("reads ground truth `truth`") && err.contains("evaluation = true"),
        "{err}"
    );
}

#[test]
fn a_bad_value_deep_in_a_stages_library_parameters_names_its_own_key() {
    // The icp stage flattens the library's parameters into its own, and toml then
    // places every error there at the table's first key (`map`): the key must
    // still be the one that is wrong, at its own line and column.
    let toml = support::LaunchFile::main()
        .set("stages.icp.params.fit.icp.metric", "point_to_lines")
        .text();
    let column = toml
        .lines()
        .find(|l| l.contains("point_to_lines"))
        .and_then(|l| l.find("metric"))
        .unwrap()
        + 1;
    support::assert_launch_refused(
        "deep_key",
        &toml,
        "point_to_lines",
        &[
            &format!(":{column}: stages.icp.params.fit.icp.metric: unknown variant"),
            "expected `point_to_point` or `point_to_plane`",
        ],
    );
}

#[test]
fn a_value_a_library_rule_refuses_is_reported_at_its_own_key_with_the_value() {
    // Deserialized fine, refused by the library's validation (`invalid.rs`): the
    // launcher still points at the value's own line and column, and says the value
    // and the rule.
    for (key, value, needle, expect) in [
        (
            "stages.icp.params.fit.icp.max_iterations",
            toml_edit::Value::from(0),
            "max_iterations = 0",
            "stages.icp.params.fit.icp.max_iterations: 0 must be at least 1",
        ),
        (
            "stages.segment.params.cluster.tolerance_m",
            toml_edit::Value::from(-0.5),
            "tolerance_m = -0.5",
            "stages.segment.params.cluster.tolerance_m: -0.5 must be above 0",
        ),
        (
            // In an inline table.
            "stages.filter.params.ground.max_tilt_deg",
            toml_edit::Value::from(120.0),
            "max_tilt_deg = 120.0",
            "stages.filter.params.ground.max_tilt_deg: 120 must be within 0..=90",
        ),
    ] {
        let toml = support::LaunchFile::main().set(key, value).text();
        let leaf = key.rsplit('.').next().unwrap();
        let column = toml
            .lines()
            .find(|l| l.contains(needle))
            .and_then(|l| l.find(leaf))
            .unwrap()
            + 1;
        support::assert_launch_refused(
            "library_rule",
            &toml,
            needle,
            &[&format!(":{column}: {expect}")],
        );
    }
}
