//! The fuse stage: GPS, the flight controller's velocity and compass heading, and
//! the tower fixes in two Kalman filters; the estimate out at the flight
//! controller's rate, with a GPS-only baseline from the same filters without fixes.

use std::process::ExitCode;

use pylonloc_common::fusion::fuser::{Fuser, Measurement, State};
use pylonloc_common::fusion::models::FusionParams;
use pylonloc_common::msg::{Estimate, FixStatus, FrameId, Header, MsgKind, Odometry};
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
    fused: Fuser,
    gps_only: Fuser,
    z: f64,
}

const ESTIMATE: usize = 0;
const GPS_ONLY: usize = 1;
const SCAN_DONE: usize = 2;

/// Filter time: seconds since the pipeline epoch. Relative, not Unix time, so that a
/// flight replayed under another epoch sees the very same time differences (Unix
/// seconds as f64 would round them differently) and keeps full precision.
fn seconds(h: &Header, epoch_ns: u64) -> f64 {
    h.stamp_ns.wrapping_sub(epoch_ns) as i64 as f64 * 1e-9
}

impl Fuse {
    fn both(&mut self, t: f64, m: Measurement) {
        self.fused.add(t, m);
        self.gps_only.add(t, m);
    }

    fn estimate(&self, s: &State, fuser: &Fuser, gps_only: bool) -> Estimate {
        let mut pose_covariance = [0.0; 36];
        pose_covariance[0] = s.pos_cov[0];
        pose_covariance[1] = s.pos_cov[1];
        pose_covariance[6] = s.pos_cov[2];
        pose_covariance[7] = s.pos_cov[3];
        pose_covariance[14] = 1.0; // z is the flight controller's, passed through
        pose_covariance[35] = s.heading_var;
        let mut twist_covariance = [0.0; 36];
        twist_covariance[0] = s.vel_cov[0];
        twist_covariance[1] = s.vel_cov[1];
        twist_covariance[6] = s.vel_cov[2];
        twist_covariance[7] = s.vel_cov[3];
        Estimate {
            child_frame_id: FrameId::new(&self.params.child_frame_id),
            x: s.x,
            y: s.y,
            z: self.z,
            heading: s.heading,
            vx: s.vx,
            vy: s.vy,
            vz: 0.0,
            pose_covariance,
            twist_covariance,
            fixes_used: fuser.counts.fixes_used,
            fixes_rejected: fuser.counts.fixes_rejected,
            gps_rejected: fuser.counts.gps_rejected,
            compass_rejected: fuser.counts.compass_rejected,
            gps_reacquired: fuser.counts.gps_reacquired,
            compass_reacquired: fuser.counts.compass_reacquired,
            gps_only: gps_only || fuser.counts.fixes_used == 0,
        }
    }

    /// Both estimates at `t` on their ports, in the estimate frame.
    fn publish(&self, t: f64, out: &mut Outputs<'_>, ports: [usize; 2]) -> Result<(), StageError> {
        out.header_mut().frame_id = FrameId::new(&self.params.frame_id);
        if let Some(s) = self.fused.state_at(t) {
            out.send(ports[0], self.estimate(&s, &self.fused, false))?;
        }
        if ports[1] != ports[0] {
            if let Some(s) = self.gps_only.state_at(t) {
                out.send(ports[1], self.estimate(&s, &self.gps_only, true))?;
            }
        }
        Ok(())
    }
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
        if params.history_s.is_nan() || params.history_s <= 0.0 {
            return Err(StageError::InvalidParam {
                key: "history_s",
                reason: "must be > 0".into(),
            });
        }
        Ok(Self {
            fused: Fuser::new(params.filter, params.history_s),
            gps_only: Fuser::new(params.filter, params.history_s),
            params,
            z: 0.0,
        })
    }

    fn warn_when_silent(&self, port: usize) -> bool {
        // No tower in view is normal; GPS and the flight controller are not optional.
        port != 2
    }

    fn process(&mut self, input: Input<'_>, out: &mut Outputs<'_>) -> Result<(), StageError> {
        let t = seconds(input.header, out.epoch_ns());
        match (input.port, input.payload) {
            (0, Payload::Odometry(g)) => self.gps(t, g),
            (1, Payload::Odometry(f)) => {
                self.z = f.z;
                self.both(t, Measurement::Velocity { vx: f.vx, vy: f.vy });
                self.both(
                    t,
                    Measurement::Compass {
                        heading: f.heading,
                        sigma: f.heading_sigma,
                        yaw_rate: f.yaw_rate,
                    },
                );
                // The control loop's input: every flight-controller sample.
                self.publish(t, out, [ESTIMATE, GPS_ONLY])?;
            }
            (2, Payload::TowerFix(fix)) => {
                if fix.status == FixStatus::Valid {
                    let c = &fix.covariance;
                    self.fused.add(
                        t + self.params.fix_time_offset_s,
                        Measurement::Fix {
                            x: fix.x,
                            y: fix.y,
                            cov: [c[0], c[1], c[3], c[4]],
                            heading: fix.yaw,
                            heading_var: c[8],
                            ambiguity: fix.heading_ambiguity,
                        },
                    );
                }
                // This scan is done: the estimate at its capture, for lockstep pacing.
                self.publish(self.fused.time(), out, [SCAN_DONE, SCAN_DONE])?;
            }
            _ => return Err(StageError::BadInput("unexpected message kind".into())),
        }
        Ok(())
    }
}

impl Fuse {
    fn gps(&mut self, t: f64, g: &Odometry) {
        if g.x.is_finite() && g.y.is_finite() {
            let sigma = if g.horizontal_sigma.is_finite() {
                g.horizontal_sigma
            } else {
                1.0
            };
            self.both(
                t,
                Measurement::Gps {
                    x: g.x,
                    y: g.y,
                    sigma,
                },
            );
        }
    }
}

fn main() -> ExitCode {
    run_main::<Fuse>("fuse")
}
