//! Any bytes as a pcap file: every intact UDP datagram, then at most one error
//! naming the file; never a panic or an allocation the file size does not justify.
#![no_main]

mod file;

use libfuzzer_sys::fuzz_target;
use pylonloc_common::io::log::pcap::UdpPcap;

fuzz_target!(|data: &[u8]| {
    let input = file::write(data, "pcap");
    let Ok(mut pcap) = UdpPcap::open(&input.path) else {
        return;
    };
    let mut bytes = 0;
    while let Some(next) = pcap.next_datagram() {
        match next {
            Ok(d) => bytes += d.payload.len(),
            Err(e) => {
                assert!(e.to_string().contains("input.pcap"), "{e}");
                break;
            }
        }
    }
    // Reassembly may not invent data: what comes out was in the file.
    assert!(
        bytes <= data.len(),
        "{bytes} payload bytes from {} file bytes",
        data.len()
    );
});
