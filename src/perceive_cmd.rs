//! `pylonloc perceive`: filter -> segment -> icp on one point-cloud file, as JSON.

use std::path::Path;

use pylonloc_common::io::cloud;
use pylonloc_common::msg::Pose;
use pylonloc_common::perception::model::to_points;
use pylonloc_common::perception::perceive::{perceive, PerceiveParams};
use pylonloc_common::perception::tower_localizer::TowerLocalizer;
use pylonloc_common::perception::tower_map::{MapTower, TowerMap, TowerModel};
use pylonloc_common::sim::apply_override;

pub struct Args<'a> {
    pub scan: &'a Path,
    pub map: Option<&'a Path>,
    pub model: Option<&'a Path>,
    pub tower: Option<&'a str>,
    pub set: &'a [String],
}

/// Parameters: the defaults with `--set filter.x=..`, `segment.x=..`, `icp.x=..`.
fn params(set: &[String]) -> Result<PerceiveParams, String> {
    let mut table = toml::Table::try_from(PerceiveParams::default()).map_err(|e| e.to_string())?;
    for s in set {
        apply_override(&mut table, s).map_err(|e| format!("--set {s}: {e}"))?;
    }
    let params: PerceiveParams = table
        .try_into()
        .map_err(|e: toml::de::Error| format!("--set: {}", e.message()))?;
    params
        .validate()
        .map_err(|e| format!("--set: invalid parameter {e}"))?;
    Ok(params)
}

/// `X,Y,YAW_DEG` of a single tower.
fn tower_arg(s: &str) -> Result<MapTower, String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("--tower {s}: expected X,Y,YAW_DEG"))?;
    match v.as_slice() {
        [x, y, yaw] => Ok(MapTower {
            id: 1,
            position: [*x, *y, 0.0],
            yaw: yaw.to_radians(),
            model: 0,
        }),
        _ => Err(format!("--tower {s}: expected X,Y,YAW_DEG")),
    }
}

pub fn run(args: Args<'_>) -> Result<String, String> {
    let params = params(args.set)?;
    // A scan from `pylonloc scan` says which scenario it came from: its map.
    let origin = (args.map.is_none() && args.model.is_none())
        .then(|| crate::scan_cmd::origin_of(args.scan))
        .flatten();
    let map_file = args.map.or(origin.as_ref().map(|o| o.scenario.as_path()));
    let map = match (map_file, args.model) {
        (Some(map), None) => TowerMap::load(map).map_err(|e| e.to_string())?,
        (None, Some(model)) => {
            let tower = tower_arg(args.tower.unwrap_or("0,0,0"))?;
            let m = TowerModel::load("model", model, None, [0.0; 3], None).map_err(|e| e.to_string())?;
            TowerMap {
                models: vec![m],
                towers: vec![tower],
            }
        }
        _ => {
            return Err(format!(
                "give either --map FILE or --model FILE [--tower X,Y,YAW_DEG] ({} does not name its flight's map: {} is not there)",
                args.scan.display(),
                crate::scan_cmd::origin_file(args.scan).display()
            ))
        }
    };
    let file = cloud::read(args.scan).map_err(|e| e.to_string())?;
    let pose = file.viewpoint.map_or(Pose::default(), |vp| vp.pose());
    let points = to_points(&file.points);
    let mut localizer = TowerLocalizer::new(map, params.icp);
    let report = perceive(&points, &pose, &mut localizer, &params);
    let json = serde_json::json!({
        "file": args.scan.display().to_string(),
        "map": map_file.map(|m| m.display().to_string()),
        "prior": { "x": pose.x, "y": pose.y, "z": pose.z, "yaw": pose.yaw },
        "report": report,
    });
    serde_json::to_string_pretty(&json).map_err(|e| e.to_string())
}
