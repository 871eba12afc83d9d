//! How a source of simulated or recorded scans paces itself: `realtime`, on the
//! wall clock as a sensor would, or `lockstep` with the pipeline, releasing scan
//! k+1 only once the pipeline has answered scan k (a message on its `done` input
//! whose header seq is k or later), or after a timeout. Lockstep makes a flight
//! repeat bit for bit whatever the machine's load; the simulator and the replay
//! both pace themselves with one [`Pacer`].

use std::time::{Duration, Instant};

use super::env::is_restart;

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pacing {
    #[default]
    Realtime,
    Lockstep,
}

/// What a lockstep source does on an answer, or on none.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    /// Nothing yet.
    Wait,
    /// Release the next scan.
    Step,
    /// The pipeline answered scan `answered`, which this process never released:
    /// it is a restart, and the `done` topic's history says how far the flight
    /// got. Continue after it (rather than send scans the pipeline drops as
    /// repeats), then release.
    ResumeAfter(u64),
}

/// How long a restarted lockstep source waits for the pipeline's last answer;
/// publishers hand their history to a new subscriber within a second.
const RESUME_WAIT: Duration = Duration::from_millis(2500);

/// The lockstep state of a source stage, and what its `Stage` methods answer.
#[derive(Debug, Clone)]
pub struct Pacer {
    pacing: Pacing,
    /// How long an answer may take before the next scan goes anyway.
    timeout: Duration,
    /// The source's own period in real time.
    period: Duration,
    /// Lockstep after a restart: until then, wait for the pipeline's last answer
    /// before starting the flight from the beginning.
    resume_until: Option<Instant>,
}

impl Pacer {
    /// `period`: how often the source runs in real time; `resume`: whether a
    /// restarted process first waits for the pipeline's last answer.
    pub fn new(pacing: Pacing, timeout_ms: u64, period: Duration, resume: bool) -> Self {
        Self {
            pacing,
            timeout: Duration::from_millis(timeout_ms.max(1)),
            period,
            resume_until: (resume && pacing == Pacing::Lockstep && is_restart())
                .then(|| Instant::now() + RESUME_WAIT),
        }
    }

    pub fn lockstep(&self) -> bool {
        self.pacing == Pacing::Lockstep
    }

    /// `Stage::period`: real time ticks, lockstep waits for answers.
    pub fn period(&self) -> Option<Duration> {
        (self.pacing == Pacing::Realtime).then_some(self.period)
    }

    /// `Stage::deadline` of the `done` input.
    pub fn deadline(&self) -> Duration {
        self.timeout
    }

    /// The pipeline answered scan `answered`; `next` is the seq of the scan the
    /// source would release next.
    pub fn answered(&mut self, answered: u64, next: u64) -> Next {
        if !self.lockstep() {
            return Next::Wait;
        }
        self.resume_until = None;
        if answered + 1 > next {
            Next::ResumeAfter(answered)
        } else if answered + 1 == next {
            Next::Step
        } else {
            Next::Wait
        }
    }

    /// No answer came within the deadline: go on (this also starts the flight),
    /// unless a restart is still waiting for the pipeline's last answer.
    pub fn idle(&mut self) -> Next {
        if self.resume_until.is_some_and(|t| Instant::now() < t) {
            return Next::Wait;
        }
        self.resume_until = None;
        if self.lockstep() {
            Next::Step
        } else {
            Next::Wait
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lockstep_releases_a_scan_once_the_last_is_answered() {
        let mut p = Pacer::new(Pacing::Lockstep, 200, Duration::from_millis(10), true);
        assert_eq!(p.period(), None);
        assert_eq!(p.deadline(), Duration::from_millis(200));
        // Nothing answered yet: the deadline starts the flight.
        assert_eq!(p.idle(), Next::Step);
        // Scan 0 released, next is 1: an answer to an older scan waits.
        assert_eq!(p.answered(0, 1), Next::Step);
        assert_eq!(p.answered(0, 2), Next::Wait);
        assert_eq!(p.answered(1, 2), Next::Step);
        // An answer to a scan never released: a restart resumes after it.
        assert_eq!(p.answered(41, 2), Next::ResumeAfter(41));
    }

    #[test]
    fn real_time_ticks_and_ignores_answers() {
        let period = Duration::from_millis(5);
        let mut p = Pacer::new(Pacing::Realtime, 0, period, true);
        assert_eq!(p.period(), Some(period));
        assert_eq!(p.deadline(), Duration::from_millis(1));
        assert_eq!(p.answered(3, 4), Next::Wait);
        assert_eq!(p.idle(), Next::Wait);
    }
}
