//! A zenoh session from launch.toml's endpoints, and a received sample in the
//! wire format's terms.

use std::time::Duration;

use zenoh::sample::Sample;
use zenoh::{Config, Session, Wait};

use super::wire::{WireHeader, WireType};

/// Where the link goes: zenoh's own terms (rmw_zenoh and the MRS UAV system use
/// the same), e.g. `listen = ["tcp/0.0.0.0:7447"]` on the UAV and `connect =
/// ["tcp/uav1:7447"]` on the ground station, or both connecting to a router.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct LinkParams {
    /// `peer`, `client` (through a router only) or `router`.
    pub mode: String,
    pub listen: Vec<String>,
    /// Endpoints to connect to; a lost connection is retried for as long as the
    /// session lives.
    pub connect: Vec<String>,
    /// Find peers by UDP multicast on the local network (off: only the endpoints
    /// above, so two pipelines on one machine never meet by accident).
    pub multicast_scouting: bool,
    /// Longest wait between two attempts to (re)connect, ms.
    pub retry_max_ms: u64,
}

impl Default for LinkParams {
    fn default() -> Self {
        Self {
            mode: "peer".into(),
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            retry_max_ms: 1000,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("mode `{0}` is not one of peer, client, router")]
    Mode(String),
    #[error("{key}: `{endpoint}` is not a zenoh endpoint (e.g. tcp/192.168.1.10:7447): {reason}")]
    Endpoint {
        key: &'static str,
        endpoint: String,
        reason: String,
    },
    #[error("retry_max_ms must be at least 100")]
    Retry,
    #[error("zenoh session: {0}")]
    Open(String),
}

impl LinkParams {
    /// The zenoh configuration; every endpoint is checked here, so a typo is
    /// refused before anything starts.
    pub fn config(&self) -> Result<Config, LinkError> {
        if !["peer", "client", "router"].contains(&self.mode.as_str()) {
            return Err(LinkError::Mode(self.mode.clone()));
        }
        if self.retry_max_ms < 100 {
            return Err(LinkError::Retry);
        }
        let mut config = Config::default();
        let set = |config: &mut Config, key: &str, value: String| {
            config
                .insert_json5(key, &value)
                .map_err(|e| LinkError::Open(format!("{key} = {value}: {e}")))
        };
        set(&mut config, "mode", json(&self.mode))?;
        for (key, list) in [("listen", &self.listen), ("connect", &self.connect)] {
            for endpoint in list {
                check_endpoint(endpoint).map_err(|reason| LinkError::Endpoint {
                    key,
                    endpoint: endpoint.clone(),
                    reason,
                })?;
            }
            set(&mut config, &format!("{key}/endpoints"), json(list))?;
        }
        set(
            &mut config,
            "scouting/multicast/enabled",
            json(&self.multicast_scouting),
        )?;
        // Retry quickly after a link loss: the field's links come and go.
        set(
            &mut config,
            "connect/retry",
            format!(
                "{{ period_init_ms: 100, period_max_ms: {}, period_increase_factor: 2 }}",
                self.retry_max_ms
            ),
        )?;
        // A listening port that is taken is an error at start, not a retry loop.
        set(&mut config, "listen/exit_on_failure", "true".into())?;
        Ok(config)
    }

    pub fn open(&self) -> Result<Session, LinkError> {
        let config = self.config()?;
        zenoh::open(config)
            .wait()
            .map_err(|e| LinkError::Open(e.to_string()))
    }
}

/// zenoh parses an endpoint's syntax only; the address is looked at when the link
/// opens, too late for launch.toml's line. This build has the TCP transport.
fn check_endpoint(endpoint: &str) -> Result<(), String> {
    let parsed = endpoint
        .parse::<zenoh::config::EndPoint>()
        .map_err(|e| e.to_string())?;
    let protocol = parsed.protocol();
    if protocol.as_str() != "tcp" {
        return Err(format!(
            "protocol `{}`: this build speaks tcp only",
            protocol.as_str()
        ));
    }
    let address = parsed.address();
    let port = address
        .as_str()
        .rsplit_once(':')
        .filter(|(host, _)| !host.is_empty())
        .and_then(|(_, port)| port.parse::<u16>().ok());
    match port {
        Some(_) => Ok(()),
        None => Err(format!("`{}` is not HOST:PORT", address.as_str())),
    }
}

fn json(v: &impl serde::Serialize) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

/// A sample as the wire format sees it.
#[derive(Debug, Clone)]
pub struct Received {
    pub key: String,
    /// From the encoding's schema; None for what is not pylonloc's.
    pub kind: Option<WireType>,
    /// None without a valid version-1 attachment (the reason is in `wire_error`).
    pub wire: Option<WireHeader>,
    pub wire_error: Option<String>,
    pub payload: Vec<u8>,
}

impl Received {
    pub fn of(sample: &Sample) -> Self {
        let encoding = sample.encoding().to_string();
        let kind = encoding
            .split_once(';')
            .and_then(|(_, schema)| WireType::from_schema(schema));
        let (wire, wire_error) = match sample.attachment() {
            Some(a) => match WireHeader::decode(&a.to_bytes()) {
                Ok(h) => (Some(h), None),
                Err(e) => (None, Some(e.to_string())),
            },
            None => (None, Some("no attachment".into())),
        };
        Self {
            key: sample.key_expr().as_str().to_owned(),
            kind,
            wire,
            wire_error,
            payload: sample.payload().to_bytes().into_owned(),
        }
    }
}

/// Asks every queryable on `key` once and returns the first reply's payload.
pub fn get_one(session: &Session, key: &str, timeout: Duration) -> Result<Vec<u8>, String> {
    let replies = session
        .get(key)
        .timeout(timeout)
        .wait()
        .map_err(|e| format!("query {key}: {e}"))?;
    let mut errors = Vec::new();
    while let Ok(reply) = replies.recv() {
        match reply.result() {
            Ok(sample) => return Ok(sample.payload().to_bytes().into_owned()),
            Err(e) => errors.push(e.payload().try_to_string().unwrap_or_default().into_owned()),
        }
    }
    Err(if errors.is_empty() {
        format!("no answer on {key} within {} s", timeout.as_secs_f64())
    } else {
        format!("{key}: {}", errors.join("; "))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn endpoints_are_checked_to_the_port_and_the_retry_has_a_floor() {
        assert!(check_endpoint("tcp/127.0.0.1:7447").is_ok());
        assert!(check_endpoint("tcp/[::]:7447").is_ok());
        assert!(check_endpoint("tcp/uav1.local:7447").is_ok());
        for (bad, why) in [
            ("tcp/127.0.0.1", "not HOST:PORT"),
            ("tcp/:7447", "not HOST:PORT"),
            ("tcp/host:port", "not HOST:PORT"),
            ("udp/127.0.0.1:7447", "tcp only"),
            ("127.0.0.1:7447", ""),
        ] {
            let e = check_endpoint(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
        let mut p = LinkParams {
            connect: vec!["tcp/10.0.0.1".into()],
            ..Default::default()
        };
        let e = p.config().unwrap_err().to_string();
        assert!(e.starts_with("connect: `tcp/10.0.0.1`"), "{e}");
        p.connect.clear();
        p.retry_max_ms = 10;
        assert!(matches!(p.config(), Err(LinkError::Retry)));
        p.retry_max_ms = 1000;
        p.mode = "server".into();
        assert!(matches!(p.config(), Err(LinkError::Mode(_))));
        p.mode = "client".into();
        assert!(p.config().is_ok());
    }
}
