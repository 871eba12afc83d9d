//! The scan index of each Ouster frame. A sensor counts frames with a 16-bit id and
//! starts again at every power-up (a new init id); the pipeline wants one index that
//! only goes forward, so that frames the network lost are gaps downstream and a
//! restarted stage or sensor continues instead of starting at 0.

/// Numbers frames: from the pipeline clock at the first frame of a sensor run, then
/// by frame id.
#[derive(Debug, Default)]
pub struct FrameSeq {
    /// The seq, frame id and init id of the first frame of this sensor run.
    base: Option<(u64, u16, u32)>,
    last: Option<u64>,
}

impl FrameSeq {
    /// The index of frame `frame_id` of sensor run `init_id`; `from_clock` is the scan
    /// index the pipeline clock gives now, used when a sensor run begins.
    pub fn next(&mut self, frame_id: u16, init_id: u32, from_clock: u64) -> u64 {
        let (base_seq, base_id, _) = match self.base {
            Some(base) if base.2 == init_id => base,
            _ => {
                let seq = self.last.map_or(from_clock, |l| from_clock.max(l + 1));
                let base = (seq, frame_id, init_id);
                self.base = Some(base);
                base
            }
        };
        let seq = base_seq + u64::from(frame_id.wrapping_sub(base_id));
        // A 16-bit frame id wraps after 109 min at 10 Hz: continue, never go back.
        let seq = match self.last {
            Some(last) if seq <= last => {
                self.base = Some((last + 1, frame_id, init_id));
                last + 1
            }
            _ => seq,
        };
        self.last = Some(seq);
        seq
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lost_frames_are_gaps_and_the_index_never_goes_back() {
        let mut seq = FrameSeq::default();
        assert_eq!(
            seq.next(500, 7, 40),
            40,
            "the first frame takes the clock's index"
        );
        assert_eq!(seq.next(501, 7, 0), 41);
        assert_eq!(seq.next(504, 7, 0), 44, "three frames lost: a gap of three");
        // The sensor powered up again (new init id, frame ids from 0), while the
        // clock says less than what was published: the index goes on from there.
        assert_eq!(seq.next(0, 8, 30), 45);
        assert_eq!(seq.next(1, 8, 0), 46);
        // A frame id that wraps (65535 -> 0) still counts on.
        let mut seq = FrameSeq::default();
        assert_eq!(seq.next(65_535, 1, 10), 10);
        assert_eq!(seq.next(0, 1, 0), 11);
        // A frame id seen again is given the next index, never an old one.
        assert_eq!(seq.next(0, 1, 0), 12);
        assert_eq!(seq.next(1, 1, 0), 13);
    }
}
