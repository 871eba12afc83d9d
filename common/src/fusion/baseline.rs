//! The fused filters beside their GPS-only baseline: the same filters fed the same
//! GPS, velocity and compass but no tower fixes, so that every flight reports, from
//! one run, what the fixes bought. The fuse stage routes its ports here.

use super::fuser::Fuser;
use super::messages;
use super::models::FusionParams;
use crate::msg::{Estimate, FrameId, Odometry, TowerFix};

pub struct WithBaseline {
    fused: Fuser,
    gps_only: Fuser,
    /// The flight controller's altitude, passed through unfiltered.
    z: f64,
}

impl WithBaseline {
    pub fn new(params: FusionParams, history_s: f64) -> Self {
        Self {
            fused: Fuser::new(params, history_s),
            gps_only: Fuser::new(params, history_s),
            z: 0.0,
        }
    }

    /// A GPS message captured at `t` (s), to both; one without a fix is skipped.
    pub fn gps(&mut self, t: f64, g: &Odometry) {
        if let Some(m) = messages::gps(g) {
            self.fused.add(t, m);
            self.gps_only.add(t, m);
        }
    }

    /// A flight-controller sample at `t`: velocity and compass to both, its altitude kept.
    pub fn flight_controller(&mut self, t: f64, f: &Odometry) {
        self.z = f.z;
        for m in messages::flight_controller(f) {
            self.fused.add(t, m);
            self.gps_only.add(t, m);
        }
    }

    /// A tower fix captured at `t`, to the fused filters only; a message saying why
    /// there is no fix is skipped.
    pub fn tower_fix(&mut self, t: f64, fix: &TowerFix) {
        if let Some(m) = messages::tower_fix(fix) {
            self.fused.add(t, m);
        }
    }

    /// The time of the newest measurement the fused filters hold, s.
    pub fn time(&self) -> f64 {
        self.fused.time()
    }

    /// The fused estimate at `t`, `None` until the filters are initialised.
    pub fn fused_at(&self, t: f64, child_frame_id: FrameId) -> Option<Estimate> {
        Self::estimate(&self.fused, t, self.z, child_frame_id, false)
    }

    /// The GPS-only estimate at `t`, `None` until its filters are initialised.
    pub fn gps_only_at(&self, t: f64, child_frame_id: FrameId) -> Option<Estimate> {
        Self::estimate(&self.gps_only, t, self.z, child_frame_id, true)
    }

    fn estimate(fuser: &Fuser, t: f64, z: f64, child: FrameId, gps_only: bool) -> Option<Estimate> {
        let s = fuser.state_at(t)?;
        Some(messages::estimate(&s, z, &fuser.counts, child, gps_only))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::FixStatus;

    fn odometry(x: f64, y: f64, heading: f64) -> Odometry {
        Odometry {
            x,
            y,
            z: 12.0,
            heading,
            horizontal_sigma: 2.0,
            heading_sigma: 0.1,
            ..Default::default()
        }
    }

    #[test]
    fn a_fix_reaches_the_fused_filters_and_not_the_baseline() {
        let mut f = WithBaseline::new(FusionParams::default(), 1.0);
        let child = FrameId::new("fcu");
        for i in 0..20 {
            let t = i as f64 * 0.1;
            f.flight_controller(t, &odometry(0.0, 0.0, 0.3));
            f.gps(t, &odometry(2.0, 0.0, 0.0));
        }
        let fix = TowerFix {
            status: FixStatus::Valid,
            x: 0.0,
            y: 0.0,
            yaw: 0.3,
            covariance: [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.001],
            ..Default::default()
        };
        f.tower_fix(1.9, &fix);
        let fused = f.fused_at(1.9, child).expect("initialised");
        let baseline = f.gps_only_at(1.9, child).expect("initialised");
        assert_eq!(fused.fixes_used, 1);
        assert!(!fused.gps_only);
        assert_eq!(baseline.fixes_used, 0);
        assert!(baseline.gps_only);
        assert!(
            fused.x.abs() < baseline.x.abs(),
            "the fix at 0 pulls the fused x ({}) nearer than GPS-only ({})",
            fused.x,
            baseline.x
        );
        assert_eq!(fused.z, 12.0, "altitude passed through");
    }
}
