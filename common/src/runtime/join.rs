//! Pairing two inputs of one scan by their header seq. A stage that needs both
//! halves of a scan (icp: segment's candidates and its cluster cloud) cannot rely
//! on them arriving one after the other: the runtime hands over the first input's
//! messages first, so a stage that fell a scan behind sees the next scan's first
//! half before this scan's second. The first half waits here, keyed by seq.

use std::collections::VecDeque;

/// Up to `capacity` first halves waiting for their second; the oldest goes when
/// a newer one finds it full (its scan lost its second half: a gap that the
/// second input counts).
#[derive(Debug, Clone)]
pub struct SeqJoin<T> {
    waiting: VecDeque<(u64, T)>,
    capacity: usize,
    /// The seq of a second half that came before its first, if any.
    early: Option<u64>,
}

impl<T> SeqJoin<T> {
    /// `capacity`: as many scans as the second input's topic buffers.
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            waiting: VecDeque::with_capacity(capacity),
            capacity,
            early: None,
        }
    }

    /// The first half of scan `seq` arrived: the pair when its second half is
    /// already here, else it waits.
    pub fn first(&mut self, seq: u64, value: T) -> Option<T> {
        if self.early == Some(seq) {
            self.early = None;
            self.drop_through(seq);
            return Some(value);
        }
        if self.waiting.len() == self.capacity {
            self.waiting.pop_front();
        }
        self.waiting.push_back((seq, value));
        None
    }

    /// The second half of scan `seq` arrived: its first half, when it came; the
    /// ones of older scans are dropped (their second halves are lost).
    pub fn second(&mut self, seq: u64) -> Option<T> {
        let Some(i) = self.waiting.iter().position(|(s, _)| *s == seq) else {
            self.early = Some(seq);
            return None;
        };
        self.early = None;
        self.waiting.drain(..=i).last().map(|(_, v)| v)
    }

    fn drop_through(&mut self, seq: u64) {
        while self.waiting.front().is_some_and(|(s, _)| *s <= seq) {
            self.waiting.pop_front();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn halves_pair_by_seq_in_either_order_and_a_late_scan_still_pairs() {
        let mut join = SeqJoin::new(4);
        // In order.
        assert_eq!(join.first(1, "c1"), None);
        assert_eq!(join.second(1), Some("c1"));
        // A stage a scan behind: scan 3's first half before scan 2's second.
        assert_eq!(join.first(2, "c2"), None);
        assert_eq!(join.first(3, "c3"), None);
        assert_eq!(join.second(2), Some("c2"));
        assert_eq!(join.second(3), Some("c3"));
        // A second half first.
        assert_eq!(join.second(4), None);
        assert_eq!(join.first(4, "c4"), Some("c4"));
        assert_eq!(join.second(4), None);
    }

    #[test]
    fn a_lost_second_half_drops_its_first_and_a_full_join_its_oldest() {
        let mut join = SeqJoin::new(2);
        join.first(1, 1);
        join.first(2, 2);
        // Scan 1's clusters never came: scan 2's take it out.
        assert_eq!(join.second(2), Some(2));
        assert_eq!(join.second(1), None);
        // Full: scan 3 waits no longer once 5 arrives.
        join.first(3, 3);
        join.first(4, 4);
        join.first(5, 5);
        assert_eq!(join.second(3), None);
        assert_eq!(join.second(5), Some(5));
    }
}
