//! What a person watching the flight sees: the viz stage's content as plain
//! functions. `scene` turns pylonloc's messages into Foxglove's schemas (feature
//! `viz`, the Foxglove SDK); `view` is the built-in page's one JSON message;
//! `status` turns the launcher's status reports into log lines.

#[cfg(feature = "viz")]
pub mod scene;
#[cfg(feature = "viz")]
pub mod server;
pub mod status;
pub mod view;
