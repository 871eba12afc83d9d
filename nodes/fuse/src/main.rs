//! The fuse stage: GPS, the flight controller's velocity and compass heading, and
//! the tower fixes in two Kalman filters; the estimate out at the flight
//! controller's rate, with a GPS-only baseline from the same filters without fixes.

use std::process::ExitCode;

use pylonloc_common::fusion::baseline::WithBaseline;
use pylonloc_common::fusion::models::FusionParams;
use pylonloc_common::invalid;
use pylonloc_common::msg::{FrameId, Header, MsgKind};
use pylonloc_common::runtime::{run_main, Input, Outputs, Payload, PortSpec, Stage, StageError};

#[derive(Debug, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    filter: FusionParams,
    /// How far back a late measurement may be applied, s.
    history_s: f64,
    /// Added to a fix's stamp, s. icp stamps a fix when the sweep passed the tower
    /// if the scan says its sweep time; a source that does not (a replayed ROS
    /// bag without replay's `sweep_s`) leaves the scan's stamp, and 0.05 takes the
    /// middle of a 10 Hz sweep.
    fix_time_offset_s: f64,
    /// The estimate's frame (pose) and child frame (twist), as the MRS system names them.
    frame_id: String,
    child_frame_id: String,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            filter: FusionParams::default(),
            history_s: 1.0,
            fix_time_offset_s: 0.0,
            frame_id: "uav1/pylonloc_origin".into(),
            child_frame_id: "uav1/fcu".into(),
        }
    }
}

struct Fuse {
    params: Params,
    filters: WithBaseline,
}

// Ports, in the order of INPUTS and OUTPUTS.
const GPS: usize = 0;
const FCU: usize = 1;
const FIX: usize = 2;
const ESTIMATE: usize = 0;
const GPS_ONLY: usize = 1;
const SCAN_DONE: usize = 2;

/// Filter time: seconds since the pipeline epoch. Relative, not Unix time, so that a
/// flight replayed under another epoch sees the very same time differences (Unix
/// seconds as f64 would round them differently) and keeps full precision.
fn seconds(h: &Header, epoch_ns: u64) -> f64 {
    h.stamp_ns.wrapping_sub(epoch_ns) as i64 as f64 * 1e-9
}

impl Stage for Fuse {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[
        PortSpec::new("gps", MsgKind::Odometry),
        PortSpec::new("fcu", MsgKind::Odometry),
        PortSpec::new("fix", MsgKind::TowerFix),
    ];
    const OUTPUTS: &'static [PortSpec] = &[
        PortSpec::new("estimate", MsgKind::Estimate),
        PortSpec::new("gps_only", MsgKind::Estimate),
        PortSpec::new("scan_done", MsgKind::Estimate),
    ];

    fn new(params: Params) -> Result<Self, StageError> {
        invalid::positive("history_s", params.history_s)?;
        Ok(Self {
            filters: WithBaseline::new(params.filter, params.history_s),
            params,
        })
    }

    fn warn_when_silent(&self, port: usize) -> bool {
        // No tower in view is normal; GPS and the flight controller are not optional.
        port != FIX
    }

    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let t = seconds(input.header, out.epoch_ns());
        out.header_mut().frame_id = FrameId::new(&self.params.frame_id);
        let child = FrameId::new(&self.params.child_frame_id);
        match (input.port, input.payload) {
            (GPS, Payload::Odometry(g)) => self.filters.gps(t, g),
            (FCU, Payload::Odometry(f)) => {
                self.filters.flight_controller(t, f);
                // The control loop's input: every flight-controller sample.
                if let Some(e) = self.filters.fused_at(t, child) {
                    out.send(ESTIMATE, e)?;
                }
                if let Some(e) = self.filters.gps_only_at(t, child) {
                    out.send(GPS_ONLY, e)?;
                }
            }
            (FIX, Payload::TowerFix(fix)) => {
                let seen = t + self.params.fix_time_offset_s;
                self.filters.tower_fix(seen, fix);
                // This scan is done: the estimate at its capture, for lockstep pacing.
                if let Some(e) = self.filters.fused_at(self.filters.time(), child) {
                    out.send(SCAN_DONE, e)?;
                }
            }
            _ => return Err(StageError::BadInput("unexpected message kind".into())),
        }
        Ok(())
    }
}

fn main() -> ExitCode {
    run_main::<Fuse>("fuse")
}
