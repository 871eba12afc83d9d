//! The eval stage (the only one that reads ground truth): the estimate, the
//! GPS-only baseline and the truth to TUM files, and the accuracy and latency
//! figures of the run into `summary.json` in the results folder.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::ExitCode;

use pylonloc_common::eval::flight::{FixSample, Flight};
use pylonloc_common::eval::tum::{self, Stamped};
use pylonloc_common::msg::{FixStatus, Header, MsgKind};
use pylonloc_common::runtime::{
    run_main, Input, Outputs, Payload, Percentiles, PortSpec, Stage, StageError, ENV_RESULTS,
    ENV_STAGE_NAMES,
};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// Where the files go; empty: the run's results folder.
    out: PathBuf,
}

#[derive(Default)]
struct Eval {
    out: PathBuf,
    estimate: BTreeMap<u64, Stamped>,
    gps_only: BTreeMap<u64, Stamped>,
    truth: BTreeMap<u64, Stamped>,
    fixes: Vec<FixSample>,
    fix_status: BTreeMap<&'static str, u32>,
    fixes_used: u32,
    fixes_rejected: u32,
    gps_rejected: u32,
    compass_rejected: u32,
    gps_reacquired: u32,
    compass_reacquired: u32,
    e2e: Percentiles,
    stage: BTreeMap<u32, Percentiles>,
}

fn at(h: &Header, p: [f64; 3], rpy: [f64; 3]) -> Stamped {
    Stamped {
        t: h.stamp_ns as f64 * 1e-9,
        p,
        rpy,
    }
}

/// p50 and p99 in ms, from one sort; NaN without samples.
fn p50_p99_ms(p: &Percentiles) -> [f64; 2] {
    if p.is_empty() {
        return [f64::NAN; 2];
    }
    p.quantiles_us([0.5, 0.99]).map(|us| us / 1e3)
}

impl Stage for Eval {
    type Params = Params;
    const INPUTS: &'static [PortSpec] = &[
        PortSpec::new("estimate", MsgKind::Estimate),
        PortSpec::new("gps_only", MsgKind::Estimate),
        PortSpec::new("truth", MsgKind::GroundTruth),
        PortSpec::new("scan_done", MsgKind::Estimate),
        PortSpec::new("fix", MsgKind::TowerFix),
    ];
    const OUTPUTS: &'static [PortSpec] = &[];

    fn new(params: Params) -> Result<Self, StageError> {
        let out = if params.out.as_os_str().is_empty() {
            std::env::var_os(ENV_RESULTS)
                .map(PathBuf::from)
                .unwrap_or_else(|| PathBuf::from("."))
        } else {
            params.out
        };
        Ok(Self {
            out,
            ..Default::default()
        })
    }

    fn warn_when_silent(&self, port: usize) -> bool {
        // Lockstep markers and tower fixes may rightly be absent (no icp stage).
        port < 3
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let h = input.header;
        match (input.port, input.payload) {
            (0 | 1, Payload::Estimate(e)) => {
                let s = at(h, [e.x, e.y, e.z], [0.0, 0.0, e.heading]);
                if input.port == 0 {
                    self.estimate.insert(h.seq, s);
                    self.fixes_used = e.fixes_used;
                    self.fixes_rejected = e.fixes_rejected;
                    self.gps_rejected = e.gps_rejected;
                    self.compass_rejected = e.compass_rejected;
                    self.gps_reacquired = e.gps_reacquired;
                    self.compass_reacquired = e.compass_reacquired;
                } else {
                    self.gps_only.insert(h.seq, s);
                }
            }
            (2, Payload::GroundTruth(g)) => {
                self.truth
                    .insert(h.seq, at(h, [g.x, g.y, g.z], [g.roll, g.pitch, g.yaw]));
            }
            (3, Payload::Estimate(_)) => {
                let entries = h.trace.entries();
                if let (Some(first), Some(last)) = (entries.first(), entries.last()) {
                    self.e2e
                        .record_ns(last.done_ns.saturating_sub(first.done_ns));
                }
                for e in entries {
                    self.stage
                        .entry(e.stage_id)
                        .or_default()
                        .record_ns(e.done_ns.saturating_sub(e.received_ns));
                }
            }
            (4, Payload::TowerFix(f)) => {
                let status = match f.status {
                    FixStatus::Valid => "valid",
                    FixStatus::NoTower => "no_tower",
                    FixStatus::Rejected => "rejected",
                };
                *self.fix_status.entry(status).or_default() += 1;
                if f.status == FixStatus::Valid {
                    self.fixes.push(FixSample {
                        pose: at(h, [f.x, f.y, f.z], [0.0, 0.0, f.yaw]),
                        tower_id: f.tower_id,
                        tower: f.tower_position,
                    });
                }
            }
            _ => return Err(StageError::BadInput("unexpected message kind".into())),
        }
        Ok(())
    }

    fn stop(&mut self) {
        if let Err(e) = self.write() {
            eprintln!(
                "eval: cannot write results into {}: {e}",
                self.out.display()
            );
        }
    }
}

impl Eval {
    fn pairs(&self, est: &BTreeMap<u64, Stamped>) -> Vec<(Stamped, Stamped)> {
        est.iter()
            .filter_map(|(seq, e)| self.truth.get(seq).map(|t| (*e, *t)))
            .collect()
    }

    fn write(&mut self) -> std::io::Result<()> {
        std::fs::create_dir_all(&self.out)?;
        let values = |m: &BTreeMap<u64, Stamped>| m.values().copied().collect::<Vec<_>>();
        tum::write(
            &self.out.join("stamped_groundtruth.txt"),
            &values(&self.truth),
        )?;
        tum::write(
            &self.out.join("stamped_traj_estimate.txt"),
            &values(&self.estimate),
        )?;
        tum::write(
            &self.out.join("stamped_gps_only.txt"),
            &values(&self.gps_only),
        )?;
        let flight = Flight {
            truth: values(&self.truth),
            fused: self.pairs(&self.estimate),
            gps_only: self.pairs(&self.gps_only),
            fixes: std::mem::take(&mut self.fixes),
        };
        let errors = flight.errors();
        let (fused, gps) = (&errors.fused, &errors.gps_only);
        let duration = match (self.truth.values().next(), self.truth.values().last()) {
            (Some(a), Some(b)) if b.t > a.t => b.t - a.t,
            _ => f64::NAN,
        };
        let mut summary = serde_json::json!({
            "samples": fused.horizontal_m.count,
            "duration_s": duration,
            "ate_fused_m": fused.horizontal_m.rmse,
            "ate_gps_m": gps.horizontal_m.rmse,
            "ate_fused": fused.horizontal_m,
            "ate_gps": gps.horizontal_m,
            "heading_rmse_fused_deg": fused.heading_deg.rmse,
            "heading_rmse_compass_deg": gps.heading_deg.rmse,
            "fix_rate_hz": self.fixes_used as f64 / duration,
            "fix_error_m": errors.fixes.horizontal_m.rmse,
            "fix_heading_error_deg": errors.fixes.heading_deg.rmse,
            "fix_status": self.fix_status,
            "errors": errors,
            "fixes_used": self.fixes_used,
            "fixes_rejected": self.fixes_rejected,
            "gps_rejected": self.gps_rejected,
            "compass_rejected": self.compass_rejected,
            "gps_reacquired": self.gps_reacquired,
            "compass_reacquired": self.compass_reacquired,
        });
        let [p50, p99] = p50_p99_ms(&self.e2e);
        summary["latency_e2e_p50_ms"] = p50.into();
        summary["latency_e2e_p99_ms"] = p99.into();
        summary["latency_e2e_max_ms"] = (self.e2e.max_us() / 1e3).into();
        summary["latency_e2e_samples"] = self.e2e.len().into();
        let names: Vec<String> = std::env::var(ENV_STAGE_NAMES)
            .unwrap_or_default()
            .split(',')
            .map(str::to_owned)
            .collect();
        for (id, v) in &self.stage {
            let name = names
                .get(*id as usize)
                .cloned()
                .unwrap_or_else(|| format!("stage{id}"));
            let [p50, p99] = p50_p99_ms(v);
            summary[format!("latency_{name}_p50_ms")] = p50.into();
            summary[format!("latency_{name}_p99_ms")] = p99.into();
        }
        match flight.plot(&self.out, &errors) {
            Ok(files) => {
                summary["plots"] = files
                    .iter()
                    .map(|f| f.display().to_string())
                    .collect::<Vec<_>>()
                    .into()
            }
            Err(e) => eprintln!("eval: no plots: {e}"),
        }
        std::fs::write(
            self.out.join("summary.json"),
            serde_json::to_string_pretty(&summary)? + "\n",
        )
    }
}

fn main() -> ExitCode {
    run_main::<Eval>("eval")
}
