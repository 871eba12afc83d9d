//! Recent flight-controller poses by time, so a sensor stage can stamp a scan with
//! the pose at its capture (what the simulator writes into every scan header).

use std::collections::VecDeque;

use crate::angle::wrap;
use crate::msg::{Odometry, Pose};

#[derive(Debug, Clone)]
pub struct PoseHistory {
    samples: VecDeque<(u64, Pose)>,
    capacity: usize,
    /// A capture further than this from every sample gets no pose, ns.
    max_gap_ns: u64,
}

impl PoseHistory {
    pub fn new(capacity: usize, max_gap_ns: u64) -> Self {
        Self {
            samples: VecDeque::with_capacity(capacity),
            capacity: capacity.max(2),
            max_gap_ns,
        }
    }

    /// Adds a sample; out-of-order ones are dropped.
    pub fn push(&mut self, stamp_ns: u64, odometry: &Odometry) {
        if self.samples.back().is_some_and(|(t, _)| *t >= stamp_ns) {
            return;
        }
        if self.samples.len() == self.capacity {
            self.samples.pop_front();
        }
        self.samples.push_back((
            stamp_ns,
            Pose {
                x: odometry.x,
                y: odometry.y,
                z: odometry.z,
                roll: odometry.roll,
                pitch: odometry.pitch,
                yaw: odometry.heading,
            },
        ));
    }

    /// The pose at `stamp_ns`, interpolated between the samples around it (angles
    /// the short way round), or the nearest one within the gap.
    pub fn at(&self, stamp_ns: u64) -> Option<Pose> {
        let after = self.samples.partition_point(|(t, _)| *t < stamp_ns);
        let near = |i: usize| {
            let (t, p) = self.samples[i];
            (t.abs_diff(stamp_ns) <= self.max_gap_ns).then_some(p)
        };
        match (after.checked_sub(1), after < self.samples.len()) {
            (Some(i), true) => {
                let ((t0, a), (t1, b)) = (self.samples[i], self.samples[after]);
                if t1 - t0 > self.max_gap_ns {
                    return near(if stamp_ns - t0 < t1 - stamp_ns {
                        i
                    } else {
                        after
                    });
                }
                let s = (stamp_ns - t0) as f64 / (t1 - t0).max(1) as f64;
                let lerp = |x: f64, y: f64| x + (y - x) * s;
                let turn = |x: f64, y: f64| wrap(x + wrap(y - x) * s);
                Some(Pose {
                    x: lerp(a.x, b.x),
                    y: lerp(a.y, b.y),
                    z: lerp(a.z, b.z),
                    roll: turn(a.roll, b.roll),
                    pitch: turn(a.pitch, b.pitch),
                    yaw: turn(a.yaw, b.yaw),
                })
            }
            (Some(i), false) => near(i),
            (None, true) => near(after),
            (None, false) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn odo(x: f64, heading: f64) -> Odometry {
        Odometry {
            x,
            heading,
            ..Default::default()
        }
    }

    #[test]
    fn interpolates_and_turns_the_short_way() {
        let mut h = PoseHistory::new(8, 50_000_000);
        h.push(1_000_000_000, &odo(0.0, 3.0));
        h.push(1_010_000_000, &odo(1.0, -3.0));
        let p = h.at(1_005_000_000).unwrap();
        assert!((p.x - 0.5).abs() < 1e-12);
        // 3.0 to -3.0 rad is 0.28 rad through pi, not 6 rad back through zero.
        assert!(p.yaw.abs() > 3.1, "{}", p.yaw);
        // Beyond the last sample: the last within the gap, nothing after it.
        assert_eq!(h.at(1_040_000_000).unwrap().x, 1.0);
        assert!(h.at(1_100_000_000).is_none());
        assert!(h.at(900_000_000).is_none());
    }
}
