//! The real-towers table: every tower of `$PYLONLOC_DATA/real_towers` with its
//! conductors, seen from the standard views moved clear of it (`eval::real_scene::clear_views`),
//! against a model cut from the tower's own survey by `model from-scan`, one
//! made of every other point, one of the side facing east only, and the every
//! other point model against a scene of the other half of the points only (no
//! scene point is then a model point, as in a flight); and every TS40K crop
//! against its support's model.
//! Prints a Markdown table and writes it to `docs/real_towers.md`.
//!
//!     cargo bench --bench real_towers

use std::fmt::Write as _;
use std::path::Path;

use pylonloc_common::eval::real_scene::{
    clear_views, every_other, load_real_tower, load_ts40k, one_side, real_tower_names, run_view,
    seen_centre, single_tower_map, standard_views, ts40k_files, ViewOutcome, TS40K_SUPPORT,
};
use pylonloc_common::perception::model::FROM_SCAN_POINTS;
use pylonloc_common::perception::model::{model_from_cloud, to_points, FromScanParams, Half};
use pylonloc_common::perception::perceive::PerceiveParams;
use pylonloc_common::perception::tower_map::TowerModel;

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn p90(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[(v.len() * 9 / 10).min(v.len() - 1)]
}

fn max(v: &[f64]) -> f64 {
    v.iter().copied().fold(f64::NAN, f64::max)
}

/// `median / max` to `digits` decimals, `-` when there is nothing to sum up.
fn median_and_max(v: &[f64], digits: usize) -> String {
    if v.is_empty() {
        return "-".into();
    }
    format!("{:.digits$} / {:.digits$}", median(v.to_vec()), max(v))
}

/// Views that gave exactly one accepted candidate and a fix, and the errors.
fn summary(outcomes: &[ViewOutcome]) -> (usize, usize, Vec<f64>, Vec<f64>) {
    let one = outcomes.iter().filter(|o| o.accepted == 1).count();
    let fixed: Vec<&ViewOutcome> = outcomes.iter().filter(|o| o.report.fix.is_some()).collect();
    let pos = fixed.iter().filter_map(|o| o.position_error_m).collect();
    let hdg = fixed.iter().filter_map(|o| o.heading_error_deg).collect();
    (one, fixed.len(), pos, hdg)
}

fn main() {
    let data = pylonloc_common::sim::scenario::data_dir();
    let dir = data.join("real_towers");
    if !dir.is_dir() {
        eprintln!("skipped: {} not found (set PYLONLOC_DATA)", dir.display());
        return;
    }
    // PYLONLOC_SET="icp.fit.icp.metric=point_to_point;..." tries other parameters.
    let mut table = toml::Table::try_from(PerceiveParams::default()).expect("parameters");
    for set in std::env::var("PYLONLOC_SET")
        .unwrap_or_default()
        .split(';')
        .filter(|s| !s.is_empty())
    {
        pylonloc_common::sim::apply_override(&mut table, set).expect("PYLONLOC_SET");
    }
    let params: PerceiveParams = table.try_into().expect("parameters");
    let verbose = std::env::var_os("PYLONLOC_VERBOSE").is_some();
    let mut rows = String::new();
    writeln!(
        rows,
        "| tower | height m | arms and head at m | points | lines | symmetry | model | one candidate | fixes | fix error m (median / max) | heading error deg (median / max) |"
    )
    .unwrap();
    writeln!(rows, "|---|---|---|---|---|---|---|---|---|---|---|").unwrap();
    let only = std::env::var("PYLONLOC_TOWER").ok();
    let mut all = (0, 0, 0, Vec::new(), Vec::new());
    for name in real_tower_names(&dir) {
        if only.as_ref().is_some_and(|o| *o != name) {
            continue;
        }
        let tower = match load_real_tower(&dir, &name) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("{e}");
                continue;
            }
        };
        let lines: &[[f32; 3]] = if std::env::var_os("PYLONLOC_NO_LINES").is_some() {
            &[]
        } else {
            &tower.lines
        };
        let scene: Vec<[f32; 3]> = tower.tower.iter().chain(lines).copied().collect();
        // The survey names no tower types: where each reaches out tells them apart.
        let arms = tower
            .arm_levels()
            .iter()
            .map(|&(lo, hi)| {
                if lo == hi {
                    format!("{lo}")
                } else {
                    format!("{lo}-{hi}")
                }
            })
            .collect::<Vec<_>>()
            .join(", ");
        let from_scan = model_from_cloud(
            &to_points(&scene),
            &FromScanParams {
                level: false,
                points: FROM_SCAN_POINTS,
                cut_conductors: true,
            },
        )
        .expect("a model from the survey");
        let views = clear_views(&scene, standard_views(tower.height_m() as f64));
        let others: Vec<[f32; 3]> = Half::Odd
            .of(&tower.tower)
            .into_iter()
            .chain(lines.iter().copied())
            .collect();
        // Each model, and the rows it makes: (label, scene) flown against it.
        let models = [
            (
                from_scan.points,
                from_scan.origin.map(f64::from),
                vec![("from-scan", &scene)],
            ),
            (
                to_points(&every_other(&tower.tower)),
                [0.0; 3],
                vec![
                    ("every other point", &scene),
                    ("every other point, scene of the others", &others),
                ],
            ),
            (
                to_points(&one_side(&tower.tower, 0.0)),
                [0.0; 3],
                vec![("the side facing east", &scene)],
            ),
        ];
        for (points, model_at, runs) in models {
            let model = TowerModel::new(runs[0].0, &points, None).expect("a model");
            let symmetry = model.symmetry;
            if verbose {
                eprintln!(
                    "{name} {}: {} points, spacing {:.3} m, height {:.1} m, reach {:.1} m",
                    runs[0].0,
                    model.points.len(),
                    model.spacing_m,
                    model.height_m,
                    model.radius_m
                );
            }
            let mut map = single_tower_map(model);
            for (label, scene) in runs {
                let outcomes: Vec<ViewOutcome> = views
                    .iter()
                    .map(|v| run_view(scene, v, &mut map, model_at, &params))
                    .collect();
                if verbose {
                    for o in &outcomes {
                        eprintln!(
                            "{name} {label} yaw {} sensor {:?}: accepted {} fix {:?} m {:?} deg; {}",
                            o.view.tower_yaw_deg,
                            o.view.sensor.map(|v| v.round()),
                            o.accepted,
                            o.position_error_m,
                            o.heading_error_deg,
                            serde_json::to_string(&o.report.candidates).unwrap_or_default()
                        );
                    }
                }
                let (one, fixed, pos, hdg) = summary(&outcomes);
                all.0 += outcomes.len();
                all.1 += one;
                all.2 += fixed;
                all.3.extend(&pos);
                all.4.extend(&hdg);
                writeln!(
                    rows,
                    "| {name} | {:.1} | {arms} | {} | {} | {symmetry} | {label} | {one}/{n} | {fixed}/{n} | {} | {} |",
                    tower.height_m(),
                    tower.tower.len(),
                    tower.lines.len(),
                    median_and_max(&pos, 3),
                    median_and_max(&hdg, 2),
                    n = outcomes.len(),
                )
                .unwrap();
            }
        }
    }
    println!("{rows}");
    let ts = data.join("ts40k_samples");
    let mut ts_table = String::new();
    if ts.is_dir() {
        writeln!(
            ts_table,
            "| sample | support points | accepted candidates | the support among them (centroid within 1 m) | fixes | position error m | heading error |"
        )
        .unwrap();
        writeln!(ts_table, "|---|---|---|---|---|---|---|").unwrap();
        let files = ts40k_files(&ts);
        for f in files {
            let crop = load_ts40k(&f).expect("a TS40K sample");
            let support = crop.of_class(TS40K_SUPPORT);
            let model = TowerModel::new("support", &to_points(&support), None).expect("a model");
            let views = clear_views(&crop.points, standard_views(20.0).into_iter().take(2));
            let mut map = single_tower_map(model);
            for v in &views {
                let o = run_view(&crop.points, v, &mut map, [0.0; 3], &params);
                // The support's centroid as the sensor sees it.
                let [sx, sy] = seen_centre(&support, v);
                let support_accepted = o.accepted_near([sx, sy], 1.0);
                writeln!(
                    ts_table,
                    "| {} | {} | {} | {} | {} | {} | {} |",
                    f.file_stem().unwrap_or_default().to_string_lossy(),
                    support.len(),
                    o.accepted,
                    support_accepted,
                    o.report.fix.is_some() as u8,
                    o.position_error_m.map_or("-".into(), |e| format!("{e:.3}")),
                    o.heading_error_deg
                        .map_or("unknown".into(), |e| format!("{e:.2} deg")),
                )
                .unwrap();
                if verbose {
                    eprintln!(
                        "{:?}: support seen at ({sx:.2}, {sy:.2}): {}",
                        f.file_stem(),
                        serde_json::to_string(&o.report.candidates).unwrap_or_default()
                    );
                }
            }
        }
        println!("{ts_table}");
    }
    eprintln!(
        "all towers: {} views, {} one candidate, {} fixes; fix error median {:.3} m, p90 {:.3}, max {:.3}; heading max {:.2} deg",
        all.0, all.1, all.2, median(all.3.clone()), p90(all.3.clone()), max(&all.3), max(&all.4)
    );
    let experiment = ["PYLONLOC_SET", "PYLONLOC_TOWER", "PYLONLOC_NO_LINES"]
        .iter()
        .any(|v| std::env::var_os(v).is_some());
    if experiment {
        return;
    }
    let doc = format!(
        "# Real towers\n\nMade by `cargo bench --bench real_towers` from `$PYLONLOC_DATA/real_towers` \
         (Drones 2024, 8, 241) and `ts40k_samples` (TS40K); see `eval/real_scene.rs` for the views. \
         The survey names no tower types; \"arms and head at\" gives the heights where each tower reaches \
         out from its body (`RealTower::arm_levels`): one tall run is a head wider than the waist \
         (as on the cat-head 004), three arm levels and a peak are a double circuit's (001). \
         The scene holds every point of the tower and its conductors, so half of it are the \
         every-other-point model's own points; \"scene of the others\" flies that model against the \
         other half only, where no scene point is a model point (a point of one half lies 0.2 m, median, from the nearest of the other, \
         and the halves are offset by 3 mm on average): fixes then turn by up to 2 deg. \
         The model of the side facing east lacks the scene's other half, which the scene-to-model \
         fitness holds against it: its fixes pass by how much of the model the scene explains \
         (`perception/explained.rs`), and are refined with one pair per model point, so the \
         scene's points beyond the model's edge do not pull it across.\n\n{rows}\n{ts_table}"
    );
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/real_towers.md");
    if let Err(e) = std::fs::write(&out, doc) {
        eprintln!("{}: {e}", out.display());
    }
}
