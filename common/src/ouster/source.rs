//! Where an Ouster stage's lidar packets come from: the sensor's UDP stream, or a
//! pcap recording fed at its recorded timing through a datagram socket pair, so that
//! the stage reads a recording exactly as it reads the sensor.

use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::time::Instant;

use crate::io::log::pcap::{wait_until_due, UdpPcap};
use crate::io::FileError;

/// What one read gave.
#[derive(Debug, PartialEq, Eq)]
pub enum Received {
    /// A datagram of this many bytes is in the buffer.
    Packet(usize),
    /// Nothing waiting now.
    Nothing,
    /// The recording is over (a sensor's stream never ends).
    End,
}

pub enum PacketSource {
    Udp(UdpSocket),
    /// The pcap feeder thread's datagrams; an empty one marks the end.
    Pcap(UnixDatagram),
}

impl PacketSource {
    /// A non-blocking socket bound to `addr` with a kernel receive buffer of
    /// `recv_buffer_bytes` (a 2048x10 sensor sends 12.7 MB/s).
    pub fn udp(addr: SocketAddr, recv_buffer_bytes: usize) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(addr)?;
        socket.set_nonblocking(true)?;
        set_recv_buffer(socket.as_raw_fd(), recv_buffer_bytes);
        Ok(Self::Udp(socket))
    }

    /// The datagrams to UDP `port` in the pcap at `path`, fed at their recorded
    /// timing sped up by `rate`.
    pub fn pcap(path: &Path, port: u16, rate: f64) -> Result<Self, FileError> {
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
        Ok(Self::Pcap(reader))
    }

    /// What the stage's event loop waits on.
    pub fn fd(&self) -> RawFd {
        match self {
            Self::Udp(s) => s.as_raw_fd(),
            Self::Pcap(s) => s.as_raw_fd(),
        }
    }

    /// The next datagram into `buf`, without waiting.
    pub fn recv(&self, buf: &mut [u8]) -> std::io::Result<Received> {
        let received = match self {
            Self::Udp(s) => s.recv(buf),
            Self::Pcap(s) => s.recv(buf),
        };
        match received {
            Ok(0) if matches!(self, Self::Pcap(_)) => Ok(Received::End),
            Ok(len) => Ok(Received::Packet(len)),
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => Ok(Received::Nothing),
            Err(e) => Err(e),
        }
    }
}

fn set_recv_buffer(fd: RawFd, bytes: usize) {
    let value = bytes.min(i32::MAX as usize) as libc::c_int;
    // SAFETY: fd is an open socket; value outlives the call.
    let rc = unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_RCVBUF,
            (&value as *const libc::c_int).cast(),
            core::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if rc != 0 {
        tracing::warn!("SO_RCVBUF {bytes}: {}", std::io::Error::last_os_error());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The next read that finds something (loopback queues a datagram at once, but
    /// a loaded machine may take a moment).
    fn next_received(source: &PacketSource, buf: &mut [u8]) -> Received {
        for _ in 0..400 {
            match source.recv(buf).unwrap() {
                Received::Nothing => std::thread::sleep(std::time::Duration::from_millis(5)),
                got => return got,
            }
        }
        Received::Nothing
    }

    #[test]
    fn a_udp_source_hands_over_each_datagram_and_says_when_none_waits() {
        let source = PacketSource::udp("127.0.0.1:0".parse().unwrap(), 1 << 20).unwrap();
        let PacketSource::Udp(socket) = &source else {
            unreachable!()
        };
        let to = socket.local_addr().unwrap();
        let mut buf = [0u8; 64];
        assert_eq!(source.recv(&mut buf).unwrap(), Received::Nothing);
        let sender = UdpSocket::bind("127.0.0.1:0").unwrap();
        sender.send_to(b"lidar", to).unwrap();
        assert_eq!(next_received(&source, &mut buf), Received::Packet(5));
        assert_eq!(&buf[..5], b"lidar");
        // An empty datagram from the network is a packet, not the end of a stream.
        sender.send_to(&[], to).unwrap();
        assert_eq!(next_received(&source, &mut buf), Received::Packet(0));
    }
}
