//! The perception algorithms on real third-party data, against the values the
//! peers' own tests assert. Skips with a message when the data folder is absent.

use std::path::PathBuf;

use pylonloc_common::msg::PointXYZI;
use pylonloc_common::noise::Rng;
use pylonloc_common::perception::cluster::{euclidean_clusters, ClusterParams};
use pylonloc_common::perception::ground::{fit_plane, remove_ground_into, GroundParams};
use pylonloc_common::perception::pca::pca;
use pylonloc_common::perception::voxel::{voxel_downsample, VoxelParams};
use pylonloc_common::sim::scenario::data_dir;

/// `$PYLONLOC_DATA/<rel>`, or `None` (with the reason printed) when it is absent.
fn data(rel: &str) -> Option<PathBuf> {
    let path = data_dir().join(rel);
    if path.is_file() {
        Some(path)
    } else {
        eprintln!(
            "skipped: {} not found (set PYLONLOC_DATA to the shared data folder)",
            path.display()
        );
        None
    }
}

fn pcd(rel: &str) -> Option<Vec<PointXYZI>> {
    let path = data(rel)?;
    let xyz = pylonloc_common::io::pcd::read_xyz(&path).unwrap();
    Some(
        xyz.into_iter()
            .map(|[x, y, z]| PointXYZI::new(x, y, z, 0.0))
            .collect(),
    )
}

fn kitti(rel: &str) -> Option<Vec<PointXYZI>> {
    let bytes = std::fs::read(data(rel)?).unwrap();
    Some(
        bytes
            .chunks_exact(16)
            .map(|c| {
                let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
                PointXYZI::new(f(0), f(4), f(8), f(12))
            })
            .collect(),
    )
}

#[test]
fn voxel_grid_at_2_cm_on_bun0_gives_pcl_s_103_points() {
    let Some(bun0) = pcd("pcl/test/bun0.pcd") else {
        return;
    };
    assert_eq!(bun0.len(), 397);
    let out = voxel_downsample(
        &bun0,
        &VoxelParams {
            leaf_m: 0.02,
            min_points: 1,
        },
    );
    assert_eq!(out.len(), 103);
}

#[test]
fn ransac_finds_pcl_s_plane_in_sac_plane_test() {
    let Some(cloud) = pcd("pcl/test/sac_plane_test.pcd") else {
        return;
    };
    let mut rng = Rng::new(9);
    let (plane, inliers) = fit_plane(&cloud, 0.03, 1000, None, &mut rng).unwrap();
    assert!(inliers.len() > 2000, "{} inliers", inliers.len());
    // PCL's expected (a/d, b/d, c/d) = (-0.8964, -0.5868, -1.208) +- 0.1.
    let (a, b, c) = (
        plane.normal.x / plane.d,
        plane.normal.y / plane.d,
        plane.normal.z / plane.d,
    );
    for (got, want) in [(a, -0.8964), (b, -0.5868), (c, -1.208)] {
        assert!((got - want).abs() < 0.1, "({a}, {b}, {c})");
    }
}

#[test]
fn ground_removal_on_real_kitti_scans_keeps_poles_and_trees() {
    for scan in ["000000", "000003"] {
        let Some(points) = kitti(&format!("kitti_scans/data/{scan}.bin")) else {
            return;
        };
        let mut out = Vec::new();
        let report = remove_ground_into(
            &points,
            &GroundParams {
                inlier_m: 0.2,
                ..Default::default()
            },
            &mut out,
        );
        assert!(!report.planes.is_empty());
        // The HDL-64E is about 1.73 m above the road.
        let low = |v: &[PointXYZI]| v.iter().filter(|p| p.z < -1.5).count();
        let high = |v: &[PointXYZI]| v.iter().filter(|p| p.z > 0.5).count();
        let (low_before, low_after) = (low(&points), low(&out));
        assert!(
            low_after * 10 < low_before,
            "{scan}: ground left {low_after} of {low_before}"
        );
        assert!(
            high(&out) * 100 >= high(&points) * 97,
            "{scan}: tall things removed: {} of {}",
            high(&out),
            high(&points)
        );
        eprintln!(
            "{scan}: {} planes, {} of {} points removed",
            report.planes.len(),
            report.removed,
            points.len()
        );
    }
}

#[test]
fn the_real_lamp_post_is_one_vertical_cluster() {
    let Some(post) = pcd("pcl/test/lamppost.pcd") else {
        return;
    };
    assert_eq!(post.len(), 1771);
    let clusters = euclidean_clusters(
        &post,
        &ClusterParams {
            tolerance_m: 0.3,
            min_points: 100,
            max_points: 10_000,
        },
    );
    assert!(!clusters.is_empty());
    assert!(clusters[0].len() > 1500, "{}", clusters[0].len());
    let shape = pca(&post, &clusters[0]).unwrap();
    assert!(
        shape.eigenvalues[0] >= shape.eigenvalues[1]
            && shape.eigenvalues[1] >= shape.eigenvalues[2]
    );
    assert!(
        shape.tilt_rad.to_degrees() < 10.0,
        "tilt {}",
        shape.tilt_rad.to_degrees()
    );
    assert!(shape.max[2] - shape.min[2] > 5.0, "the pole is 5.9 m tall");
}
