/// Sequence bookkeeping of one input: drops repeats (two publishers during a swap
/// both send scan k) and counts the scans that never arrived.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct SeqTracker {
    last: Option<u64>,
    pub gaps: u64,
    pub duplicates: u64,
}

impl SeqTracker {
    /// True when `seq` is new and should be processed.
    pub fn accept(&mut self, seq: u64) -> bool {
        match self.last {
            Some(last) if seq <= last => {
                self.duplicates += 1;
                false
            }
            Some(last) => {
                self.gaps += seq - last - 1;
                self.last = Some(seq);
                true
            }
            None => {
                self.last = Some(seq);
                true
            }
        }
    }

    pub fn last(&self) -> Option<u64> {
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeats_are_dropped_and_holes_are_counted() {
        let mut t = SeqTracker::default();
        let accepted: Vec<bool> = [5, 6, 6, 5, 9, 10].iter().map(|&s| t.accept(s)).collect();
        assert_eq!(accepted, [true, true, false, false, true, true]);
        assert_eq!((t.gaps, t.duplicates, t.last()), (2, 2, Some(10)));
    }
}
