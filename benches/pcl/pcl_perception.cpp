// The method's perception steps with PCL 1.13, as the original ROS 1 implementation
// does them, timed per step on the same scan files pylonloc's bench reads.
// Built and run by benches/pcl_side_by_side.sh (opt-in, not part of CI).
//
// usage: pcl_perception MODEL.pcd SCAN.pcd...  -> one JSON line per step (medians, ms)

#include <pcl/common/centroid.h>
#include <pcl/common/eigen.h>
#include <pcl/filters/crop_box.h>
#include <pcl/filters/extract_indices.h>
#include <pcl/filters/filter.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/io/pcd_io.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/transformation_estimation_2D.h>
#include <pcl/sample_consensus/method_types.h>
#include <pcl/sample_consensus/model_types.h>
#include <pcl/search/kdtree.h>
#include <pcl/segmentation/extract_clusters.h>
#include <pcl/segmentation/sac_segmentation.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

using Cloud = pcl::PointCloud<pcl::PointXYZ>;
using Clock = std::chrono::steady_clock;

static double ms_since(Clock::time_point t) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t).count();
}

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s MODEL.pcd SCAN.pcd...\n", argv[0]);
    return 2;
  }
  // The model: one Danube tower cut out of CTU's line, thinned to about 1,000 points.
  Cloud::Ptr line(new Cloud), model(new Cloud);
  if (pcl::io::loadPCDFile(argv[1], *line) < 0) return 1;
  {
    pcl::CropBox<pcl::PointXYZ> crop;
    crop.setInputCloud(line);
    crop.setMin(Eigen::Vector4f(-2.3, -7.5, -0.5, 1));
    crop.setMax(Eigen::Vector4f(2.3, 7.5, 24.0, 1));
    Cloud::Ptr cut(new Cloud);
    crop.filter(*cut);
    pcl::VoxelGrid<pcl::PointXYZ> vg;
    vg.setInputCloud(cut);
    vg.setLeafSize(0.35f, 0.35f, 0.35f);
    vg.filter(*model);
  }
  std::map<std::string, std::vector<double>> t;
  size_t returns = 0, fixes = 0;
  for (int a = 2; a < argc; ++a) {
    Cloud::Ptr raw(new Cloud), scan(new Cloud);
    if (pcl::io::loadPCDFile(argv[a], *raw) < 0) return 1;
    std::vector<int> keep;
    raw->is_dense = false;
    pcl::removeNaNFromPointCloud(*raw, *scan, keep);
    returns += scan->size();

    // On the organised scan with its NaN beams, as the sensor gives it and as
    // pylonloc's filter takes it (VoxelGrid skips non-finite points itself).
    auto t0 = Clock::now();
    Cloud::Ptr voxels(new Cloud);
    pcl::VoxelGrid<pcl::PointXYZ> vg;
    vg.setInputCloud(raw);
    vg.setLeafSize(0.25f, 0.25f, 0.25f);
    vg.filter(*voxels);
    t["voxel"].push_back(ms_since(t0));

    t0 = Clock::now();
    Cloud::Ptr body_free(new Cloud);
    pcl::CropBox<pcl::PointXYZ> body;
    body.setInputCloud(voxels);
    body.setMin(Eigen::Vector4f(-0.6, -0.6, -0.35, 1));
    body.setMax(Eigen::Vector4f(0.6, 0.6, 0.15, 1));
    body.setNegative(true);
    body.filter(*body_free);
    t["crop"].push_back(ms_since(t0));

    // Repeated perpendicular-plane RANSAC until < 1 % of the points remain.
    t0 = Clock::now();
    Cloud::Ptr rest(new Cloud(*body_free));
    const size_t total = rest->size();
    for (int planes = 0; planes < 5 && rest->size() > total / 100; ++planes) {
      pcl::SACSegmentation<pcl::PointXYZ> seg;
      seg.setModelType(pcl::SACMODEL_PERPENDICULAR_PLANE);
      seg.setMethodType(pcl::SAC_RANSAC);
      seg.setAxis(Eigen::Vector3f(0, 0, 1));
      seg.setEpsAngle(10.0 * M_PI / 180.0);
      seg.setDistanceThreshold(0.5);
      seg.setMaxIterations(100);
      seg.setInputCloud(rest);
      pcl::PointIndices::Ptr inliers(new pcl::PointIndices);
      pcl::ModelCoefficients coeff;
      seg.segment(*inliers, coeff);
      if (inliers->indices.size() < total / 100) break;
      pcl::ExtractIndices<pcl::PointXYZ> ex;
      ex.setInputCloud(rest);
      ex.setIndices(inliers);
      ex.setNegative(true);
      Cloud::Ptr next(new Cloud);
      ex.filter(*next);
      rest = next;
    }
    t["ground"].push_back(ms_since(t0));

    t0 = Clock::now();
    pcl::search::KdTree<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
    tree->setInputCloud(rest);
    std::vector<pcl::PointIndices> clusters;
    pcl::EuclideanClusterExtraction<pcl::PointXYZ> ec;
    ec.setClusterTolerance(0.8);
    ec.setMinClusterSize(30);
    ec.setMaxClusterSize(200000);
    ec.setSearchMethod(tree);
    ec.setInputCloud(rest);
    ec.extract(clusters);
    t["cluster"].push_back(ms_since(t0));

    t0 = Clock::now();
    for (const auto& c : clusters) {
      Eigen::Vector4f centroid;
      Eigen::Matrix3f cov;
      pcl::computeMeanAndCovarianceMatrix(*rest, c.indices, cov, centroid);
      Eigen::Matrix3f vecs;
      Eigen::Vector3f vals;
      pcl::eigen33(cov, vecs, vals);
    }
    t["pca"].push_back(ms_since(t0));

    if (clusters.empty()) continue;
    // The largest cluster (PCL sorts them largest first) against the model, x/y/yaw.
    Cloud::Ptr cluster(new Cloud);
    for (int i : clusters[0].indices) cluster->push_back((*rest)[i]);
    Eigen::Vector4f c;
    pcl::compute3DCentroid(*cluster, c);
    Eigen::Matrix4f guess = Eigen::Matrix4f::Identity();
    guess(0, 3) = -c[0];
    guess(1, 3) = -c[1];
    // The sensor's height above the tower base (the scenario's towers stand at z = 0),
    // from the PCD VIEWPOINT, as pylonloc starts from the prior's height: without it
    // the x/y/yaw estimator cannot find correspondences and stops at once.
    guess(2, 3) = raw->sensor_origin_[2];
    t0 = Clock::now();
    pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> icp;
    icp.setTransformationEstimation(
        pcl::registration::TransformationEstimation2D<pcl::PointXYZ, pcl::PointXYZ>::Ptr(
            new pcl::registration::TransformationEstimation2D<pcl::PointXYZ, pcl::PointXYZ>));
    icp.setMaximumIterations(50);
    icp.setMaxCorrespondenceDistance(1.0);
    icp.setInputSource(cluster);
    icp.setInputTarget(model);
    Cloud aligned;
    icp.align(aligned, guess);
    t["icp"].push_back(ms_since(t0));
    if (icp.hasConverged() && icp.getFitnessScore(1.0) < 0.08) ++fixes;
  }
  std::printf("{\"scans\": %d, \"returns_mean\": %zu, \"model_points\": %zu, \"icp_fixes\": %zu",
              argc - 2, returns / (argc - 2), model->size(), fixes);
  for (auto& [step, v] : t) {
    std::sort(v.begin(), v.end());
    std::printf(", \"%s_p50_ms\": %.3f", step.c_str(), v.empty() ? 0.0 : v[v.size() / 2]);
  }
  std::printf("}\n");
  return 0;
}
