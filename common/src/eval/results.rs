//! What the eval stage keeps of a run, and the files it leaves in the results
//! folder: the estimate, the GPS-only baseline and the truth as TUM files, the
//! valid fixes, `latency.csv` (per scan and stage, from the trace headers), the
//! plots and `summary.json` with the accuracy and latency figures. Pairs and
//! poses wait on disk (`spill.rs`), so memory does not grow with the flight.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::flight::{FixSample, Flight, Paired};
use super::metrics::{nees_2d, Consistency};
use super::spill::{row_stamped, stamped_row, Spill};
use super::tum::{self, Stamped, TumWriter};
use crate::msg::{Estimate, FixStatus, GroundTruth, Header, TowerFix};
use crate::runtime::Percentiles;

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
    fn create(dir: &Path, name: &str) -> std::io::Result<Self> {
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
    fn create(dir: &Path) -> std::io::Result<Self> {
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

/// Which estimate an estimate message is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trajectory {
    Fused,
    GpsOnly,
}

/// A run's results as its messages come; [`RunResults::write`] at the end.
#[derive(Default)]
pub struct RunResults {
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

impl RunResults {
    /// Results into `out`, with the stages named as `names` (by stage id).
    pub fn new(out: PathBuf, names: Vec<String>) -> Self {
        Self {
            out,
            names,
            ..Default::default()
        }
    }

    pub fn out(&self) -> &Path {
        &self.out
    }

    fn files(&mut self) -> std::io::Result<&mut Files> {
        opened(&mut self.files, &self.out)
    }

    /// An estimate of the fused filter or of its GPS-only baseline.
    pub fn estimate(&mut self, which: Trajectory, h: &Header, e: &Estimate) -> std::io::Result<()> {
        let s = at(h, [e.x, e.y, e.z], [0.0, 0.0, e.heading]);
        let c = &e.pose_covariance;
        let cov = [c[0], c[1], c[7]];
        if which == Trajectory::Fused {
            self.fixes_used = e.fixes_used;
            self.fixes_rejected = e.fixes_rejected;
            self.gps_rejected = e.gps_rejected;
            self.compass_rejected = e.compass_rejected;
            self.gps_reacquired = e.gps_reacquired;
            self.compass_reacquired = e.compass_reacquired;
        }
        let truth = self.recent_truth.get(&h.seq).copied();
        let files = self.files()?;
        let track = match which {
            Trajectory::Fused => &mut files.fused,
            Trajectory::GpsOnly => &mut files.gps_only,
        };
        track.tum.push(&s)?;
        match truth {
            Some(t) => track.pair(&s, cov, &t)?,
            None => {
                track.waiting.insert(h.seq, (s, cov));
            }
        }
        Ok(())
    }

    /// A truth sample: paired with the estimates of its instant that wait for it.
    pub fn truth(&mut self, h: &Header, g: &GroundTruth) -> std::io::Result<()> {
        let t = at(h, [g.x, g.y, g.z], [g.roll, g.pitch, g.yaw]);
        self.truth_span = Some(
            self.truth_span
                .map_or((t.t, t.t), |(a, b)| (a.min(t.t), b.max(t.t))),
        );
        self.recent_truth.insert(h.seq, t);
        let old = h.seq.saturating_sub(WINDOW);
        forget_before(&mut self.recent_truth, old);
        let files = self.files()?;
        files.truth_tum.push(&t)?;
        files.truth.push(stamped_row(&t))?;
        for track in [&mut files.fused, &mut files.gps_only] {
            if let Some((e, cov)) = track.waiting.remove(&h.seq) {
                track.pair(&e, cov, &t)?;
            }
            // Older poses will not see their truth sample any more.
            forget_before(&mut track.waiting, old);
        }
        Ok(())
    }

    /// A scan's last message (fuse's `scan_done`): its trace gives the latency of
    /// the scan through every stage.
    pub fn scan_done(&mut self, h: &Header) -> std::io::Result<()> {
        let entries = h.trace.entries();
        if let (Some(first), Some(last)) = (entries.first(), entries.last()) {
            self.e2e
                .record_ns(last.done_ns.saturating_sub(first.done_ns));
            let ms = |ns: u64| ns as f64 * 1e-6;
            let latency = &mut opened(&mut self.files, &self.out)?.latency;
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
                )?;
                previous = e.done_ns;
            }
        }
        for e in entries {
            self.stage
                .entry(e.stage_id)
                .or_default()
                .record_ns(e.done_ns.saturating_sub(e.received_ns));
        }
        Ok(())
    }

    /// A scan's fix message: counted by its status, kept when valid.
    pub fn fix(&mut self, h: &Header, f: &TowerFix) -> std::io::Result<()> {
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
            self.files()?.fixes.push(row)?;
        }
        Ok(())
    }
    /// Everything still on disk read back, evaluated and written out.
    pub fn write(&mut self) -> std::io::Result<()> {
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
