//! Before anything starts, every stage executable validates its own parameters
//! (check mode of the runtime); a bad value is reported against launch.toml.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use pylonloc_common::runtime::{CHECK_OK_MARKER, ENV_CHECK, ENV_PARAMS, ENV_STAGE};

use crate::launch_file::{LaunchFile, StageSpec};

const CHECK_TIMEOUT: Duration = Duration::from_secs(20);

/// Runs every stage in check mode; the first failure becomes an error naming the
/// file, line and key of the offending parameter.
pub fn check_stages(file: &LaunchFile) -> Result<(), String> {
    for spec in &file.stages {
        check_stage(file, spec)?;
    }
    Ok(())
}

fn check_stage(file: &LaunchFile, spec: &StageSpec) -> Result<(), String> {
    let params = toml::to_string(&spec.params).map_err(|e| e.to_string())?;
    let mut child = Command::new(&spec.executable)
        .args(&spec.args)
        .envs(&spec.env)
        .env(ENV_CHECK, "1")
        .env(ENV_STAGE, &spec.name)
        .env(ENV_PARAMS, &params)
        .env("RUST_LOG", "error")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| {
            format!(
                "{}: stage `{}`: cannot run {}: {e}",
                file.path.display(),
                spec.name,
                spec.executable.display()
            )
        })?;
    let start = Instant::now();
    while child.try_wait().map_err(|e| e.to_string())?.is_none() {
        if start.elapsed() > CHECK_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!(
                "stage `{}`: {} did not finish its parameter check within {CHECK_TIMEOUT:?} (is it a pylonloc stage?)",
                spec.name,
                spec.executable.display()
            ));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let out = child.wait_with_output().map_err(|e| e.to_string())?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    if out.status.success() && stdout.lines().any(|l| l == CHECK_OK_MARKER) {
        return Ok(());
    }
    if out.status.success() {
        // Not built on the pylonloc runtime: nothing to check, and it exited at once.
        return Err(format!(
            "stage `{}`: {} exited during its parameter check without checking (it must use the pylonloc stage runtime)",
            spec.name,
            spec.executable.display()
        ));
    }
    let stderr = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = stderr
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect();
    let full = lines.join(" ");
    // A TOML error quotes the generated parameter text; its last line is the message.
    let message = if full.contains("TOML parse error") {
        lines.last().copied().unwrap_or("").to_owned()
    } else {
        full.clone()
    };
    let message = if message.is_empty() {
        format!("check failed ({})", out.status)
    } else {
        message
    };
    let key = offending_key(&params, &full);
    let location = key
        .as_deref()
        .and_then(|k| locate_param(&file.text, &spec.name, k))
        .map_or_else(
            || file.path.display().to_string(),
            |(l, c)| format!("{}:{l}:{c}", file.path.display()),
        );
    // The key leads the error already: the stage's own words for it would repeat it.
    let message = key
        .as_deref()
        .and_then(|k| message.split_once(&format!("invalid parameter `{k}`: ")))
        .map_or(message.clone(), |(_, m)| m.to_owned());
    let key = key.map_or_else(
        || format!("stages.{}.params", spec.name),
        |k| format!("stages.{}.params.{k}", spec.name),
    );
    Err(format!("{location}: {key}: {message}"))
}

/// The parameter a stage's TOML error points at: the key on the line it names.
fn offending_key(params: &str, message: &str) -> Option<String> {
    if let Some(rest) = message.split("invalid parameter `").nth(1) {
        return rest.split('`').next().map(str::to_owned);
    }
    let line: usize = message
        .split("at line ")
        .nth(1)?
        .split(|c: char| !c.is_ascii_digit())
        .next()?
        .parse()
        .ok()?;
    let text = params.lines().nth(line.checked_sub(1)?)?;
    let key = text.split('=').next()?.trim().trim_matches('"');
    (!key.is_empty()).then(|| key.to_owned())
}

/// Line and column of `key` (a dotted path, `fit.icp.metric`) among the
/// parameters of stage `stage` in the launch file, however the file writes the
/// tables (`[stages.S.params.fit]`, inline, dotted keys); the deepest part of the
/// path the file has, when it lacks the rest.
fn locate_param(text: &str, stage: &str, key: &str) -> Option<(usize, usize)> {
    pylonloc_common::text_position::locate_key(text, &format!("stages.{stage}.params.{key}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stage_error_is_traced_back_to_its_key_in_the_launch_file() {
        let params = "points = 5\nrate_hz = \"fast\"\n";
        let msg = "ERROR parameters of stage `source`: TOML parse error at line 2, column 11 | invalid type";
        assert_eq!(offending_key(params, msg).as_deref(), Some("rate_hz"));
        let msg = "ERROR stage `source`: invalid parameter `points`: 0 is too few";
        assert_eq!(offending_key(params, msg).as_deref(), Some("points"));
        let text = "[stages.source]\nexecutable = \"x\"\n[stages.source.params]\npoints = 5\nrate_hz = \"fast\"\n";
        assert_eq!(locate_param(text, "source", "rate_hz"), Some((5, 1)));
        let inline = "[stages.src]\nparams = { points = 5, rate_hz = 1 }\n";
        assert_eq!(locate_param(inline, "src", "rate_hz"), Some((2, 24)));
        // A key of a table below the stage's, and one inside an inline table.
        let nested =
            "[stages.icp.params]\nmap = \"m\"\n[stages.icp.params.fit]\nmax_points = 3000\n\
                      icp = { dof = \"xy_yaw\", metric = \"point_to_plane\", points = 3 }\n";
        assert_eq!(locate_param(nested, "icp", "fit.max_points"), Some((4, 1)));
        assert_eq!(locate_param(nested, "icp", "fit.icp.metric"), Some((5, 25)));
        assert_eq!(locate_param(nested, "icp", "fit.icp.points"), Some((5, 52)));
        assert_eq!(locate_param(nested, "icp", "fit.icp.missing"), Some((5, 1)));
        assert_eq!(locate_param(nested, "icp", "map"), Some((2, 1)));
    }
}
