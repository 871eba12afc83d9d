//! What the built-in ground-station page draws (`pylonloc view`): one small JSON
//! message per update on the `/pylonloc/view` channel, with the map's towers, the
//! latest fused, GPS-only and true poses, the last fix, the current errors and the
//! rates. The page needs no protobuf decoder and no build step for it.

use std::collections::VecDeque;

use crate::angle::wrap;
use crate::msg::{Estimate, FixStatus, GroundTruth, TowerFix};
use crate::perception::tower_map::TowerMap;

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Pose2 {
    pub x: f64,
    pub y: f64,
    /// rad, ENU (0 east, counter-clockwise).
    pub yaw: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Tower {
    pub id: u32,
    pub x: f64,
    pub y: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Errors {
    /// Horizontal, m.
    pub fused_m: f64,
    pub gps_only_m: Option<f64>,
    pub heading_deg: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Rates {
    /// Per second of the flight's clock, over the last `RATE_WINDOW_S`.
    pub scan_hz: f64,
    pub fix_hz: f64,
    pub estimate_hz: f64,
}

/// One update of the page.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ViewMessage<'a> {
    /// Since the first message this stage saw, s of the flight's clock.
    pub t: f64,
    pub towers: &'a [Tower],
    pub fused: Option<Pose2>,
    pub gps_only: Option<Pose2>,
    pub truth: Option<Pose2>,
    pub fix: Option<Pose2>,
    /// How old the last valid fix is, s.
    pub fix_age_s: Option<f64>,
    pub errors: Option<Errors>,
    pub rates: Rates,
    pub fixes_used: u32,
}

const RATE_WINDOW_S: f64 = 2.0;
/// How long poses and truth are kept for pairing, ns.
const KEEP_NS: u64 = 3_000_000_000;

/// Stamps of one stream over the last seconds, for its rate.
#[derive(Debug, Default)]
struct Rate(VecDeque<u64>);

impl Rate {
    fn push(&mut self, stamp_ns: u64) {
        self.0.push_back(stamp_ns);
        let window = (RATE_WINDOW_S * 1e9) as u64;
        while self.0.front().is_some_and(|&s| s + window < stamp_ns) {
            self.0.pop_front();
        }
    }

    fn hz(&self) -> f64 {
        match (self.0.front(), self.0.back()) {
            (Some(a), Some(b)) if b > a => (self.0.len() - 1) as f64 / ((b - a) as f64 * 1e-9),
            _ => 0.0,
        }
    }
}

/// The page's state, updated message by message.
#[derive(Debug, Default)]
pub struct View {
    towers: Vec<Tower>,
    first_ns: Option<u64>,
    latest_ns: u64,
    fused: Option<(u64, Pose2, u32)>,
    /// The fused and GPS-only poses of the last seconds, by stamp: the truth of a
    /// stamp may come after its estimate.
    history: VecDeque<(u64, Pose2, Option<Pose2>)>,
    gps_only: Option<Pose2>,
    /// Truth by stamp, the last seconds: the estimate is compared with the truth
    /// of its own time.
    truth: VecDeque<(u64, Pose2)>,
    fix: Option<(u64, Pose2)>,
    scans: Rate,
    fixes: Rate,
    estimates: Rate,
}

impl View {
    pub fn new(map: Option<&TowerMap>) -> Self {
        let towers = map.map_or_else(Vec::new, |m| {
            m.towers
                .iter()
                .map(|t| Tower {
                    id: t.id,
                    x: t.position[0],
                    y: t.position[1],
                })
                .collect()
        });
        Self {
            towers,
            ..Self::default()
        }
    }

    fn seen(&mut self, stamp_ns: u64) {
        self.first_ns = Some(self.first_ns.map_or(stamp_ns, |f| f.min(stamp_ns)));
        self.latest_ns = self.latest_ns.max(stamp_ns);
    }

    pub fn scan(&mut self, stamp_ns: u64) {
        self.seen(stamp_ns);
        self.scans.push(stamp_ns);
    }

    pub fn estimate(&mut self, stamp_ns: u64, e: &Estimate) {
        self.seen(stamp_ns);
        self.estimates.push(stamp_ns);
        let pose = Pose2 {
            x: e.x,
            y: e.y,
            yaw: e.heading,
        };
        self.fused = Some((stamp_ns, pose, e.fixes_used));
        self.history.push_back((stamp_ns, pose, self.gps_only));
        while self
            .history
            .front()
            .is_some_and(|&(s, _, _)| s + KEEP_NS < stamp_ns)
        {
            self.history.pop_front();
        }
    }

    pub fn gps_only(&mut self, e: &Estimate) {
        self.gps_only = Some(Pose2 {
            x: e.x,
            y: e.y,
            yaw: e.heading,
        });
    }

    pub fn truth(&mut self, stamp_ns: u64, t: &GroundTruth) {
        self.seen(stamp_ns);
        self.truth.push_back((
            stamp_ns,
            Pose2 {
                x: t.x,
                y: t.y,
                yaw: t.yaw,
            },
        ));
        while self
            .truth
            .front()
            .is_some_and(|&(s, _)| s + KEEP_NS < stamp_ns)
        {
            self.truth.pop_front();
        }
    }

    /// Valid fixes only: a rejected scan is not a position.
    pub fn fix(&mut self, stamp_ns: u64, f: &TowerFix) {
        self.seen(stamp_ns);
        if f.status == FixStatus::Valid {
            self.fixes.push(stamp_ns);
            self.fix = Some((
                stamp_ns,
                Pose2 {
                    x: f.x,
                    y: f.y,
                    yaw: f.yaw,
                },
            ));
        }
    }

    fn truth_at(&self, stamp_ns: u64) -> Option<Pose2> {
        self.truth
            .iter()
            .min_by_key(|(s, _)| s.abs_diff(stamp_ns))
            .filter(|(s, _)| s.abs_diff(stamp_ns) <= 20_000_000)
            .map(|&(_, p)| p)
    }

    /// The newest estimate whose truth has come, against that truth.
    pub fn errors(&self) -> Option<Errors> {
        self.history.iter().rev().find_map(|&(s, f, g)| {
            let t = self.truth_at(s)?;
            Some(Errors {
                fused_m: (f.x - t.x).hypot(f.y - t.y),
                gps_only_m: g.map(|g| (g.x - t.x).hypot(g.y - t.y)),
                heading_deg: wrap(f.yaw - t.yaw).abs().to_degrees(),
            })
        })
    }

    pub fn message(&self) -> ViewMessage<'_> {
        let fused = self.fused.map(|(_, p, _)| p);
        let errors = self.errors();
        ViewMessage {
            t: self.latest_ns.saturating_sub(self.first_ns.unwrap_or(0)) as f64 * 1e-9,
            towers: &self.towers,
            fused,
            gps_only: self.gps_only,
            truth: self.truth.back().map(|&(_, p)| p),
            fix: self.fix.map(|(_, p)| p),
            fix_age_s: self
                .fix
                .map(|(s, _)| self.latest_ns.saturating_sub(s) as f64 * 1e-9),
            errors,
            rates: Rates {
                scan_hz: self.scans.hz(),
                fix_hz: self.fixes.hz(),
                estimate_hz: self.estimates.hz(),
            },
            fixes_used: self.fused.map_or(0, |(_, _, n)| n),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_compare_the_estimate_with_the_truth_of_its_time_and_rates_count_per_flight_second() {
        let mut v = View::default();
        assert_eq!(v.message().errors, None, "nothing to compare yet");
        for k in 0..=20u64 {
            let s = k * 100_000_000;
            v.scan(s);
            // The truth runs 3 m east of the estimate; an older truth sample
            // elsewhere must not be taken.
            v.truth(
                s,
                &GroundTruth {
                    x: k as f64 + 3.0,
                    ..GroundTruth::default()
                },
            );
            v.estimate(
                s,
                &Estimate {
                    x: k as f64,
                    ..Estimate::default()
                },
            );
            if k % 2 == 0 {
                let fix = TowerFix {
                    status: FixStatus::Valid,
                    x: k as f64,
                    ..TowerFix::default()
                };
                v.fix(s, &fix);
            }
            v.fix(s, &TowerFix::default());
        }
        let m = v.message();
        assert!((m.errors.unwrap().fused_m - 3.0).abs() < 1e-12);
        assert!((m.rates.scan_hz - 10.0).abs() < 1e-9, "{:?}", m.rates);
        assert!((m.rates.fix_hz - 5.0).abs() < 1e-9, "{:?}", m.rates);
        assert_eq!(m.fix.unwrap().x, 20.0);
        assert_eq!(m.fix_age_s, Some(0.0));
        assert!((m.t - 2.0).abs() < 1e-9, "{}", m.t);
        let json = serde_json::to_value(&m).unwrap();
        assert_eq!(json["fused"]["x"], 20.0);
        // Estimates ahead of their truth (a busy stage takes them first): the
        // error is the newest one that can be paired, not none.
        for k in 21..=25u64 {
            v.estimate(k * 100_000_000, &Estimate::default());
        }
        assert!((v.message().errors.unwrap().fused_m - 3.0).abs() < 1e-12);
    }
}
