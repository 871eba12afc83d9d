//! `KEY.PATH=VALUE` settings on a TOML table: the one way `--set` changes a stage's
//! parameters in a launch file, a scenario, or `pylonloc perceive`'s parameters.
//! A value takes the type of the one it replaces (a string as written, anything
//! else as TOML; an integer where a float was becomes that float).

use toml::{Table, Value};

/// What to do with a key the table does not have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Missing {
    /// An error naming the keys that are there: a launch file's parameters are
    /// all written out, so a key it lacks is a typo.
    Refuse,
    /// Added (tables on the way too), the value parsed as TOML or else taken as a
    /// string: a scenario leaves optional sections out, and its own parser then
    /// refuses what it does not know.
    Insert,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverrideError {
    #[error("expected KEY=VALUE")]
    NoValue,
    #[error("empty key")]
    EmptyKey,
    #[error("`{0}` is not a table")]
    NotATable(String),
    #[error("unknown parameter `{key}` (parameters in the file: {known:?})")]
    Unknown { key: String, known: Vec<String> },
    #[error("`{value}` is not a {expected}")]
    WrongType {
        value: String,
        expected: &'static str,
    },
}

/// Applies `KEY.PATH=VALUE` to `table`.
pub fn apply(table: &mut Table, assignment: &str, missing: Missing) -> Result<(), OverrideError> {
    let (path, value) = assignment.split_once('=').ok_or(OverrideError::NoValue)?;
    set(table, path, value, missing)
}

/// Sets the dotted key `path` of `table` to `value`.
pub fn set(
    table: &mut Table,
    path: &str,
    value: &str,
    missing: Missing,
) -> Result<(), OverrideError> {
    let keys: Vec<&str> = path.split('.').collect();
    let (last, parents) = keys.split_last().ok_or(OverrideError::EmptyKey)?;
    if last.is_empty() {
        return Err(OverrideError::EmptyKey);
    }
    let unknown = |key: &str, t: &Table| OverrideError::Unknown {
        key: key.to_owned(),
        known: t.keys().cloned().collect(),
    };
    let mut t = table;
    for &k in parents.iter().filter(|k| !k.is_empty()) {
        let next = match missing {
            Missing::Insert => t
                .entry(k.to_owned())
                .or_insert_with(|| Value::Table(Table::new())),
            Missing::Refuse if !t.contains_key(k) => return Err(unknown(k, t)),
            Missing::Refuse => &mut t[k],
        };
        t = next
            .as_table_mut()
            .ok_or_else(|| OverrideError::NotATable(k.to_owned()))?;
    }
    let parsed = match (t.get(*last), missing) {
        (Some(current), _) => like(current, value).ok_or_else(|| OverrideError::WrongType {
            value: value.to_owned(),
            expected: current.type_str(),
        })?,
        (None, Missing::Insert) => parse(value).unwrap_or_else(|| Value::String(value.to_owned())),
        (None, Missing::Refuse) => return Err(unknown(last, t)),
    };
    t.insert((*last).to_owned(), parsed);
    Ok(())
}

/// `value` as a value of `current`'s type.
fn like(current: &Value, value: &str) -> Option<Value> {
    if current.is_str() {
        return Some(Value::String(value.to_owned()));
    }
    match (current, parse(value)?) {
        (Value::Float(_), Value::Integer(i)) => Some(Value::Float(i as f64)),
        (_, v) => (v.type_str() == current.type_str()).then_some(v),
    }
}

fn parse(value: &str) -> Option<Value> {
    let parsed: Table = toml::from_str(&format!("v = {value}")).ok()?;
    parsed.get("v").cloned()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> Table {
        toml::from_str("[filter]\nscale = 1.0\nname = \"a\"\nn = 3\nlist = [1, 2]").unwrap()
    }

    #[test]
    fn a_value_takes_the_type_of_the_one_it_replaces() {
        let mut t = table();
        set(&mut t, "filter.scale", "40", Missing::Refuse).unwrap();
        assert_eq!(t["filter"]["scale"].as_float(), Some(40.0));
        set(&mut t, "filter.name", "40", Missing::Refuse).unwrap();
        assert_eq!(t["filter"]["name"].as_str(), Some("40"));
        apply(&mut t, "filter.list=[3, 4, 5]", Missing::Refuse).unwrap();
        assert_eq!(t["filter"]["list"].as_array().map(Vec::len), Some(3));
        assert_eq!(
            set(&mut t, "filter.n", "many", Missing::Insert),
            Err(OverrideError::WrongType {
                value: "many".into(),
                expected: "integer"
            })
        );
        assert!(set(&mut t, "filter.n", "1.5", Missing::Refuse).is_err());
    }

    #[test]
    fn a_missing_key_is_refused_by_name_or_inserted() {
        let mut t = table();
        let e = set(&mut t, "filtre.scale", "1", Missing::Refuse).unwrap_err();
        assert!(
            e.to_string().contains("`filtre`") && e.to_string().contains("filter"),
            "{e}"
        );
        let e = set(&mut t, "filter.scael", "1", Missing::Refuse).unwrap_err();
        assert!(e.to_string().contains("`scael`"), "{e}");
        let e = set(&mut t, "filter.name.x", "1", Missing::Insert).unwrap_err();
        assert_eq!(e.to_string(), "`name` is not a table");
        set(&mut t, "lidar.columns", "1024", Missing::Insert).unwrap();
        assert_eq!(t["lidar"]["columns"].as_integer(), Some(1024));
        set(&mut t, "label", "hello world", Missing::Insert).unwrap();
        assert_eq!(t["label"].as_str(), Some("hello world"));
        assert_eq!(
            apply(&mut t, "nothing", Missing::Insert),
            Err(OverrideError::NoValue)
        );
        assert_eq!(
            apply(&mut t, "a.=1", Missing::Insert),
            Err(OverrideError::EmptyKey)
        );
    }
}
