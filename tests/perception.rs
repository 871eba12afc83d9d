//! The perception algorithms on real third-party data, against the values the
//! peers' own tests assert. Skips with a message when the data folder is absent.

mod support;

use nalgebra::{Isometry3, Matrix4};
use pylonloc_common::msg::PointXYZI;
use pylonloc_common::noise::Rng;
use pylonloc_common::perception::cluster::{euclidean_clusters, ClusterMethod, ClusterParams};
use pylonloc_common::perception::ground::{fit_plane, remove_ground_into, GroundParams};
use pylonloc_common::perception::icp::{align, xy_yaw, yaw_of, Dof, IcpParams, IcpTarget, Metric};
use pylonloc_common::perception::pca::pca;
use pylonloc_common::perception::voxel::{voxel_downsample, VoxelParams};
use support::data;

fn pcd(rel: &str) -> Option<Vec<PointXYZI>> {
    let path = data(rel)?;
    let xyz = pylonloc_common::io::cloud::pcd::read_xyz(&path).unwrap();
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

/// The grid clustering is the default for its speed; PCL's per-point k-d tree
/// growth is the reference it must equal, point for point, on real street scans
/// voxel-filtered and without ground, as the segment stage receives them.
#[test]
fn grid_clusters_equal_kd_tree_clusters_on_real_kitti_scans() {
    for scan in ["000000", "000003"] {
        let Some(points) = kitti(&format!("kitti_scans/data/{scan}.bin")) else {
            return;
        };
        let voxels = voxel_downsample(
            &points,
            &VoxelParams {
                leaf_m: 0.25,
                ..Default::default()
            },
        );
        let mut rest = Vec::new();
        remove_ground_into(&voxels, &GroundParams::default(), &mut rest);
        for tolerance_m in [0.3, 0.8] {
            let params = |method| ClusterParams {
                tolerance_m,
                min_points: 1,
                max_points: usize::MAX,
                method,
            };
            let grid = euclidean_clusters(&rest, &params(ClusterMethod::Grid));
            let tree = euclidean_clusters(&rest, &params(ClusterMethod::KdTree));
            assert!(grid.len() > 20, "{scan}: {} clusters", grid.len());
            assert_eq!(grid, tree, "{scan} at {tolerance_m} m");
            eprintln!(
                "{scan}, {tolerance_m} m: {} points, {} clusters, the largest {}",
                rest.len(),
                grid.len(),
                grid[0].len()
            );
        }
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
            ..Default::default()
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

fn cloud(rel: &str) -> Option<Vec<PointXYZI>> {
    let path = data(rel)?;
    let file = pylonloc_common::io::cloud::read(&path).unwrap();
    Some(
        file.points
            .into_iter()
            .map(|[x, y, z]| PointXYZI::new(x, y, z, 0.0))
            .collect(),
    )
}

fn matrix4(rel: &str) -> Option<Matrix4<f64>> {
    let text = std::fs::read_to_string(data(rel)?).unwrap();
    let v: Vec<f64> = text
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    Some(Matrix4::from_row_slice(&v[..16]))
}

#[test]
fn icp_bun0_to_bun4_reaches_pcl_s_expected_transform() {
    let (Some(bun0), Some(bun4)) = (pcd("pcl/test/bun0.pcd"), pcd("pcl/test/bun4.pcd")) else {
        return;
    };
    // PCL's test: 50 iterations, transformation epsilon 1e-8 (m², i.e. 1e-4 m),
    // max correspondence 0.05 m, SVD estimator.
    let target = IcpTarget::new(&bun4, 10).unwrap();
    let r = align(
        &bun0,
        &target,
        &Isometry3::identity(),
        &IcpParams {
            dof: Dof::Full,
            metric: Metric::PointToPoint,
            max_iterations: 50,
            max_correspondence_m: 0.05,
            translation_epsilon_m: 1e-4,
            rotation_epsilon_rad: (1.0f64 - 1e-8).acos(),
            one_pair_per_target: false,
        },
    );
    let want = Matrix4::new(
        0.8806, 0.03648, -0.4724, 0.03453, //
        -0.02354, 0.9992, 0.03326, -0.001519, //
        0.4732, -0.01817, 0.8808, 0.04116, //
        0.0, 0.0, 0.0, 1.0,
    );
    let got = r.transform.to_homogeneous();
    for row in 0..3 {
        for col in 0..4 {
            let tol = if (row, col) == (0, 1) { 1e-2 } else { 1e-3 };
            assert!(
                (got[(row, col)] - want[(row, col)]).abs() < tol,
                "element ({row},{col}): {} vs PCL {}\n{got}",
                got[(row, col)],
                want[(row, col)]
            );
        }
    }
}

#[test]
fn xy_yaw_icp_recovers_the_small_gicp_outdoor_pair_from_perturbed_starts() {
    let (Some(source), Some(target), Some(truth)) = (
        cloud("small_gicp/data/source.ply"),
        cloud("small_gicp/data/target.ply"),
        matrix4("small_gicp/data/T_target_source.txt"),
    ) else {
        return;
    };
    let voxel = VoxelParams {
        leaf_m: 0.25,
        min_points: 1,
    };
    let (source, target) = (
        voxel_downsample(&source, &voxel),
        voxel_downsample(&target, &voxel),
    );
    let target = IcpTarget::new(&target, 10).unwrap();
    let truth_t = truth.fixed_view::<3, 1>(0, 3).into_owned();
    let truth_yaw = truth[(1, 0)].atan2(truth[(0, 0)]);
    let mut rng = Rng::new(5);
    for metric in [Metric::PointToPoint, Metric::PointToPlane] {
        for trial in 0..4 {
            // small_gicp's noisy guesses: up to 0.5 m and 10 deg off.
            let (dx, dy) = (rng.uniform() - 0.5, rng.uniform() - 0.5);
            let dyaw = (rng.uniform() * 2.0 - 1.0) * 10f64.to_radians();
            let init = xy_yaw(truth_t.x + dx, truth_t.y + dy, 0.0, truth_yaw + dyaw);
            let r = align(
                &source,
                &target,
                &init,
                &IcpParams {
                    metric,
                    ..Default::default()
                },
            );
            let t = r.transform.translation.vector;
            let (et, eyaw) = (
                ((t.x - truth_t.x).powi(2) + (t.y - truth_t.y).powi(2)).sqrt(),
                (yaw_of(&r.transform) - truth_yaw).abs(),
            );
            eprintln!(
                "{metric:?} trial {trial}: error {et:.4} m {eyaw:.5} rad, {} iterations, fitness {:.4} m², inliers {:.2}",
                r.iterations, r.fitness_m2, r.inlier_fraction
            );
            assert!(et < 0.05 && eyaw < 0.05, "{metric:?} trial {trial}");
        }
    }
}

/// Great-circle distance on a sphere of the WGS84 mean radius (an independent
/// formula; the map uses the ellipsoid, which differs by well under a percent).
fn haversine_m(a: (f64, f64), b: (f64, f64)) -> f64 {
    let (la, lb) = (a.0.to_radians(), b.0.to_radians());
    let (dlat, dlon) = (lb - la, (b.1 - a.1).to_radians());
    let h = (dlat / 2.0).sin().powi(2) + la.cos() * lb.cos() * (dlon / 2.0).sin().powi(2);
    2.0 * 6_371_008.8 * h.sqrt().asin()
}

#[test]
fn a_surveyed_line_in_latitude_longitude_becomes_map_towers_along_their_spans() {
    use pylonloc_common::perception::tower_map::TowerMap;
    let Some(line) = data("ctu_aerialcore/gps/V463-464ISPD.txt") else {
        return;
    };
    let line = line.canonicalize().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let map = dir.path().join("line.toml");
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/models/lattice_tower.pcd");
    // The origin is the first pylon (TUS2), as an operator would survey the site.
    std::fs::write(
        &map,
        format!(
            "[models.lattice]\nfile = \"{model}\"\n\n[[survey]]\nfile = \"{}\"\norigin = [50.380358077, 13.338793883, 341.271]\nmodel = \"lattice\"\n",
            line.display()
        ),
    )
    .unwrap();
    let map = TowerMap::load(&map).unwrap();
    let pylons = pylonloc_common::io::cloud::pylons::read(&line).unwrap();
    assert_eq!(map.towers.len(), pylons.len());
    assert_eq!(pylons[0].name, "TUS2");
    let first = map.towers[0].position;
    assert!(first.iter().all(|v| v.abs() < 1e-6), "{first:?}");
    for k in 1..pylons.len() {
        let (a, b) = (&map.towers[k - 1], &map.towers[k]);
        let span = (b.position[0] - a.position[0]).hypot(b.position[1] - a.position[1]);
        let want = haversine_m(
            (pylons[k - 1].lat_deg, pylons[k - 1].lon_deg),
            (pylons[k].lat_deg, pylons[k].lon_deg),
        );
        assert!(
            (span - want).abs() < 0.005 * want,
            "span {k}: {span:.2} m vs {want:.2} m"
        );
        assert_eq!(b.id, k as u32);
    }
    // The first pylon points along its only span; a middle one halfway between its two.
    let bearing = |a: [f64; 3], b: [f64; 3]| (b[1] - a[1]).atan2(b[0] - a[0]);
    let t = &map.towers;
    assert!((t[0].yaw - bearing(t[0].position, t[1].position)).abs() < 1e-9);
    let (into, out) = (
        bearing(t[4].position, t[5].position),
        bearing(t[5].position, t[6].position),
    );
    let mid = pylonloc_common::angle::wrap(into + pylonloc_common::angle::wrap(out - into) / 2.0);
    assert!(
        pylonloc_common::angle::wrap(t[5].yaw - mid).abs() < 1e-6,
        "{} vs {mid}",
        t[5].yaw
    );
    // Heights follow the surveyed altitudes (tangent plane: minus the curvature drop).
    assert!((t[4].position[2] - (pylons[4].alt_m - 341.271)).abs() < 0.1);
}
