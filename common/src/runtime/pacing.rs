//! How a source of simulated or recorded scans paces itself: `realtime`, on the
//! wall clock as a sensor would, or `lockstep` with the pipeline, releasing scan
//! k+1 only once the pipeline has answered scan k (a message on its `done` input
//! whose header seq is k or later), or after a timeout. Lockstep makes a flight
//! repeat bit for bit whatever the machine's load. The simulator and the replay
//! are [`PacedSource`]s: they say what a step and a tick publish, and [`Paced`]
//! answers the runtime for them with one [`Pacer`].

use std::time::{Duration, Instant};

use serde::de::DeserializeOwned;

use super::env::is_restart;
use super::error::StageError;
use super::outputs::Outputs;
use super::stage::{Input, PortSpec, Stage, Tick};
use crate::msg::MsgKind;

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pacing {
    #[default]
    Realtime,
    Lockstep,
}

/// The launch-file keys of a paced source (flattened into its parameters).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PacingParams {
    /// `realtime`: the source's own clock, as a sensor. `lockstep`: scan k+1 only
    /// once the pipeline has answered scan k on the `done` input (an estimate
    /// whose header seq is k or later), or after `lockstep_timeout_ms`.
    pub pacing: Pacing,
    pub lockstep_timeout_ms: u64,
}

impl Default for PacingParams {
    fn default() -> Self {
        Self {
            pacing: Pacing::Realtime,
            lockstep_timeout_ms: 200,
        }
    }
}

impl PacingParams {
    pub fn lockstep(&self) -> bool {
        self.pacing == Pacing::Lockstep
    }

    /// The pacer of a source that runs every `period` in real time; see
    /// [`Pacer::new`] for `resume`.
    pub fn pacer(&self, period: Duration, resume: bool) -> Pacer {
        Pacer::new(self.pacing, self.lockstep_timeout_ms, period, resume)
    }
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

/// A source of scans that paces itself: what it publishes on a lockstep step and
/// on a real-time tick. Run it as the stage [`Paced`]`<Self>`, which reads the
/// pipeline's answers on its one input, `done`.
pub trait PacedSource: Sized {
    type Params: DeserializeOwned + Default;
    const OUTPUTS: &'static [PortSpec];

    /// The source, and how it paces itself.
    fn new(params: Self::Params) -> Result<(Self, Pacer), StageError>;

    /// The header seq of the scan it would release next.
    fn next_scan(&self) -> u64;

    /// Lockstep: release the next scan, after what is stamped before it.
    fn step(&mut self, out: &mut Outputs<'_>) -> Result<(), StageError>;

    /// Lockstep: the pipeline answered scan `answered`, which this process never
    /// released (it restarted). By default it releases the next scan, as for any
    /// answer; a flight that can skip ahead resumes after `answered`.
    fn resume_after(&mut self, answered: u64, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let _ = answered;
        self.step(out)
    }

    /// Real time: publish what is due at `tick`.
    fn tick(&mut self, tick: Tick, out: &mut Outputs<'_>) -> Result<(), StageError>;

    fn stop(&mut self) {}
}

/// The stage a [`PacedSource`] runs as.
pub struct Paced<S> {
    source: S,
    pacer: Pacer,
}

impl<S: PacedSource> Stage for Paced<S> {
    type Params = S::Params;
    const INPUTS: &'static [PortSpec] = &[PortSpec::new("done", MsgKind::Estimate)];
    const OUTPUTS: &'static [PortSpec] = S::OUTPUTS;

    fn new(params: S::Params) -> Result<Self, StageError> {
        let (source, pacer) = S::new(params)?;
        Ok(Self { source, pacer })
    }

    fn period(&self) -> Option<Duration> {
        self.pacer.period()
    }

    fn deadline(&self, _port: usize) -> Option<Duration> {
        Some(self.pacer.deadline())
    }

    /// Silence on `done` is how lockstep's timeout begins, not a fault.
    fn warn_when_silent(&self, _port: usize) -> bool {
        false
    }

    /// Only lockstep pacing waits for the pipeline's answers.
    fn uses_input(&self, _port: usize) -> bool {
        self.pacer.lockstep()
    }

    /// Lockstep: the pipeline answered a scan.
    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        match self
            .pacer
            .answered(input.header.seq, self.source.next_scan())
        {
            Next::Wait => Ok(()),
            Next::Step => self.source.step(out),
            Next::ResumeAfter(answered) => self.source.resume_after(answered, out),
        }
    }

    /// Lockstep: nobody answered in time; go on (this also starts the flight).
    fn on_idle(&mut self, _port: usize, out: &mut Outputs<'_>) -> Result<(), StageError> {
        match self.pacer.idle() {
            Next::Wait => Ok(()),
            _ => self.source.step(out),
        }
    }

    fn tick(&mut self, tick: Tick, out: &mut Outputs<'_>) -> Result<(), StageError> {
        self.source.tick(tick, out)
    }

    fn stop(&mut self) {
        self.source.stop();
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
    fn pacing_keys_read_as_a_source_is_launched() {
        let p: PacingParams = toml::from_str("pacing = \"lockstep\"").unwrap();
        assert!(p.lockstep());
        assert_eq!(p.lockstep_timeout_ms, 200);
        let pacer = p.pacer(Duration::from_millis(10), false);
        assert!(pacer.lockstep());
        assert_eq!(pacer.period(), None);
        let err = toml::from_str::<PacingParams>("pacing = \"fast\"").unwrap_err();
        assert!(err.to_string().contains("realtime"), "{err}");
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
