//! Any bytes as MAVLink from the flight controller: frames as the fcu stage reads
//! a datagram, and (past the checksum, which random bytes rarely pass) payloads of
//! the messages it uses, each into the telemetry conversion.
#![no_main]

use libfuzzer_sys::fuzz_target;
use mavlink::{MavlinkVersion, Message};
use pylonloc_common::fcu::{FcuLink, FcuParams, MavMessage};

/// GPS_RAW_INT, ATTITUDE, LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ODOMETRY.
const IDS: [u32; 5] = [24, 30, 32, 33, 331];

fuzz_target!(|data: &[u8]| {
    let mut link = FcuLink::new(FcuParams::default());
    let mut reader = mavlink::MavlinkReader::new(data);
    while let Ok((_, msg)) = reader.read_any_message::<MavMessage>() {
        let _ = link.ingest(&msg);
    }
    let mut link = FcuLink::new(FcuParams {
        origin: Some([50.38, 13.34, 341.0]),
        ..FcuParams::default()
    });
    for chunk in data.chunks(64) {
        let Some((&id, payload)) = chunk.split_first() else {
            continue;
        };
        let id = IDS[usize::from(id) % IDS.len()];
        if let Ok(msg) = MavMessage::parse(MavlinkVersion::V2, id, payload) {
            if let Some(t) = link.ingest(&msg) {
                let _ = t;
            }
        }
    }
});
