use iceoryx2::prelude::ZeroCopySend;

/// What a stage reports about itself once a second and when it stops.
/// Counters are cumulative over the process's life; latencies in microseconds.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("pylonloc::StageStats")]
#[repr(C)]
pub struct StageStats {
    pub stage_id: u32,
    pub pid: u32,
    /// Messages taken from all inputs, before de-duplication.
    pub received: u64,
    /// Messages dropped because their sequence number was already seen (e.g. during a swap).
    pub duplicates: u64,
    /// Sequence numbers skipped on the inputs: scans lost upstream or overwritten in a full queue.
    pub gaps: u64,
    /// A source's clock periods that passed without their own tick (a late wake-up,
    /// or a restart's downtime): late, and lost only if the stage does not catch
    /// them up, which the inputs downstream show as gaps.
    pub late_ticks: u64,
    pub published: u64,
    /// Calls of the stage that returned an error (bad input, oversized cloud ...).
    pub errors: u64,
    pub deadline_misses: u64,
    pub last_seq: u64,
    /// Input rate over the last reporting interval, Hz.
    pub input_hz: f64,
    /// Publication rate over the last reporting interval, Hz.
    pub output_hz: f64,
    /// Processing time inside the stage, over the whole run.
    pub process_p50_us: f64,
    pub process_p99_us: f64,
    /// From the source's publication to this stage's output (or consumption), over the whole run.
    pub latency_p50_us: f64,
    pub latency_p99_us: f64,
    pub latency_max_us: f64,
    pub latency_samples: u64,
    /// Resident memory of the process now, its peak, and at the first report after
    /// warm-up (100 messages handled).
    pub rss_kb: u64,
    pub peak_rss_kb: u64,
    pub warm_rss_kb: u64,
    /// The private part of it (`RssAnon`: heap, stacks) now and after warm-up: its
    /// growth is a leak's sign. The rest of RSS also grows when a stage first
    /// touches more pages of a preallocated shared-memory pool (a larger message).
    pub private_kb: u64,
    pub warm_private_kb: u64,
    /// CPU time (user + system) over the process's life, seconds.
    pub cpu_s: f64,
    /// Set in the last report a stage sends before it exits.
    pub final_report: bool,
}
