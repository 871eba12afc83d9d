//! The filter step of the method, wired from its parts: body crop (sensor frame,
//! non-finite points dropped), untilt, voxel grid, ground removal.

use super::crop::{remove_body_into, BodyBox};
use super::ground::{remove_ground_with, GroundParams, GroundScratch};
use super::level::Untilt;
use super::preallocated;
use super::voxel::{voxel_downsample_into, VoxelParams, VoxelScratch};
use crate::invalid::Invalid;
use crate::msg::PointXYZI;

#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilterParams {
    pub body: BodyBox,
    pub voxel: VoxelParams,
    pub ground: GroundParams,
    /// Skip ground removal (e.g. for a scan of a model on a table).
    pub keep_ground: bool,
}

impl FilterParams {
    pub fn validate(&self) -> Result<(), Invalid> {
        self.body.validate().map_err(|e| e.under("body"))?;
        self.voxel.validate().map_err(|e| e.under("voxel"))?;
        self.ground.validate().map_err(|e| e.under("ground"))
    }
}

/// Points left after each step, for logs, `pylonloc perceive` and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct FilterReport {
    pub input: usize,
    pub non_finite: usize,
    pub after_body: usize,
    pub after_voxel: usize,
    pub ground_planes: usize,
    pub after_ground: usize,
}

/// Buffers reused from scan to scan.
#[derive(Debug, Default)]
pub struct FilterScratch {
    cropped: Vec<PointXYZI>,
    voxels: Vec<PointXYZI>,
    grid: VoxelScratch,
    ground: GroundScratch,
}

impl FilterScratch {
    /// Allocates and touches every buffer for scans of up to `points` points: a
    /// stage takes its memory at start, so its heap stays flat and no scan pays
    /// for page faults, however the scans grow during a flight.
    pub fn with_capacity(points: usize, params: &FilterParams) -> Self {
        Self {
            cropped: preallocated(points, PointXYZI::default()),
            voxels: preallocated(points, PointXYZI::default()),
            grid: VoxelScratch::with_capacity(points),
            ground: GroundScratch::with_capacity(points, params.ground.max_planes),
        }
    }
}

/// Filters one scan (sensor frame, tilted by `roll`/`pitch`) into `out`, in the
/// untilted sensor frame.
pub fn filter_scan(
    points: &[PointXYZI],
    roll: f64,
    pitch: f64,
    params: &FilterParams,
    scratch: &mut FilterScratch,
    out: &mut Vec<PointXYZI>,
) -> FilterReport {
    let mut report = FilterReport {
        input: points.len(),
        ..Default::default()
    };
    // The body box is fixed to the sensor, so crop before levelling.
    let untilt = Untilt::new(roll, pitch);
    report.non_finite = remove_body_into(
        points,
        &params.body,
        |p| untilt.apply(p),
        &mut scratch.cropped,
    );
    report.after_body = scratch.cropped.len();
    voxel_downsample_into(
        &scratch.cropped,
        &params.voxel,
        &mut scratch.grid,
        &mut scratch.voxels,
    );
    report.after_voxel = scratch.voxels.len();
    if params.keep_ground {
        out.clear();
        out.extend_from_slice(&scratch.voxels);
    } else {
        remove_ground_with(&scratch.voxels, &params.ground, &mut scratch.ground, out);
        report.ground_planes = scratch.ground.planes.len();
    }
    report.after_ground = out.len();
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_pass_and_a_bad_value_is_named_by_its_key() {
        assert_eq!(FilterParams::default().validate(), Ok(()));
        let refused = |edit: fn(&mut FilterParams)| {
            let mut p = FilterParams::default();
            edit(&mut p);
            p.validate().unwrap_err().to_string()
        };
        let e = refused(|p| p.voxel.leaf_m = f32::NAN);
        assert!(e.contains("voxel.leaf_m") && e.contains("NaN"), "{e}");
        let e = refused(|p| p.ground.max_tilt_deg = 120.0);
        assert!(
            e.contains("ground.max_tilt_deg") && e.contains("120"),
            "{e}"
        );
        let e = refused(|p| p.body.max[2] = -1.0);
        assert!(e.contains("body.max[2]") && e.contains("min[2]"), "{e}");
        let e = refused(|p| p.body.min[0] = f32::INFINITY);
        assert!(e.contains("body.min[0]"), "{e}");
    }
}
