//! MAVLink framing state of a link: the sequence numbers of the frames we send, and
//! the gaps in the sequence numbers of the frames we receive (each sender counts its
//! own frames modulo 256, so a gap is a frame lost on the way).

use std::collections::HashMap;

use mavlink::{MavHeader, MavlinkVersion};

use super::MavMessage;

/// Writes our MAVLink 2 frames, each with the next sequence number.
#[derive(Debug)]
pub struct Framer {
    system_id: u8,
    component_id: u8,
    sequence: u8,
    buf: Vec<u8>,
}

impl Framer {
    pub fn new(system_id: u8, component_id: u8) -> Self {
        Self {
            system_id,
            component_id,
            sequence: 0,
            buf: Vec::with_capacity(512),
        }
    }

    /// `msg` as one frame, valid until the next call.
    pub fn frame(&mut self, msg: &MavMessage) -> Result<&[u8], mavlink::error::MessageWriteError> {
        let header = MavHeader {
            system_id: self.system_id.into(),
            component_id: self.component_id,
            sequence: self.sequence,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.buf.clear();
        mavlink::write_versioned_msg(&mut self.buf, MavlinkVersion::V2, header, msg)?;
        Ok(&self.buf)
    }
}

/// Frames missing from each sender's (system, component) sequence numbers.
#[derive(Debug, Default)]
pub struct SequenceGaps {
    last: HashMap<(u32, u8), u8>,
}

impl SequenceGaps {
    /// The frames missing between this one and the sender's previous one; a jump
    /// backwards (a restarted sender, reordering) counts nothing.
    pub fn missing_before(&mut self, header: &MavHeader) -> u64 {
        let key = (header.system_id, header.component_id);
        match self.last.insert(key, header.sequence) {
            Some(last) => {
                let gap = header.sequence.wrapping_sub(last).wrapping_sub(1);
                if gap < 128 {
                    u64::from(gap)
                } else {
                    0
                }
            }
            None => 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(system_id: u32, sequence: u8) -> MavHeader {
        MavHeader {
            system_id,
            component_id: 1,
            sequence,
        }
    }

    #[test]
    fn gaps_are_counted_per_sender_across_the_wrap_and_not_backwards() {
        let mut gaps = SequenceGaps::default();
        assert_eq!(gaps.missing_before(&header(1, 250)), 0, "first frame");
        assert_eq!(gaps.missing_before(&header(1, 251)), 0);
        assert_eq!(gaps.missing_before(&header(2, 7)), 0, "another sender");
        assert_eq!(gaps.missing_before(&header(1, 254)), 2);
        assert_eq!(gaps.missing_before(&header(1, 1)), 2, "255 and 0 lost");
        assert_eq!(gaps.missing_before(&header(1, 0)), 0, "a step back");
        assert_eq!(gaps.missing_before(&header(2, 8)), 0);
    }

    #[test]
    fn each_frame_takes_the_next_sequence_number_and_reads_back() {
        let mut framer = Framer::new(1, 197);
        let msg = MavMessage::HEARTBEAT(Default::default());
        for expected in [0u8, 1, 2] {
            let bytes = framer.frame(&msg).unwrap().to_vec();
            let (h, m) = mavlink::MavlinkReader::new(bytes.as_slice())
                .read_any_message::<MavMessage>()
                .expect("a valid frame");
            assert_eq!(
                (h.system_id, h.component_id, h.sequence),
                (1, 197, expected)
            );
            assert!(matches!(m, MavMessage::HEARTBEAT(_)));
        }
    }
}
