//! UDP datagrams from a classic pcap capture (tcpdump, Wireshark, ouster-sdk's
//! recordings): Ethernet, Linux cooked or raw IP links, IPv4/IPv6, fragmented
//! datagrams reassembled (a sensor's 8 KiB+ lidar packets are fragmented on a
//! 1500-byte MTU). Streams the file; a damaged record ends the stream with an error
//! naming the record and its byte offset, after every intact one before it.

use std::fs::File;
use std::io::BufReader;
use std::net::{IpAddr, SocketAddr};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use etherparse::defrag::IpDefragPool;
use etherparse::{NetSlice, SlicedPacket, TransportSlice, UdpHeader};
use pcap_file::pcap::PcapReader;
use pcap_file::DataLink;

use crate::io::FileError;

/// One UDP datagram as captured.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Datagram {
    /// Capture time, ns since the Unix epoch.
    pub time_ns: u64,
    pub src: SocketAddr,
    pub dst: SocketAddr,
    pub payload: Vec<u8>,
}

/// What was skipped while reading.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct PcapStats {
    pub records: u64,
    pub datagrams: u64,
    /// Records that are not UDP (ARP, TCP, ...).
    pub not_udp: u64,
    /// IP fragments taken into a reassembled datagram.
    pub fragments: u64,
    /// Records whose headers do not parse.
    pub malformed: u64,
}

pub struct UdpPcap {
    path: PathBuf,
    reader: PcapReader<BufReader<File>>,
    datalink: DataLink,
    defrag: IpDefragPool,
    /// Byte offset of the next record.
    offset: u64,
    done: bool,
    pub stats: PcapStats,
}

const PCAPNG_MAGIC: [u8; 4] = [0x0a, 0x0d, 0x0d, 0x0a];

impl UdpPcap {
    pub fn open(path: &Path) -> Result<Self, FileError> {
        let mut file = File::open(path).map_err(|e| FileError::new(path, e))?;
        let mut magic = [0u8; 4];
        use std::io::{Read, Seek};
        if file.read_exact(&mut magic).is_ok() && magic == PCAPNG_MAGIC {
            return Err(FileError::new(
                path,
                "pcapng is not supported; convert it with `editcap -F pcap IN OUT`",
            ));
        }
        file.rewind().map_err(|e| FileError::new(path, e))?;
        let reader = PcapReader::new(BufReader::new(file))
            .map_err(|e| FileError::new(path, format!("not a pcap file: {e}")))?;
        let datalink = reader.header().datalink;
        match datalink {
            DataLink::ETHERNET
            | DataLink::LINUX_SLL
            | DataLink::RAW
            | DataLink::IPV4
            | DataLink::IPV6 => {}
            other => {
                return Err(FileError::new(
                    path,
                    format!(
                        "link type {other:?} is not supported (Ethernet, Linux cooked or raw IP)"
                    ),
                ))
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            reader,
            datalink,
            defrag: IpDefragPool::new(),
            offset: 24,
            done: false,
            stats: PcapStats::default(),
        })
    }

    /// The next UDP datagram; `None` at the end, `Some(Err)` once for a damaged record.
    pub fn next_datagram(&mut self) -> Option<Result<Datagram, FileError>> {
        while !self.done {
            let record = self.stats.records + 1;
            let packet = match self.reader.next_packet()? {
                Ok(p) => p,
                Err(e) => {
                    self.done = true;
                    return Some(Err(FileError::new(
                        &self.path,
                        format!("record {record} at byte {}: {e}", self.offset),
                    )));
                }
            };
            self.stats.records += 1;
            self.offset += 16 + packet.data.len() as u64;
            let time_ns = packet.timestamp.as_nanos() as u64;
            let sliced = match self.datalink {
                DataLink::ETHERNET => SlicedPacket::from_ethernet(&packet.data),
                DataLink::LINUX_SLL => SlicedPacket::from_linux_sll(&packet.data),
                _ => SlicedPacket::from_ip(&packet.data),
            };
            let Ok(sliced) = sliced else {
                self.stats.malformed += 1;
                continue;
            };
            let (src_ip, dst_ip): (IpAddr, IpAddr) = match &sliced.net {
                Some(NetSlice::Ipv4(ip)) => (
                    ip.header().source_addr().into(),
                    ip.header().destination_addr().into(),
                ),
                Some(NetSlice::Ipv6(ip)) => (
                    ip.header().source_addr().into(),
                    ip.header().destination_addr().into(),
                ),
                _ => {
                    self.stats.not_udp += 1;
                    continue;
                }
            };
            if let Some(TransportSlice::Udp(udp)) = &sliced.transport {
                self.stats.datagrams += 1;
                return Some(Ok(Datagram {
                    time_ns,
                    src: SocketAddr::new(src_ip, udp.source_port()),
                    dst: SocketAddr::new(dst_ip, udp.destination_port()),
                    payload: udp.payload().to_vec(),
                }));
            }
            match self.defrag.process_sliced_packet(&sliced, (), ()) {
                Ok(None) if is_fragment(&sliced) => self.stats.fragments += 1,
                Ok(None) => self.stats.not_udp += 1,
                Ok(Some(whole)) => {
                    self.stats.fragments += 1;
                    if whole.ip_number != etherparse::IpNumber::UDP {
                        self.stats.not_udp += 1;
                        continue;
                    }
                    let Ok((udp, payload)) = UdpHeader::from_slice(&whole.payload) else {
                        self.stats.malformed += 1;
                        continue;
                    };
                    self.stats.datagrams += 1;
                    return Some(Ok(Datagram {
                        time_ns,
                        src: SocketAddr::new(src_ip, udp.source_port),
                        dst: SocketAddr::new(dst_ip, udp.destination_port),
                        payload: payload.to_vec(),
                    }));
                }
                Err(_) => self.stats.malformed += 1,
            }
        }
        None
    }
}

fn is_fragment(sliced: &SlicedPacket) -> bool {
    match &sliced.net {
        Some(NetSlice::Ipv4(ip)) => ip.is_payload_fragmented(),
        Some(NetSlice::Ipv6(ip)) => ip.is_payload_fragmented(),
        _ => false,
    }
}

/// Paces a recording: sleeps until a datagram captured at `time_ns` is due when the
/// first one (`first_ns`) was sent at `start`, `rate` times faster than recorded.
pub fn wait_until_due(start: Instant, first_ns: u64, time_ns: u64, rate: f64) {
    let due = Duration::from_secs_f64(time_ns.saturating_sub(first_ns) as f64 * 1e-9 / rate);
    if let Some(wait) = due.checked_sub(start.elapsed()) {
        std::thread::sleep(wait);
    }
}
