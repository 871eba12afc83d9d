//! Any bytes as a sample from the zenoh link: the attachment, and the payload as
//! every wire type (what `pylonloc echo --remote` decodes) and as the estimate the
//! bridge publishes from what it receives.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pylonloc_common::remote::wire::{estimate_of, to_json, WireHeader, WireType};

fuzz_target!(|data: &[u8]| {
    let _ = WireHeader::decode(data);
    if data.len() >= 40 {
        let _ = WireHeader::decode(&data[..40]);
    }
    for kind in WireType::ALL {
        let _ = to_json(kind, data);
    }
    let _ = estimate_of(data, false);
});
