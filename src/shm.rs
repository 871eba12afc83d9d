//! The shared-memory budget, checked before anything starts: iceoryx2 preallocates
//! every sample, and an overcommitted /dev/shm shows up later as SIGBUS.

use indexmap::IndexMap;
use pylonloc_common::msg::MsgKind;
use pylonloc_common::runtime::Expected;
use pylonloc_common::topic::Qos;

use crate::launch_file::{LaunchFile, StageSpec};

#[derive(Debug, Clone, serde::Serialize)]
pub struct TopicBudget {
    pub service: String,
    pub kind: MsgKind,
    pub qos: Qos,
    pub bytes: u64,
    /// Ports the launch file declares on the topic (the launcher's own reader included).
    #[serde(skip)]
    pub expected: Expected,
}

/// QoS and worst-case size of every topic of the file, the stages' statistics included.
pub fn budget(file: &LaunchFile, stats_topics: &[String]) -> Vec<TopicBudget> {
    let mut topics: Vec<TopicBudget> = file
        .topics
        .values()
        .map(|t| {
            let ports = |side: fn(&StageSpec) -> &IndexMap<String, String>| {
                file.stages
                    .iter()
                    .map(|s| side(s).values().filter(|name| **name == t.name).count())
                    .sum::<usize>()
            };
            let consumers = ports(|s| &s.inputs);
            let qos = Qos::for_kind(t.kind).with_consumers(consumers);
            TopicBudget {
                service: t.service.clone(),
                kind: t.kind,
                qos,
                bytes: qos.footprint_bytes(t.kind, t.capacity),
                expected: Expected {
                    publishers: ports(|s| &s.outputs),
                    subscribers: consumers,
                },
            }
        })
        .collect();
    for service in stats_topics {
        let qos = Qos::for_kind(MsgKind::StageStats);
        topics.push(TopicBudget {
            service: service.clone(),
            kind: MsgKind::StageStats,
            qos,
            bytes: qos.footprint_bytes(MsgKind::StageStats, 1),
            // The stage, and the launcher's reader.
            expected: Expected {
                publishers: 1,
                subscribers: 1,
            },
        });
    }
    topics
}

/// Free bytes in /dev/shm (`None` when it cannot be read).
pub fn shm_free_bytes() -> Option<u64> {
    let path = c"/dev/shm";
    let mut st: libc::statvfs = unsafe { core::mem::zeroed() };
    // SAFETY: `path` is NUL-terminated and `st` a valid out-pointer.
    let rc = unsafe { libc::statvfs(path.as_ptr(), &mut st) };
    (rc == 0).then(|| st.f_bavail as u64 * st.f_frsize as u64)
}

pub fn mib(bytes: u64) -> f64 {
    bytes as f64 / (1024.0 * 1024.0)
}
