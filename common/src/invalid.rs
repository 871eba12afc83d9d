//! Why a parameter value is refused: the key as the launch file spells it (dotted,
//! below the stage's parameters), the value given, and the rule it breaks. The
//! stage runtime reports it as `invalid parameter `KEY``, which the launcher finds
//! in the launch file, so a refusal points at the line of the value itself.

use std::fmt::Display;
use std::ops::RangeInclusive;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}{}", if value.is_empty() { format!(": {rule}") } else { format!(" = {value} {rule}") })]
pub struct Invalid {
    pub key: String,
    /// As given; empty when the rule is about the key as a whole.
    pub value: String,
    pub rule: Rule,
}

/// What a value must be.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Rule {
    #[error("must be above 0")]
    Positive,
    #[error("must be 0 or more")]
    NonNegative,
    #[error("must be a finite number")]
    Finite,
    #[error("must be within {0}")]
    Within(String),
    #[error("must be at least {0}")]
    AtLeast(String),
    #[error("must be at most {0}")]
    AtMost(String),
    #[error("{0}")]
    Other(String),
}

impl Invalid {
    pub fn new(key: impl Into<String>, value: impl Display, rule: Rule) -> Self {
        Self {
            key: key.into(),
            value: value.to_string(),
            rule,
        }
    }

    /// `value` refused for a reason of its own (what a parser, the OS or a library
    /// said of it).
    pub fn other(key: impl Into<String>, value: impl Display, why: impl Display) -> Self {
        Self::new(key, value, Rule::Other(why.to_string()))
    }

    /// The same refusal seen from the table that holds `table` (`icp` then `fit`:
    /// `fit.icp.max_iterations`).
    pub fn under(mut self, table: &str) -> Self {
        self.key = format!("{table}.{}", self.key);
        self
    }

    /// The value and the rule, without the key (for a caller that names the key).
    pub fn reason(&self) -> String {
        if self.value.is_empty() {
            self.rule.to_string()
        } else {
            format!("{} {}", self.value, self.rule)
        }
    }
}

/// `value` must be a number above 0 (NaN is not).
pub fn positive<T: Into<f64> + Display + Copy>(key: &str, value: T) -> Result<(), Invalid> {
    if value.into() > 0.0 {
        Ok(())
    } else {
        Err(Invalid::new(key, value, Rule::Positive))
    }
}

/// `text` must be a socket address (`host:port`).
pub fn address(key: &str, text: &str) -> Result<std::net::SocketAddr, Invalid> {
    text.parse()
        .map_err(|e| Invalid::other(key, text, format!("is not an address: {e}")))
}

/// `value` must be a number, not NaN or infinite.
pub fn finite(key: &str, value: f64) -> Result<(), Invalid> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Invalid::new(key, value, Rule::Finite))
    }
}

/// `value` must be 0 or more (NaN is not).
pub fn non_negative<T: Into<f64> + Display + Copy>(key: &str, value: T) -> Result<(), Invalid> {
    if value.into() >= 0.0 {
        Ok(())
    } else {
        Err(Invalid::new(key, value, Rule::NonNegative))
    }
}

/// `value` must be `min` or more.
pub fn at_least<T: PartialOrd + Display>(key: &str, value: T, min: T) -> Result<(), Invalid> {
    if value >= min {
        Ok(())
    } else {
        Err(Invalid::new(key, value, Rule::AtLeast(min.to_string())))
    }
}

/// `value` must lie in `range` (NaN does not).
pub fn within<T: PartialOrd + Display>(
    key: &str,
    value: T,
    range: RangeInclusive<T>,
) -> Result<(), Invalid> {
    if range.contains(&value) {
        Ok(())
    } else {
        let (lo, hi) = range.into_inner();
        Err(Invalid::new(
            key,
            value,
            Rule::Within(format!("{lo}..={hi}")),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refusal_names_the_key_the_value_and_the_rule() {
        assert!(positive("leaf_m", 0.25).is_ok());
        // An f32 shows as the file wrote it, not widened.
        assert_eq!(
            positive("leaf_m", -0.1f32).unwrap_err().to_string(),
            "leaf_m = -0.1 must be above 0"
        );
        let e = positive("leaf_m", 0.0).unwrap_err();
        assert_eq!(e.to_string(), "leaf_m = 0 must be above 0");
        assert_eq!(
            positive("leaf_m", f64::NAN).unwrap_err().reason(),
            "NaN must be above 0"
        );
        assert!(non_negative("margin", 0.0).is_ok());
        assert_eq!(
            finite("offset_deg", f64::INFINITY).unwrap_err().to_string(),
            "offset_deg = inf must be a finite number"
        );
        assert_eq!(
            non_negative("margin", -1.5).unwrap_err().to_string(),
            "margin = -1.5 must be 0 or more"
        );
        assert_eq!(
            within("densify_scans", 40, 1..=32)
                .unwrap_err()
                .under("tracking")
                .to_string(),
            "tracking.densify_scans = 40 must be within 1..=32"
        );
        assert!(within("densify_scans", 32, 1..=32).is_ok());
        assert_eq!(
            at_least("max_iterations", 0, 1).unwrap_err().to_string(),
            "max_iterations = 0 must be at least 1"
        );
        assert_eq!(
            address("bind", "0.0.0.0").unwrap_err().to_string(),
            "bind = 0.0.0.0 is not an address: invalid socket address syntax"
        );
        assert_eq!(address("bind", "127.0.0.1:7502").unwrap().port(), 7502);
        let whole = Invalid::new("map", "", Rule::Other("has no tower".into()));
        assert_eq!(whole.to_string(), "map: has no tower");
        assert_eq!(whole.reason(), "has no tower");
    }
}
