use core::fmt;
use core::str::FromStr;

/// The payload type of a topic. The launcher sizes services from it and
/// `pylonloc echo` opens a topic with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MsgKind {
    Cloud,
    /// Per-pixel sensor fields index-aligned with a cloud (`LidarReturn`).
    Returns,
    Odometry,
    Candidates,
    TowerFix,
    Estimate,
    GroundTruth,
    StageStats,
}

impl MsgKind {
    pub const ALL: [MsgKind; 8] = [
        MsgKind::Cloud,
        MsgKind::Returns,
        MsgKind::Candidates,
        MsgKind::Odometry,
        MsgKind::TowerFix,
        MsgKind::Estimate,
        MsgKind::GroundTruth,
        MsgKind::StageStats,
    ];

    pub fn name(self) -> &'static str {
        match self {
            MsgKind::Cloud => "cloud",
            MsgKind::Returns => "returns",
            MsgKind::Odometry => "odometry",
            MsgKind::Candidates => "candidates",
            MsgKind::TowerFix => "tower_fix",
            MsgKind::Estimate => "estimate",
            MsgKind::GroundTruth => "ground_truth",
            MsgKind::StageStats => "stage_stats",
        }
    }

    /// Kinds whose payload is a slice of points (sized by a topic's `capacity`).
    pub fn is_slice(self) -> bool {
        matches!(self, MsgKind::Cloud | MsgKind::Returns)
    }

    /// Bytes of the largest payload of this kind on a topic whose clouds hold at most
    /// `cloud_capacity` points.
    pub fn max_payload_bytes(self, cloud_capacity: usize) -> usize {
        use core::mem::size_of;
        match self {
            MsgKind::Cloud => cloud_capacity * size_of::<super::PointXYZI>(),
            MsgKind::Returns => cloud_capacity * size_of::<super::LidarReturn>(),
            MsgKind::Odometry => size_of::<super::Odometry>(),
            MsgKind::Candidates => size_of::<super::Candidates>(),
            MsgKind::TowerFix => size_of::<super::TowerFix>(),
            MsgKind::Estimate => size_of::<super::Estimate>(),
            MsgKind::GroundTruth => size_of::<super::GroundTruth>(),
            MsgKind::StageStats => size_of::<super::StageStats>(),
        }
    }
}

impl fmt::Display for MsgKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for MsgKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        MsgKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                let names: Vec<_> = MsgKind::ALL.iter().map(|k| k.name()).collect();
                format!(
                    "unknown message kind `{s}`, expected one of {}",
                    names.join(", ")
                )
            })
    }
}
