//! Our end of the MAVLink link: the transport opened from the stage's parameters,
//! our frames written with our ids, and the traffic counted both ways (frames the
//! link lost, input that is not MAVLink, estimates that could not go at once),
//! each kind of damage said once in the log and counted from then on.

use std::os::fd::RawFd;

use super::frames::{Framer, SequenceGaps};
use super::link::Link;
use super::MavMessage;
use crate::invalid::{address, Invalid};

/// The transport and our ids, as the stage's parameters give them.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EndpointParams {
    /// Where the flight controller's (or router's) datagrams arrive.
    pub listen: String,
    /// Where estimates go; empty: back to whoever sent the last datagram.
    pub send_to: String,
    /// A serial device (e.g. /dev/ttyACM0, /dev/ttyTHS1) instead of UDP; `listen`
    /// and `send_to` are then unused.
    pub serial: String,
    /// Serial line rate (PX4's TELEM2 to a companion computer: 921600).
    pub baud: u32,
    pub system_id: u8,
    /// MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY.
    pub component_id: u8,
}

impl Default for EndpointParams {
    fn default() -> Self {
        Self {
            listen: "0.0.0.0:14540".into(),
            send_to: String::new(),
            serial: String::new(),
            baud: 921_600,
            system_id: 1,
            component_id: 197,
        }
    }
}

#[derive(Debug, Default)]
pub struct Traffic {
    pub messages: u64,
    /// UDP: datagrams without one CRC-valid message of the dialect; serial: bytes
    /// outside valid frames (garbage, CRC errors, unknown message ids).
    pub undecodable: u64,
    /// Frames missing from the senders' sequence numbers (CRC errors, bytes or
    /// datagrams lost on the way).
    pub lost: u64,
    pub sent: u64,
    /// Messages not sent: no peer yet, or the socket or serial buffer was full.
    pub not_sent: u64,
}

pub struct Endpoint {
    link: Link,
    framer: Framer,
    gaps: SequenceGaps,
    pub traffic: Traffic,
    warned_undecodable: bool,
    warned_lost: bool,
}

/// Datagrams (or serial frames) read at most a call, so the stage serves its other
/// work between bursts.
const BURST: usize = 256;

impl Endpoint {
    pub fn open(p: &EndpointParams) -> Result<Self, Invalid> {
        let link = if p.serial.is_empty() {
            let listen = address("listen", &p.listen)?;
            let send_to = match p.send_to.as_str() {
                "" => None,
                s => Some(address("send_to", s)?),
            };
            Link::udp(listen, send_to)
                .map_err(|e| Invalid::other("listen", listen, format!("cannot be bound: {e}")))?
        } else {
            Link::serial(&p.serial, p.baud).map_err(|e| {
                Invalid::other("serial", &p.serial, format!("cannot be opened: {e}"))
            })?
        };
        Ok(Self {
            link,
            framer: Framer::new(p.system_id, p.component_id),
            gaps: SequenceGaps::default(),
            traffic: Traffic::default(),
            warned_undecodable: false,
            warned_lost: false,
        })
    }

    /// `udp ADDRESS` or `serial PATH`.
    pub fn describe(&self) -> String {
        self.link.describe()
    }

    /// What the stage's event loop waits on.
    pub fn fd(&self) -> RawFd {
        self.link.fd()
    }

    /// Reads what is waiting and hands every valid message to `each`; stops at the
    /// first error `each` returns.
    pub fn receive<E: From<std::io::Error>>(
        &mut self,
        mut each: impl FnMut(&MavMessage) -> Result<(), E>,
    ) -> Result<(), E> {
        let (gaps, traffic) = (&mut self.gaps, &mut self.traffic);
        let lost_before = traffic.lost;
        let got = self.link.receive(BURST, |header, msg| {
            traffic.lost += gaps.missing_before(header);
            each(msg)
        })?;
        traffic.messages += got.messages as u64;
        traffic.undecodable += got.undecodable;
        if got.undecodable > 0 && !std::mem::replace(&mut self.warned_undecodable, true) {
            tracing::warn!(
                "fcu: input on {} holds no valid MAVLink message (CRC error, unknown id or not MAVLink); counted from now on",
                self.link.describe()
            );
        }
        if traffic.lost > lost_before && !std::mem::replace(&mut self.warned_lost, true) {
            tracing::warn!(
                "fcu: MAVLink frames lost on {} (gaps in the sender's sequence numbers: CRC errors, bytes or datagrams lost); counted from now on",
                self.link.describe()
            );
        }
        Ok(())
    }

    /// Sends `msg` as our next frame, or counts it as not sent: a slow or gone link
    /// must not hold the pipeline.
    pub fn send(&mut self, msg: &MavMessage) -> Result<(), mavlink::error::MessageWriteError> {
        let frame = self.framer.frame(msg)?;
        if self.link.send(frame) {
            self.traffic.sent += 1;
        } else {
            self.traffic.not_sent += 1;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use std::net::{SocketAddr, UdpSocket};
    use std::time::Duration;

    use mavlink::dialects::common::HEARTBEAT_DATA;

    use super::*;

    #[test]
    fn garbage_and_gaps_are_counted_and_answers_go_to_the_sender() {
        let mut endpoint = Endpoint::open(&EndpointParams {
            listen: "127.0.0.1:0".into(),
            ..Default::default()
        })
        .unwrap();
        let to: SocketAddr = endpoint.describe()["udp ".len()..].parse().unwrap();
        // Nobody has written yet: nobody to answer.
        let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA::default());
        endpoint.send(&heartbeat).unwrap();
        assert_eq!(endpoint.traffic.not_sent, 1);

        let fc = UdpSocket::bind("127.0.0.1:0").unwrap();
        fc.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let mut fc_framer = Framer::new(1, 1);
        let frame0 = fc_framer.frame(&heartbeat).unwrap().to_vec();
        let _skipped = fc_framer.frame(&heartbeat).unwrap().to_vec();
        let frame2 = fc_framer.frame(&heartbeat).unwrap().to_vec();
        for datagram in [&frame0[..], b"not mavlink", &frame2[..]] {
            fc.send_to(datagram, to).unwrap();
        }
        let mut heard = 0;
        for _ in 0..400 {
            endpoint
                .receive(|_| {
                    heard += 1;
                    Ok::<_, std::io::Error>(())
                })
                .unwrap();
            if endpoint.traffic.messages + endpoint.traffic.undecodable == 3 {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(heard, 2);
        let t = &endpoint.traffic;
        assert_eq!((t.messages, t.undecodable, t.lost), (2, 1, 1));
        // The flight controller wrote: the answer goes back to it.
        endpoint.send(&heartbeat).unwrap();
        assert_eq!(endpoint.traffic.sent, 1);
        let mut buf = [0u8; 512];
        let (len, _) = fc.recv_from(&mut buf).unwrap();
        assert!(len > 0);
    }
}
