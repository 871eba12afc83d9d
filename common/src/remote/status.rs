//! The launcher's status report over the link: put at a rate and given to every
//! query (`pylonloc status --remote`).

use std::time::Duration;

use zenoh::bytes::Encoding;
use zenoh::{Session, Wait};

use super::wire::WireType;
use crate::control::{self, Request};
use crate::domain::{Domain, DEFAULT_DOMAIN};

/// The launcher's status report (as `pylonloc status --json` prints it), put on
/// `key` at `hz` and given to every query on it.
pub fn serve_status(session: &Session, key: &str, hz: f64) -> Result<(), String> {
    let domain = Domain::from_env_or(DEFAULT_DOMAIN).map_err(|e| e.to_string())?;
    let report = move |domain: &Domain| -> Result<Vec<u8>, String> {
        match control::request(domain.name(), &Request::Status)? {
            control::Response::Status(r) => serde_json::to_vec(&r).map_err(|e| e.to_string()),
            control::Response::Error(e) => Err(e),
            other => Err(format!("unexpected reply {other:?}")),
        }
    };
    let encoding = Encoding::APPLICATION_JSON.with_schema(WireType::Status.schema());
    let queried = domain.clone();
    let reply_encoding = encoding.clone();
    session
        .declare_queryable(key)
        .callback(move |query| {
            let _ = match report(&queried) {
                Ok(json) => query
                    .reply(query.key_expr().clone(), json)
                    .encoding(reply_encoding.clone())
                    .wait(),
                Err(e) => query.reply_err(e).wait(),
            };
        })
        .background()
        .wait()
        .map_err(|e| format!("queryable {key}: {e}"))?;
    if hz > 0.0 {
        let publisher = session
            .declare_publisher(key.to_owned())
            .congestion_control(zenoh::qos::CongestionControl::Drop)
            .priority(zenoh::qos::Priority::Background)
            .wait()
            .map_err(|e| format!("publisher {key}: {e}"))?;
        let period = Duration::from_secs_f64(1.0 / hz);
        std::thread::Builder::new()
            .name("bridge-status".into())
            .spawn(move || loop {
                std::thread::sleep(period);
                if let Ok(json) = report(&domain) {
                    let _ = publisher.put(json).encoding(encoding.clone()).wait();
                }
            })
            .map_err(|e| e.to_string())?;
    }
    Ok(())
}
