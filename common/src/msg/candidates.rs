use iceoryx2::prelude::ZeroCopySend;

/// Candidates reported per scan; more clusters than this are counted, not described.
pub const MAX_CANDIDATES: usize = 16;

/// Why the segment stage did not take a cluster for a tower.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, serde::Serialize)]
#[type_name("pylonloc::Verdict")]
#[repr(C)]
pub enum Verdict {
    #[default]
    Accepted,
    /// Main axis too far from vertical.
    Tilted,
    /// Vertical extent outside the tower's.
    WrongHeight,
    /// Horizontal extent larger than the tower's.
    TooWide,
}

impl Verdict {
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Accepted => "accepted",
            Verdict::Tilted => "main axis not vertical",
            Verdict::WrongHeight => "height unlike a tower",
            Verdict::TooWide => "wider than a tower",
        }
    }
}

/// One Euclidean cluster and its shape, in the frame of the cloud it came from.
/// Accepted clusters' points are `points[first..first + len]` of the cloud
/// published with the same seq; rejected ones are described but not shipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("pylonloc::Candidate")]
#[repr(C)]
pub struct Candidate {
    pub first: u32,
    pub len: u32,
    /// Points in the cluster (also for rejected ones).
    pub size: u32,
    pub verdict: Verdict,
    /// Where the tower stands: x, y the height-balanced centre of its core
    /// (`perception/axis.rs`, which a bush at its foot does not pull off), z the
    /// points' mean height.
    pub centroid: [f32; 3],
    pub min: [f32; 3],
    pub max: [f32; 3],
    /// Covariance eigenvalues, largest first, m².
    pub eigenvalues: [f32; 3],
    pub main_axis: [f32; 3],
    /// Angle of the main axis from vertical, rad.
    pub tilt_rad: f32,
}

/// The clusters of one scan, largest first.
#[derive(Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize)]
#[type_name("pylonloc::Candidates")]
#[repr(C)]
pub struct Candidates {
    pub count: u32,
    /// Clusters found, including those beyond `MAX_CANDIDATES`.
    pub clusters_found: u32,
    pub entries: [Candidate; MAX_CANDIDATES],
}

impl Candidates {
    pub fn as_slice(&self) -> &[Candidate] {
        &self.entries[..(self.count as usize).min(MAX_CANDIDATES)]
    }

    /// Appends a candidate; false (and only counted) when full.
    pub fn push(&mut self, c: Candidate) -> bool {
        self.clusters_found += 1;
        match self.entries.get_mut(self.count as usize) {
            Some(slot) => {
                *slot = c;
                self.count += 1;
                true
            }
            None => false,
        }
    }
}
