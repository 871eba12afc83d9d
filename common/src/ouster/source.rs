//! Where an Ouster stage's lidar packets come from: the sensor's UDP stream, or a
//! pcap recording fed at its recorded timing through a datagram socket pair, so that
//! the stage reads a recording exactly as it reads the sensor.

use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::time::Instant;

use super::SensorInfo;
use crate::invalid::Invalid;
use crate::io::log::pcap::{wait_until_due, UdpPcap};
use crate::io::FileError;

/// The port an Ouster sends lidar packets to unless configured otherwise.
const DEFAULT_LIDAR_PORT: u16 = 7502;

/// Where the packets come from, as a stage's parameters say it.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SourceParams {
    /// Where to receive lidar packets; port 0 takes the metadata's `udp_port_lidar`.
    pub bind: String,
    /// Read this pcap instead of the network, paced as recorded.
    pub pcap: String,
    /// Replay speed of a pcap (2 = twice as fast as recorded).
    pub rate: f64,
    /// The lidar packets' destination port in the pcap; 0 takes the metadata's.
    pub pcap_port: u16,
    /// Kernel receive buffer: a 2048x10 sensor sends 12.7 MB/s.
    pub recv_buffer_bytes: usize,
}

impl Default for SourceParams {
    fn default() -> Self {
        Self {
            bind: "0.0.0.0:0".into(),
            pcap: String::new(),
            rate: 1.0,
            pcap_port: 0,
            recv_buffer_bytes: 8 << 20,
        }
    }
}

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
    /// The source `p` names for the sensor `info` describes: its pcap when one is
    /// given, else the network.
    pub fn open(info: &SensorInfo, p: &SourceParams) -> Result<Self, Invalid> {
        let lidar_port = info.udp_port_lidar.unwrap_or(DEFAULT_LIDAR_PORT);
        crate::invalid::finite("rate", p.rate)?;
        crate::invalid::positive("rate", p.rate)?;
        if !p.pcap.is_empty() {
            let port = if p.pcap_port == 0 {
                lidar_port
            } else {
                p.pcap_port
            };
            return Self::pcap(Path::new(&p.pcap), port, p.rate)
                .map_err(|e| Invalid::other("pcap", "", e));
        }
        let mut addr = crate::invalid::address("bind", &p.bind)?;
        if addr.port() == 0 {
            addr.set_port(lidar_port);
        }
        let source = Self::udp(addr, p.recv_buffer_bytes)
            .map_err(|e| Invalid::other("bind", addr, format!("cannot be bound: {e}")))?;
        tracing::info!(
            "{} {} ({}, {} {}x{}) on udp {addr}",
            info.prod_line,
            info.prod_sn,
            info.firmware,
            info.profile,
            info.columns_per_frame,
            info.pixels_per_column
        );
        Ok(source)
    }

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
