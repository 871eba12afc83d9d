//! Quality of service of each kind of topic, and what it costs in shared memory.
//! The launcher creates services with these settings and stages open them with the
//! same, so the two always agree.

use crate::msg::{Header, MsgKind};

/// Settings of one publish-subscribe service (see iceoryx2's `publish_subscribe` builder).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Qos {
    /// Two, so that a swapped-in stage can publish while the old one still runs.
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub subscriber_buffer: usize,
    pub subscriber_borrowed: usize,
    /// One, so a newly connected subscriber gets the latest message at once.
    pub history: usize,
    pub publisher_loaned: usize,
}

impl Qos {
    pub fn for_kind(kind: MsgKind) -> Self {
        match kind {
            // A cloud is 4 MiB: keep few in flight. A slow consumer loses the oldest
            // scan (safe overflow) and sees it as a sequence gap.
            MsgKind::Cloud | MsgKind::Returns => Qos {
                max_publishers: 2,
                max_subscribers: 4,
                subscriber_buffer: 2,
                subscriber_borrowed: 1,
                history: 1,
                publisher_loaned: 1,
            },
            // Small and frequent (FCU and estimates at 100 Hz): buffered for over half a
            // second, so a consumer starved of CPU for a few scan periods (a recorder
            // on a loaded machine) loses none; a few hundred kB per topic.
            MsgKind::Odometry
            | MsgKind::Candidates
            | MsgKind::TowerFix
            | MsgKind::Estimate
            | MsgKind::GroundTruth => Qos {
                max_publishers: 2,
                max_subscribers: 8,
                subscriber_buffer: 64,
                subscriber_borrowed: 2,
                history: 1,
                publisher_loaned: 2,
            },
            // Only the latest report matters.
            MsgKind::StageStats => Qos {
                max_publishers: 2,
                max_subscribers: 4,
                subscriber_buffer: 1,
                subscriber_borrowed: 1,
                history: 1,
                publisher_loaned: 1,
            },
        }
    }

    /// With room for `consumers` subscribers plus a swapped-in one and `pylonloc echo`.
    pub fn with_consumers(mut self, consumers: usize) -> Self {
        self.max_subscribers = self.max_subscribers.max(consumers + 2);
        self
    }

    /// Samples each publisher preallocates (iceoryx2's static config formula).
    pub fn samples_per_publisher(&self) -> usize {
        self.max_subscribers * (self.subscriber_buffer + self.subscriber_borrowed)
            + self.history
            + self.publisher_loaned
    }

    /// Worst-case shared memory of one topic: every publisher slot in use, each
    /// holding its full sample pool of the largest payload.
    pub fn footprint_bytes(&self, kind: MsgKind, cloud_capacity: usize) -> u64 {
        let sample = kind.max_payload_bytes(cloud_capacity) + core::mem::size_of::<Header>() + 64;
        (self.max_publishers * self.samples_per_publisher() * sample) as u64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cloud_topic_footprint_follows_the_iceoryx2_formula() {
        let qos = Qos::for_kind(MsgKind::Cloud);
        assert_eq!(qos.samples_per_publisher(), 4 * (2 + 1) + 1 + 1);
        let bytes = qos.footprint_bytes(MsgKind::Cloud, crate::msg::CLOUD_CAPACITY);
        // 2 publishers x 14 samples x (4 MiB + header)
        assert!(bytes > 2 * 14 * 4 * 1024 * 1024 && bytes < 2 * 14 * 4_300_000);
        assert_eq!(qos.with_consumers(5).max_subscribers, 7);
        assert_eq!(qos.with_consumers(1).max_subscribers, 4);
    }
}
