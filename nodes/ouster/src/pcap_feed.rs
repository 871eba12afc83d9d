//! A pcap's lidar datagrams fed to the stage at their recorded timing, through a
//! datagram socket pair: the stage reads a recording exactly as it reads the sensor.

use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::time::Instant;

use pylonloc_common::io::pcap::{wait_until_due, UdpPcap};
use pylonloc_common::io::FileError;

/// Starts the feeder; returns the stage's (non-blocking) end. An empty datagram
/// marks the end of the recording.
pub fn start(path: &Path, port: u16, rate: f64) -> Result<UnixDatagram, FileError> {
    let mut pcap = UdpPcap::open(path)?;
    let (reader, writer) = UnixDatagram::pair().map_err(|e| FileError::new(path, e))?;
    reader
        .set_nonblocking(true)
        .map_err(|e| FileError::new(path, e))?;
    std::thread::Builder::new()
        .name("pcap-feed".into())
        .spawn(move || {
            let start = Instant::now();
            let mut first = None;
            let mut sent = 0u64;
            while let Some(datagram) = pcap.next_datagram() {
                let datagram = match datagram {
                    Ok(d) => d,
                    Err(e) => {
                        tracing::error!("{e}; the recording ends here");
                        break;
                    }
                };
                if datagram.dst.port() != port || datagram.payload.is_empty() {
                    continue;
                }
                let first_ns = *first.get_or_insert(datagram.time_ns);
                wait_until_due(start, first_ns, datagram.time_ns, rate);
                // Blocking: a slow stage holds the recording back instead of losing it.
                if writer.send(&datagram.payload).is_err() {
                    return;
                }
                sent += 1;
            }
            tracing::info!("pcap: {sent} lidar datagrams fed, {:?}", pcap.stats);
            let _ = writer.send(&[]);
        })
        .map_err(|e| FileError::new(path, e))?;
    Ok(reader)
}
