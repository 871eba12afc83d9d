//! Any bytes as a .xyz file: an error naming the file, or points; never a panic.
#![no_main]

mod file;

use libfuzzer_sys::fuzz_target;
use pylonloc_common::io::cloud;

fuzz_target!(|data: &[u8]| {
    let input = file::write(data, "xyz");
    if let Err(e) = cloud::read(&input.path) {
        assert!(e.to_string().contains("input.xyz"), "{e}");
    }
});
