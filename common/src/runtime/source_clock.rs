//! The clock of a source stage: which period of the pipeline clock is running, and
//! how many went by unticked (a source that fell behind says so instead of ticking
//! each late period).

use std::time::Duration;

use super::stage::Tick;
use crate::clock::realtime_ns;

/// The clock of a source: period k starts at epoch + k * period.
pub(crate) struct SourceClock {
    epoch_ns: u64,
    period_ns: u64,
    last: Option<u64>,
}

impl SourceClock {
    pub(crate) fn new(epoch_ns: u64, period: Duration) -> Self {
        Self {
            epoch_ns,
            period_ns: period.as_nanos().max(1) as u64,
            last: None,
        }
    }

    fn current(&self) -> u64 {
        realtime_ns().saturating_sub(self.epoch_ns) / self.period_ns
    }

    pub(crate) fn until_next(&self) -> Duration {
        let now = realtime_ns().saturating_sub(self.epoch_ns);
        let next = match self.last {
            // Not yet ticked: start with the period now running.
            None => now,
            Some(last) => (last + 1) * self.period_ns,
        };
        Duration::from_nanos(next.saturating_sub(now))
    }

    pub(crate) fn due(&mut self) -> Option<Tick> {
        let seq = self.current();
        if self.last.is_some_and(|last| seq <= last) {
            return None;
        }
        let skipped = self.last.map_or(0, |last| seq - last - 1);
        self.last = Some(seq);
        Some(Tick {
            seq,
            stamp_ns: self.epoch_ns + seq * self.period_ns,
            skipped,
        })
    }
}
