//! Any text as a launch.toml, and any `--set` override on it: a validated
//! pipeline or an error naming the file (and line, column and key where it has
//! them); never a panic.
#![no_main]

#[allow(dead_code)]
#[path = "../../src/launch_file.rs"]
mod launch_file;
// launch_file.rs names placements by `crate::sched`.
#[allow(dead_code)]
#[path = "../../src/sched.rs"]
mod sched;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    // The text up to the first NUL is the file, the rest an override.
    let (file, set) = text.split_once('\0').unwrap_or((text, ""));
    let path = std::path::Path::new("fuzz/launch.toml");
    match launch_file::LaunchFile::parse(file, path) {
        Ok(mut launch) => {
            if let Err(e) = launch.apply_override(set) {
                let _ = e.to_string();
            }
        }
        Err(e) => assert!(e.to_string().contains("launch.toml"), "{e}"),
    }
});
