//! The byte transport to the flight controller: UDP datagrams (PX4's and
//! ArduPilot's SITL, a MAVLink router) or a serial port (a TELEM port, or USB).
//!
//! A serial line is a byte stream that can vanish (a USB cable, a flight
//! controller rebooting): a thread of its own reads it with the mavlink crate's
//! framing, reopens it whenever it is lost, and hands every complete frame to the
//! stage through a [`Handoff`]. So the stage waits on one descriptor that never
//! goes stale, and decodes serial frames exactly as UDP datagrams.
//! Nothing here blocks the stage: reads stop when nothing is waiting, and a
//! message that cannot be written at once is dropped.

use std::io::{ErrorKind, Write};
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::{AsRawFd, RawFd};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::MavMessage;
use crate::runtime::{Handoff, HandoffSender};
use mavlink::error::MessageReadError;
use mavlink::{MAVLinkMessageRaw, MavHeader, MavlinkReader};
use serialport::{SerialPort, TTYPort};

/// What one read of the link gave.
#[derive(Debug, Default)]
pub struct Received {
    pub messages: usize,
    /// Datagrams without one valid message (garbage, CRC errors, unknown ids).
    pub undecodable: u64,
}

pub enum Link {
    Udp {
        socket: UdpSocket,
        /// Fixed by `send_to`, else whoever sent the last datagram.
        peer: Option<SocketAddr>,
        fixed_peer: bool,
        buf: Vec<u8>,
    },
    Serial {
        path: String,
        frames: Handoff,
        /// The open port, for writing; `None` while it is lost.
        writer: Arc<Mutex<Option<TTYPort>>>,
        buf: Vec<u8>,
    },
}

/// How long the reader thread waits for a byte before looking again, and between
/// attempts to reopen a lost port.
const SERIAL_POLL: Duration = Duration::from_millis(500);
const REOPEN: Duration = Duration::from_secs(1);
/// Frames waiting for the stage at most: over a second of a 921,600 baud link.
const FRAMES: usize = 4096;

impl Link {
    pub fn udp(listen: SocketAddr, send_to: Option<SocketAddr>) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(listen)?;
        socket.set_nonblocking(true)?;
        Ok(Link::Udp {
            socket,
            peer: send_to,
            fixed_peer: send_to.is_some(),
            buf: vec![0; 65_536],
        })
    }

    /// Opens `path` raw at `baud` (8N1, no flow control) now, so that a wrong path
    /// fails the stage's start, and starts its reader thread.
    pub fn serial(path: &str, baud: u32) -> Result<Self, String> {
        let port = open(path, baud).map_err(|e| e.to_string())?;
        // Full (the stage stalled) drops frames rather than stalling the line.
        let (frames, to_stage) = Handoff::new(FRAMES).map_err(|e| e.to_string())?;
        let writer = Arc::new(Mutex::new(None));
        let (p, w) = (path.to_string(), writer.clone());
        std::thread::Builder::new()
            .name("fcu-serial".into())
            .spawn(move || pump(&p, baud, port, &to_stage, &w))
            .map_err(|e| e.to_string())?;
        Ok(Link::Serial {
            path: path.into(),
            frames,
            writer,
            buf: vec![0; 512],
        })
    }

    pub fn describe(&self) -> String {
        match self {
            Link::Udp { socket, .. } => match socket.local_addr() {
                Ok(a) => format!("udp {a}"),
                Err(_) => "udp".into(),
            },
            Link::Serial { path, .. } => format!("serial {path}"),
        }
    }

    pub fn fd(&self) -> RawFd {
        match self {
            Link::Udp { socket, .. } => socket.as_raw_fd(),
            Link::Serial { frames, .. } => frames.fd(),
        }
    }

    /// Reads what is waiting (at most `budget` datagrams) and hands every valid
    /// message to `each`; stops at the first error `each` returns.
    pub fn receive<E: From<std::io::Error>>(
        &mut self,
        budget: usize,
        mut each: impl FnMut(&MavHeader, &MavMessage) -> Result<(), E>,
    ) -> Result<Received, E> {
        let mut got = Received::default();
        for _ in 0..budget {
            let (buf, read) = match self {
                Link::Udp {
                    socket,
                    peer,
                    fixed_peer,
                    buf,
                } => {
                    let read = socket.recv_from(buf).map(|(len, from)| {
                        if !*fixed_peer {
                            *peer = Some(from);
                        }
                        len
                    });
                    (buf, read)
                }
                Link::Serial { frames, buf, .. } => {
                    let read = match frames.pop() {
                        Some(frame) => {
                            let len = frame.len().min(buf.len());
                            buf[..len].copy_from_slice(&frame[..len]);
                            Ok(len)
                        }
                        None => Err(ErrorKind::WouldBlock.into()),
                    };
                    (buf, read)
                }
            };
            let len = match read {
                Ok(len) => len,
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) => return Err(e.into()),
            };
            let mut reader = MavlinkReader::new(&buf[..len]);
            let before = got.messages;
            while let Ok((header, msg)) = reader.read_any_message::<MavMessage>() {
                got.messages += 1;
                each(&header, &msg)?;
            }
            got.undecodable += u64::from(got.messages == before);
        }
        Ok(got)
    }

    /// Sends one encoded message; `false` when it could not go at once (no peer
    /// yet, a full socket, a full serial buffer, a lost port).
    pub fn send(&mut self, bytes: &[u8]) -> bool {
        match self {
            Link::Udp { socket, peer, .. } => {
                peer.is_some_and(|p| socket.send_to(bytes, p).is_ok())
            }
            Link::Serial { writer, .. } => match writer.try_lock().as_deref_mut() {
                Ok(Some(port)) => port.write(bytes).is_ok_and(|n| n == bytes.len()),
                _ => false,
            },
        }
    }
}

fn open(path: &str, baud: u32) -> Result<TTYPort, serialport::Error> {
    serialport::new(path, baud)
        .timeout(SERIAL_POLL)
        .open_native()
}

/// The reader thread: frames from the port to the stage, reopening the port
/// whenever it is lost.
fn pump(
    path: &str,
    baud: u32,
    first: TTYPort,
    to_stage: &HandoffSender,
    writer: &Mutex<Option<TTYPort>>,
) {
    let mut port = Some(first);
    let mut warned_open = false;
    loop {
        let p = match port.take().map_or_else(|| open(path, baud), Ok) {
            Ok(p) => p,
            Err(e) => {
                if !std::mem::replace(&mut warned_open, true) {
                    tracing::warn!(
                        "fcu: cannot reopen serial {path}: {e}; trying every {REOPEN:?}"
                    );
                }
                std::thread::sleep(REOPEN);
                continue;
            }
        };
        if warned_open {
            tracing::info!("fcu: serial {path} open again");
            warned_open = false;
        }
        // Writes must never wait: a zero timeout on the writing handle.
        *lock(writer) = p.try_clone_native().ok().map(|mut w| {
            let _ = w.set_timeout(Duration::ZERO);
            w
        });
        let mut reader = MavlinkReader::new(p);
        loop {
            match reader.read_any_raw_message::<MavMessage>() {
                Ok(raw) => {
                    let bytes = match &raw {
                        MAVLinkMessageRaw::V1(m) => m.raw_bytes(),
                        MAVLinkMessageRaw::V2(m) => m.raw_bytes(),
                    };
                    // Full (the stage stalled for a second): dropped; the sender's
                    // sequence numbers show it.
                    to_stage.push(bytes.to_vec());
                }
                Err(MessageReadError::Io(e)) if e.kind() == ErrorKind::TimedOut => {}
                Err(MessageReadError::Io(e)) => {
                    tracing::warn!("fcu: serial {path} lost: {e}; reopening");
                    break;
                }
                Err(MessageReadError::Parse(_)) => {}
            }
        }
        *lock(writer) = None;
        std::thread::sleep(REOPEN);
    }
}

fn lock(m: &Mutex<Option<TTYPort>>) -> std::sync::MutexGuard<'_, Option<TTYPort>> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}
