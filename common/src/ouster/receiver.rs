//! A driver's read loop: the datagrams waiting at the source go into the frame
//! assembler, and every frame they finish goes to the caller. A packet that does not
//! match the metadata costs that packet (counted in the assembler's statistics),
//! never the stream.

use std::os::fd::RawFd;
use std::path::PathBuf;

use super::{AssemblyStats, Field, Frame, FrameAssembler, PacketSource, Received, SensorInfo};

/// At most this many datagrams a read, so the stage serves statistics and shutdown
/// between bursts.
const BURST: usize = 1024;

/// Enough for any lidar packet (a 2048-column legacy packet is 12,608 bytes).
const DATAGRAM_BYTES: usize = 65_536;

/// What a read left behind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stream {
    /// More may come.
    Open,
    /// The recording is over; the frame it was in has been handed over too.
    Ended,
}

pub struct Receiver {
    source: PacketSource,
    assembler: FrameAssembler,
    buf: Vec<u8>,
    /// The metadata file, named when packets do not match it.
    metadata: PathBuf,
    warned_bad_packet: bool,
}

impl Receiver {
    /// Frames of the sensor `info` (read from `metadata`) from `source`, with the
    /// range and `fields` decoded.
    pub fn new(
        source: PacketSource,
        info: &SensorInfo,
        metadata: PathBuf,
        fields: &[Field],
    ) -> Self {
        Self {
            source,
            assembler: FrameAssembler::with_fields(info, fields),
            buf: vec![0; DATAGRAM_BYTES],
            metadata,
            warned_bad_packet: false,
        }
    }

    /// Decodes `fields` from the next frame on.
    pub fn set_fields(&mut self, fields: &[Field]) {
        self.assembler.set_fields(fields);
    }

    /// What the stage's event loop waits on.
    pub fn fd(&self) -> RawFd {
        self.source.fd()
    }

    pub fn stats(&self) -> &AssemblyStats {
        &self.assembler.stats
    }

    /// Reads what is waiting, handing each finished frame to `frame`.
    pub fn read(&mut self, frame: &mut dyn FnMut(&Frame)) -> std::io::Result<Stream> {
        for _ in 0..BURST {
            match self.source.recv(&mut self.buf)? {
                Received::Packet(len) => {
                    if let Err(e) = self.assembler.push(&self.buf[..len], frame) {
                        if !std::mem::replace(&mut self.warned_bad_packet, true) {
                            tracing::warn!(
                                "ouster: dropping packets that do not match the metadata ({}): {e}; counted from now on",
                                self.metadata.display()
                            );
                        }
                    }
                }
                Received::Nothing => break,
                Received::End => {
                    self.assembler.flush(frame);
                    return Ok(Stream::Ended);
                }
            }
        }
        Ok(Stream::Open)
    }
}

#[cfg(test)]
mod tests {
    use std::net::UdpSocket;

    use super::super::frame::tests::{info, packets, writer};
    use super::*;

    #[test]
    fn frames_come_out_whole_and_a_foreign_packet_costs_only_itself() {
        let info = info();
        let source = PacketSource::udp("127.0.0.1:0".parse().unwrap(), 1 << 20).unwrap();
        let PacketSource::Udp(socket) = &source else {
            unreachable!()
        };
        let to = socket.local_addr().unwrap();
        let mut receiver = Receiver::new(source, &info, "os.json".into(), &[Field::Reflectivity]);
        let sender = UdpSocket::bind("127.0.0.1:0").unwrap();
        let writer = writer(7);
        // Frame 1 with a stranger between its packets, then frame 2's first packet,
        // which finishes frame 1.
        let frame1 = packets(&writer, 1);
        for (i, p) in frame1.iter().enumerate() {
            sender.send_to(p, to).unwrap();
            if i == 3 {
                sender.send_to(b"not a lidar packet", to).unwrap();
            }
        }
        sender.send_to(&packets(&writer, 2)[0], to).unwrap();
        let mut ids = Vec::new();
        for _ in 0..400 {
            assert_eq!(
                receiver
                    .read(&mut |f| ids.push((f.frame_id, f.is_complete())))
                    .unwrap(),
                Stream::Open,
                "a network stream never ends"
            );
            if receiver.stats().packets + receiver.stats().bad_packets == frame1.len() as u64 + 2 {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        assert_eq!(ids, [(1, true)]);
        assert_eq!(receiver.stats().bad_packets, 1);
    }
}
