//! Any text as a scenario file: parsed and validated, or an error naming the file.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pylonloc_common::sim::scenario::Scenario;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Err(e) = Scenario::parse(text, "fuzz.toml") {
        assert!(e.to_string().contains("fuzz.toml"), "{e}");
    }
});
