//! Any text as the sensor's metadata JSON: a validated description or an error.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pylonloc_common::ouster::SensorInfo;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(info) = SensorInfo::from_json(text, "fuzz.json") {
        // What a validated description promises the decoder.
        let _ = info.columns_in_window();
        let _ = info.frame_period_ns();
        let _ = pylonloc_common::ouster::FrameAssembler::new(&info);
    }
});
