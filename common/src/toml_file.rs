//! Our TOML files (launch files, scenarios, tower maps) read and parsed, and what
//! is wrong with one: the file, with the line and column where there is one.

use std::path::Path;

use crate::text_position::line_column;

#[derive(Debug, thiserror::Error)]
pub enum TomlFileError {
    #[error("{file}: cannot read: {reason}")]
    Read { file: String, reason: String },
    #[error("{file}:{line}:{column}: {message}")]
    Invalid {
        file: String,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{file}: {message}")]
    Semantic { file: String, message: String },
    /// A `--set KEY=VALUE` the file's contents refuse.
    #[error("--set {arg}: {message}")]
    Override { arg: String, message: String },
}

impl TomlFileError {
    /// What is wrong at byte `offset` of `text`, the contents of `file`.
    pub fn at(file: &str, text: &str, offset: usize, message: impl Into<String>) -> Self {
        let (line, column) = line_column(text, offset);
        Self::Invalid {
            file: file.to_owned(),
            line,
            column,
            message: message.into(),
        }
    }

    /// What is wrong with `file` as a whole.
    pub fn semantic(file: &str, message: impl Into<String>) -> Self {
        Self::Semantic {
            file: file.to_owned(),
            message: message.into(),
        }
    }
}

/// The text of the file at `path`.
pub fn read(path: &Path) -> Result<String, TomlFileError> {
    std::fs::read_to_string(path).map_err(|e| TomlFileError::Read {
        file: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// `text`, the contents of `file`, as a `T`; a value it refuses is placed at its
/// line and column.
pub fn parse<T: serde::de::DeserializeOwned>(text: &str, file: &str) -> Result<T, TomlFileError> {
    toml::from_str(text).map_err(|e| match e.span() {
        Some(span) => TomlFileError::at(
            file,
            text,
            unknown_key_at(text, span.start, e.message()),
            e.message(),
        ),
        None => TomlFileError::semantic(file, e.message()),
    })
}

/// Where the error lies: a table that does not know a key is reported at the
/// table's start (a tagged one, such as a trajectory, at its own start); the key's
/// own line is the one to show.
fn unknown_key_at(text: &str, table_start: usize, message: &str) -> usize {
    let start = table_start.min(text.len());
    let Some(key) = message
        .strip_prefix("unknown field `")
        .and_then(|m| m.split('`').next())
    else {
        return start;
    };
    let mut offset = start;
    for line in text[start..].split_inclusive('\n') {
        let after_key = line.trim_start().strip_prefix(key);
        if after_key.is_some_and(|rest| rest.starts_with([' ', '='])) {
            return offset;
        }
        offset += line.len();
    }
    start
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Rate {
        rate_hz: f64,
    }

    #[test]
    fn a_refusal_names_the_file_and_the_line_of_the_value() {
        let e = parse::<Rate>("# a comment\nrate_hz = \"ten\"\n", "flight.toml").unwrap_err();
        assert!(e.to_string().starts_with("flight.toml:2:11: "), "{e}");
        let e = parse::<Rate>("rate_hz = 1.0\nrate = 2\n", "flight.toml").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("flight.toml:2:1: unknown field `rate`"),
            "{e}"
        );
        let e = parse::<Rate>("", "flight.toml").unwrap_err();
        assert!(e.to_string().contains("rate_hz"), "{e}");
        let e = read(Path::new("/nonexistent/flight.toml")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("/nonexistent/flight.toml: cannot read: "),
            "{e}"
        );
    }
}
