use iceoryx2::prelude::ZeroCopySend;

/// Whether a tower fix message carries a fix, and if not, why: nothing of the
/// map was seen, or the largest candidate of a map tower failed a gate
/// (`perception::localize::Rejection`), so that a run's summary can say which
/// gate holds the fix rate down.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("pylonloc::FixStatus")]
#[repr(C)]
#[serde(rename_all = "snake_case")]
pub enum FixStatus {
    /// A fix that passed every gate.
    Valid,
    /// No candidate of this scan was a map tower.
    #[default]
    NoTower,
    /// The candidate had too few points to align.
    TooFewPoints,
    /// Its fit left the model's points too far (mean squared distance).
    Fitness,
    /// Too few of its points lay near the model.
    Inliers,
    /// The fix lay too far from the prior.
    Jump,
    /// The fit left its position too uncertain.
    Unconstrained,
}

impl FixStatus {
    /// The name a summary counts it by (its serde name).
    pub fn as_str(self) -> &'static str {
        match self {
            FixStatus::Valid => "valid",
            FixStatus::NoTower => "no_tower",
            FixStatus::TooFewPoints => "too_few_points",
            FixStatus::Fitness => "fitness",
            FixStatus::Inliers => "inliers",
            FixStatus::Jump => "jump",
            FixStatus::Unconstrained => "unconstrained",
        }
    }

    /// Whether a map tower's candidate was there and a gate rejected it.
    pub fn rejected(self) -> bool {
        !matches!(self, FixStatus::Valid | FixStatus::NoTower)
    }
}

/// An absolute UAV position and heading from aligning a tower model to a scan.
/// The header carries the capture stamp of the scan the fix was computed from.
/// The icp stage sends at least one per scan: scans without a valid fix send one
/// whose `status` says why, so that downstream stages know the scan is done; only
/// `status == Valid` messages carry a position.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("pylonloc::TowerFix")]
#[repr(C)]
pub struct TowerFix {
    pub status: FixStatus,
    pub tower_id: u32,
    /// The surveyed position of that tower (the map's), world frame, m.
    pub tower_position: [f64; 3],
    pub converged: bool,
    pub iterations: u32,
    pub num_inliers: u32,
    /// UAV position in the world frame, m.
    pub x: f64,
    pub y: f64,
    pub z: f64,
    /// UAV heading in the world frame, rad.
    pub yaw: f64,
    /// Row-major covariance of (x, y, yaw).
    pub covariance: [f64; 9],
    /// PCL-style fitness: mean squared distance of inliers, m².
    pub fitness: f64,
    /// Share of the cluster's points within the correspondence radius of the model.
    pub inlier_fraction: f64,
    /// Candidate heading spacing from the model's symmetry, rad (pi for 2-fold);
    /// 0: the heading is unknown (a pole), the fix gives a position only.
    pub heading_ambiguity: f64,
}
