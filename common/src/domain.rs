//! An iceoryx2 domain: the set of services one pipeline sees. Each domain gets its
//! own file prefix, so two pipelines (or two tests) on one machine never meet.

use iceoryx2::prelude::*;

/// Environment variable that selects the domain; the launcher sets it for its stages.
pub const DOMAIN_ENV: &str = "PYLONLOC_DOMAIN";
pub const DEFAULT_DOMAIN: &str = "pylonloc";
const MAX_LEN: usize = 40;

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Domain {
    name: String,
}

#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum DomainError {
    #[error("domain name `{0}` must be 1 to {MAX_LEN} characters of [A-Za-z0-9_-]")]
    InvalidName(String),
}

impl Domain {
    pub fn new(name: &str) -> Result<Self, DomainError> {
        let valid = !name.is_empty()
            && name.len() <= MAX_LEN
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
        if valid {
            Ok(Self {
                name: name.to_owned(),
            })
        } else {
            Err(DomainError::InvalidName(name.to_owned()))
        }
    }

    /// `$PYLONLOC_DOMAIN`, else `fallback`.
    pub fn from_env_or(fallback: &str) -> Result<Self, DomainError> {
        match std::env::var(DOMAIN_ENV) {
            Ok(name) if !name.is_empty() => Self::new(&name),
            _ => Self::new(fallback),
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Prefix of every file iceoryx2 creates for this domain (in /dev/shm and its root path).
    pub fn file_prefix(&self) -> String {
        format!("pyl_{}_", self.name)
    }

    /// The iceoryx2 configuration of this domain; everything else stays at its default.
    pub fn iceoryx2_config(&self) -> Config {
        let mut config = Config::default();
        // The name was validated in `new`, so it is a valid file name.
        if let Ok(prefix) = FileName::new(self.file_prefix().as_bytes()) {
            config.global.prefix = prefix;
        }
        config
    }

    /// Files of this domain left in /dev/shm (empty after a clean stop).
    pub fn shm_files(&self) -> Vec<std::path::PathBuf> {
        let prefix = self.file_prefix();
        std::fs::read_dir("/dev/shm")
            .map(|dir| {
                dir.filter_map(|e| e.ok())
                    .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
                    .map(|e| e.path())
                    .collect()
            })
            .unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn domain_names_are_restricted_to_file_name_characters() {
        assert!(Domain::new("test-42_a").is_ok());
        assert!(Domain::new("").is_err());
        assert!(Domain::new("a/b").is_err());
        assert!(Domain::new(&"x".repeat(41)).is_err());
        assert_eq!(
            Domain::new("t1")
                .unwrap()
                .iceoryx2_config()
                .global
                .prefix
                .as_str(),
            "pyl_t1_"
        );
    }
}
