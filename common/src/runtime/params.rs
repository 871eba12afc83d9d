//! A stage's parameters from the TOML table the launcher hands it, and, when they
//! do not deserialize, the key that is wrong. Stages flatten their library
//! parameters into their own (`#[serde(flatten)]`), and serde then reads the
//! flattened part from a buffer that has lost its place in the text: toml reports
//! every error there at line 1, the first key of the table, whichever key it is.

use serde::de::DeserializeOwned;

/// The error, and the dotted path of the parameter it is about when one is found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamsError {
    pub key: Option<String>,
    pub message: String,
}

/// `text` as `P`; on error, the key whose removal makes the error go away (every
/// stage's parameters have defaults) or, failing that, change.
pub fn parse_params<P: DeserializeOwned>(text: &str) -> Result<P, ParamsError> {
    let err = match toml::from_str::<P>(text) {
        Ok(p) => return Ok(p),
        Err(e) => e,
    };
    let message = err.message().trim().to_owned();
    // A syntax error has its place in the text already, and no table to search.
    let Ok(table) = text.parse::<toml::Table>() else {
        return Err(ParamsError {
            key: None,
            message: err.to_string().trim().to_owned(),
        });
    };
    let mut leaves = Vec::new();
    leaf_paths(&table, &mut Vec::new(), &mut leaves);
    // Each leaf left out once: whether the error goes away (Some(true)) or changes.
    let outcomes: Vec<Option<bool>> = leaves
        .iter()
        .map(|path| {
            let mut t = table.clone();
            remove(&mut t, path);
            let text = toml::to_string(&t).ok()?;
            match toml::from_str::<P>(&text) {
                Ok(_) => Some(true),
                Err(e) => (e.message().trim() != message).then_some(false),
            }
        })
        .collect();
    let found = outcomes
        .iter()
        .position(|o| *o == Some(true))
        .or_else(|| outcomes.iter().position(|o| *o == Some(false)));
    Err(ParamsError {
        key: found.map(|i| leaves[i].join(".")),
        message,
    })
}

/// The dotted paths of every value of `table` that is not itself a table.
fn leaf_paths(table: &toml::Table, prefix: &mut Vec<String>, out: &mut Vec<Vec<String>>) {
    for (k, v) in table {
        prefix.push(k.clone());
        match v {
            toml::Value::Table(t) => leaf_paths(t, prefix, out),
            _ => out.push(prefix.clone()),
        }
        prefix.pop();
    }
}

fn remove(table: &mut toml::Table, path: &[String]) {
    match path {
        [] => {}
        [last] => {
            table.remove(last);
        }
        [first, rest @ ..] => {
            if let Some(toml::Value::Table(t)) = table.get_mut(first) {
                remove(t, rest);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Default, serde::Deserialize)]
    #[serde(default, deny_unknown_fields)]
    struct Inner {
        metric: Metric,
        points: usize,
    }

    #[derive(Debug, Default, serde::Deserialize)]
    #[serde(rename_all = "snake_case")]
    enum Metric {
        #[default]
        Plane,
        Point,
    }

    #[derive(Debug, Default, serde::Deserialize)]
    #[serde(default)]
    struct Library {
        rate_hz: f64,
        fit: Inner,
    }

    #[derive(Debug, Default, serde::Deserialize)]
    #[serde(default)]
    struct Stage {
        map: String,
        #[serde(flatten)]
        library: Library,
    }

    #[test]
    fn the_wrong_key_is_named_even_inside_a_flattened_table() {
        let text = "map = \"m.toml\"\nrate_hz = 2.0\n[fit]\npoints = 3\nmetric = \"lines\"\n";
        // What toml alone says: line 1, the `map` key.
        let plain = toml::from_str::<Stage>(text).unwrap_err().to_string();
        assert!(plain.contains("line 1"), "{plain}");
        let e = parse_params::<Stage>(text).unwrap_err();
        assert_eq!(e.key.as_deref(), Some("fit.metric"));
        assert!(e.message.starts_with("unknown variant `lines`"), "{e:?}");
        let e = parse_params::<Stage>("rate_hz = \"fast\"\n").unwrap_err();
        assert_eq!(e.key.as_deref(), Some("rate_hz"));
        let e = parse_params::<Stage>("[fit]\npoints = -3\n").unwrap_err();
        assert_eq!(e.key.as_deref(), Some("fit.points"));
    }

    #[test]
    fn good_parameters_parse_and_a_syntax_error_keeps_its_place() {
        let s = parse_params::<Stage>("map = \"x\"\n[fit]\nmetric = \"point\"\n").unwrap();
        assert_eq!(s.map, "x");
        assert!(matches!(s.library.fit.metric, Metric::Point));
        let e = parse_params::<Stage>("map = \n").unwrap_err();
        assert_eq!(e.key, None);
        assert!(e.message.contains("line 1"), "{e:?}");
    }
}
