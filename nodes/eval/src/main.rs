//! The eval stage (the only one that reads ground truth): the estimate, the
//! GPS-only baseline and the truth to TUM files, and the accuracy and latency
//! figures of the run into `summary.json` in the results folder.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use pylonloc_common::eval::flight::{FixSample, Flight, Paired};
use pylonloc_common::eval::metrics::{nees_2d, Consistency};
use pylonloc_common::eval::spill::{row_stamped, stamped_row, Spill};
use pylonloc_common::eval::tum::{self, Stamped, TumWriter};
use pylonloc_common::msg::{FixStatus, Header, MsgKind};
use pylonloc_common::runtime::{
    results_dir, run_main, stage_names, Input, Outputs, Payload, Percentiles, PortSpec, Stage,
    StageError,
};

#[derive(Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
struct Params {
    /// Where the files go; empty: the run's results folder.
    out: PathBuf,
}

/// How far apart (in sequence numbers, 10 ms each) an estimate and the truth sample
/// of the same instant may arrive and still be paired.
const WINDOW: u64 = 1000;

/// One estimate's trajectory: its TUM file as it comes, and its pairs with the
/// truth (and its horizontal covariance) on disk until the end, so the stage's
/// memory does not grow with the flight.
struct Track {
    tum: TumWriter,
    /// Estimate (7), truth (7), covariance xx, xy, yy.
    pairs: Spill<17>,
    /// Poses (and covariances) whose truth sample has not come yet.
    waiting: BTreeMap<u64, (Stamped, [f64; 3])>,
}

impl Track {
    fn create(dir: &std::path::Path, name: &str) -> std::io::Result<Self> {
        Ok(Self {
            tum: TumWriter::create(&dir.join(format!("stamped_{name}.txt")))?,
            pairs: Spill::create(&dir.join(format!(".eval-{name}.pairs")))?,
            waiting: BTreeMap::new(),
        })
    }

    fn pair(&mut self, e: &Stamped, cov: [f64; 3], t: &Stamped) -> std::io::Result<()> {
        let (e, t) = (stamped_row(e), stamped_row(t));
        self.pairs.push(std::array::from_fn(|i| match i {
            0..7 => e[i],
            7..14 => t[i - 7],
            _ => cov[i - 14],
        }))
    }

    /// The pairs in time order, and how consistent the covariance was with them.
    fn finish(mut self) -> std::io::Result<(Vec<Paired>, Consistency)> {
        self.tum.flush()?;
        let mut rows = self.pairs.read_all()?;
        rows.sort_by(|a, b| a[0].total_cmp(&b[0]));
        let nees: Vec<f64> = rows
            .iter()
            .map(|r| nees_2d([r[1] - r[8], r[2] - r[9]], [r[14], r[15], r[16]]))
            .collect();
        let pairs = rows
            .iter()
            .map(|r| (row_stamped(&r[..7]), row_stamped(&r[7..14])))
            .collect();
        Ok((pairs, Consistency::of(&nees)))
    }
}

struct Files {
    fused: Track,
    gps_only: Track,
    truth_tum: TumWriter,
    truth: Spill<7>,
    /// Pose, tower id, tower position.
    fixes: Spill<11>,
    /// Per scan and stage of its trace: the wait before the stage took the message,
    /// the time in the stage, and the time since the scan's publication.
    latency: BufWriter<std::fs::File>,
}

impl Files {
    fn create(dir: &std::path::Path) -> std::io::Result<Self> {
        std::fs::create_dir_all(dir)?;
        Ok(Self {
            fused: Track::create(dir, "traj_estimate")?,
            gps_only: Track::create(dir, "gps_only")?,
            truth_tum: TumWriter::create(&dir.join("stamped_groundtruth.txt"))?,
            truth: Spill::create(&dir.join(".eval-truth.poses"))?,
            fixes: Spill::create(&dir.join(".eval-fixes.poses"))?,
            latency: {
                let mut w = BufWriter::new(std::fs::File::create(dir.join("latency.csv"))?);
                writeln!(w, "seq,stage,wait_ms,in_stage_ms,since_publication_ms")?;
                w
            },
        })
    }
}

#[derive(Default)]
struct Eval {
    out: PathBuf,
    /// Opened with the first message, so a configuration check writes nothing.
    files: Option<Files>,
    /// The latest truth samples, for estimates still to come.
    recent_truth: BTreeMap<u64, Stamped>,
    truth_span: Option<(f64, f64)>,
    /// Scans by the status of their fix message, and "rejected": all the gates'.
    fix_status: BTreeMap<&'static str, u32>,
    fixes_used: u32,
    fixes_rejected: u32,
    gps_rejected: u32,
    compass_rejected: u32,
    gps_reacquired: u32,
    compass_reacquired: u32,
    e2e: Percentiles,
    stage: BTreeMap<u32, Percentiles>,
    /// Of the launch file's stages, by stage id.
    names: Vec<String>,
}

fn stage_name(names: &[String], id: u32) -> Cow<'_, str> {
    names.get(id as usize).map_or_else(
        || Cow::Owned(format!("stage{id}")),
        |n| Cow::Borrowed(n.as_str()),
    )
}

/// The result files, created in `out` on first use. A function of the two fields,
/// not of the stage, so a caller can hold them and read the stage's other fields.
fn opened<'a>(files: &'a mut Option<Files>, out: &Path) -> std::io::Result<&'a mut Files> {
    if files.is_none() {
        *files = Some(Files::create(out)?);
    }
    Ok(files.as_mut().expect("just created"))
}

fn at(h: &Header, p: [f64; 3], rpy: [f64; 3]) -> Stamped {
    Stamped {
        t: h.stamp_ns as f64 * 1e-9,
        p,
        rpy,
    }
}

fn forget_before<T>(map: &mut BTreeMap<u64, T>, seq: u64) {
    while map.first_key_value().is_some_and(|(k, _)| *k < seq) {
        map.pop_first();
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
            results_dir().unwrap_or_else(|| PathBuf::from("."))
        } else {
            params.out
        };
        Ok(Self {
            out,
            names: stage_names(),
            ..Default::default()
        })
    }

    fn warn_when_silent(&self, port: usize) -> bool {
        // Lockstep markers and tower fixes may rightly be absent (no icp stage).
        port < 3
    }

    fn process(&mut self, input: Input<'_>, _out: &mut Outputs<'_>) -> Result<(), StageError> {
        let h = input.header;
        let dir = self.out.display().to_string();
        let written = |e: std::io::Error| StageError::BadInput(format!("writing into {dir}: {e}"));
        match (input.port, input.payload) {
            (0 | 1, Payload::Estimate(e)) => {
                let s = at(h, [e.x, e.y, e.z], [0.0, 0.0, e.heading]);
                let c = &e.pose_covariance;
                let cov = [c[0], c[1], c[7]];
                if input.port == 0 {
                    self.fixes_used = e.fixes_used;
                    self.fixes_rejected = e.fixes_rejected;
                    self.gps_rejected = e.gps_rejected;
                    self.compass_rejected = e.compass_rejected;
                    self.gps_reacquired = e.gps_reacquired;
                    self.compass_reacquired = e.compass_reacquired;
                }
                let truth = self.recent_truth.get(&h.seq).copied();
                let files = self.files().map_err(written)?;
                let track = if input.port == 0 {
                    &mut files.fused
                } else {
                    &mut files.gps_only
                };
                track.tum.push(&s).map_err(written)?;
                match truth {
                    Some(t) => track.pair(&s, cov, &t).map_err(written)?,
                    None => {
                        track.waiting.insert(h.seq, (s, cov));
                    }
                }
            }
            (2, Payload::GroundTruth(g)) => {
                let t = at(h, [g.x, g.y, g.z], [g.roll, g.pitch, g.yaw]);
                self.truth_span = Some(
                    self.truth_span
                        .map_or((t.t, t.t), |(a, b)| (a.min(t.t), b.max(t.t))),
                );
                self.recent_truth.insert(h.seq, t);
                let old = h.seq.saturating_sub(WINDOW);
                forget_before(&mut self.recent_truth, old);
                let files = self.files().map_err(written)?;
                files.truth_tum.push(&t).map_err(written)?;
                files.truth.push(stamped_row(&t)).map_err(written)?;
                for track in [&mut files.fused, &mut files.gps_only] {
                    if let Some((e, cov)) = track.waiting.remove(&h.seq) {
                        track.pair(&e, cov, &t).map_err(written)?;
                    }
                    // Older poses will not see their truth sample any more.
                    forget_before(&mut track.waiting, old);
                }
            }
            (3, Payload::Estimate(_)) => {
                let entries = h.trace.entries();
                if let (Some(first), Some(last)) = (entries.first(), entries.last()) {
                    self.e2e
                        .record_ns(last.done_ns.saturating_sub(first.done_ns));
                    let ms = |ns: u64| ns as f64 * 1e-6;
                    let latency = &mut opened(&mut self.files, &self.out).map_err(written)?.latency;
                    let mut previous = first.done_ns;
                    for e in &entries[1..] {
                        writeln!(
                            latency,
                            "{},{},{:.3},{:.3},{:.3}",
                            h.seq,
                            stage_name(&self.names, e.stage_id),
                            ms(e.received_ns.saturating_sub(previous)),
                            ms(e.done_ns.saturating_sub(e.received_ns)),
                            ms(e.done_ns.saturating_sub(first.done_ns))
                        )
                        .map_err(written)?;
                        previous = e.done_ns;
                    }
                }
                for e in entries {
                    self.stage
                        .entry(e.stage_id)
                        .or_default()
                        .record_ns(e.done_ns.saturating_sub(e.received_ns));
                }
            }
            (4, Payload::TowerFix(f)) => {
                *self.fix_status.entry(f.status.as_str()).or_default() += 1;
                if f.status.rejected() {
                    *self.fix_status.entry("rejected").or_default() += 1;
                }
                if f.status == FixStatus::Valid {
                    let pose = stamped_row(&at(h, [f.x, f.y, f.z], [0.0, 0.0, f.yaw]));
                    let [tx, ty, tz] = f.tower_position;
                    let row = [
                        pose[0],
                        pose[1],
                        pose[2],
                        pose[3],
                        pose[4],
                        pose[5],
                        pose[6],
                        f.tower_id as f64,
                        tx,
                        ty,
                        tz,
                    ];
                    self.files()
                        .map_err(written)?
                        .fixes
                        .push(row)
                        .map_err(written)?;
                }
            }
            _ => return Err(StageError::BadInput("unexpected message kind".into())),
        }
        Ok(())
    }

    fn stop(&mut self) {
        if let Err(e) = self.write() {
            tracing::error!("cannot write results into {}: {e}", self.out.display());
        }
    }
}

impl Eval {
    fn files(&mut self) -> std::io::Result<&mut Files> {
        opened(&mut self.files, &self.out)
    }

    fn write(&mut self) -> std::io::Result<()> {
        self.files()?;
        let mut files = self.files.take().expect("created above");
        files.truth_tum.flush()?;
        files.latency.flush()?;
        let mut truth: Vec<Stamped> = files
            .truth
            .read_all()?
            .iter()
            .map(|r| row_stamped(r))
            .collect();
        truth.sort_by(|a, b| a.t.total_cmp(&b.t));
        let fixes = files
            .fixes
            .read_all()?
            .iter()
            .map(|r| FixSample {
                pose: row_stamped(&r[..7]),
                tower_id: r[7] as u32,
                tower: [r[8], r[9], r[10]],
            })
            .collect();
        let (fused, fused_consistency) = files.fused.finish()?;
        let (gps_only, gps_consistency) = files.gps_only.finish()?;
        let flight = Flight {
            truth,
            fused,
            gps_only,
            fixes,
        };
        // The valid fixes as evo reads them, to set beside the truth.
        tum::write(&self.out.join("stamped_fixes.txt"), &flight.fix_poses())?;
        let errors = flight.errors();
        let (fused, gps) = (&errors.fused, &errors.gps_only);
        let duration = match self.truth_span {
            Some((a, b)) if b > a => b - a,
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
            "heading_max_fused_deg": fused.heading_deg.max,
            "heading_max_once_localised_deg": errors.heading_hold.max_once_localised_deg,
            "longest_fix_gap_s": errors.heading_hold.longest_fix_gap_s,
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
            "consistency_fused": fused_consistency,
            "consistency_gps": gps_consistency,
        });
        let [p50, p99] = p50_p99_ms(&self.e2e);
        summary["latency_e2e_p50_ms"] = p50.into();
        summary["latency_e2e_p99_ms"] = p99.into();
        summary["latency_e2e_max_ms"] = (self.e2e.max_us() / 1e3).into();
        summary["latency_e2e_samples"] = self.e2e.len().into();
        for (id, v) in &self.stage {
            let name = stage_name(&self.names, *id);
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
            Err(e) => tracing::warn!("no plots: {e}"),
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
