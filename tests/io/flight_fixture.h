#pragma once

// Tiny flight directories written by the tests themselves (pavemap, KITTI and EuRoC layouts),
// and a renderer of a raw (distorted, unrectified) stereo pair of a dotted plane whose dot
// positions are known, to check rectification.

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

namespace pavemap {
namespace testing {

// A deterministic noise texture (8-bit, 1 or 3 channels).
cv::Mat NoiseImage(int width, int height, int channels, unsigned seed);
// cv::imwrite with parents created; fails the test when the write fails.
void WriteImage(const std::string& path, const cv::Mat& image);
// Keeps the first half of a file's bytes, as a killed copy would.
void TruncateFileToHalf(const std::string& path);

struct PavemapFlightSpec {
  int width = 64;
  int height = 48;
  int num_frames = 3;
  int channels = 1;
  double frame_interval_s = 0.1;
  bool with_gps = false;
};
// calibration.json (pinhole, the spec's size), frames.csv, left/, right/ and optionally a
// valid gps.csv, under `dir` (created).
void WritePavemapFlight(const std::string& dir, const PavemapFlightSpec& spec = {});
std::string PavemapCalibrationJson(int width, int height);

// KITTI odometry: image_0/ image_1/ %06d.png, times.txt, calib.txt (P0..P3, Tr).
struct KittiFlightSpec {
  int width = 72;
  int height = 40;
  int num_frames = 4;
  double fx = 50.0, fy = 52.0, cx = 35.5, cy = 19.5;
  double baseline_m = 0.54;
};
void WriteKittiFlight(const std::string& dir, const KittiFlightSpec& spec = {});

// A raw stereo camera pair looking at the plane z = plane_depth_m (left raw camera frame),
// textured with Gaussian dots at known points.
struct RawStereoScene {
  int width = 320;
  int height = 240;
  cv::Mat k_left, dist_left, k_right, dist_right;  // 3x3, 1x4 (k1 k2 p1 p2)
  Eigen::Matrix3d right_from_left_rotation;
  Eigen::Vector3d right_from_left_translation;
  double plane_depth_m = 2.0;
  double dot_sigma_m = 0.008;
  std::vector<Eigen::Vector3d> dots_in_left;  // on the plane
};
// Distorted, rotated pair: rows are not aligned in the raw images (by several pixels).
RawStereoScene MakeRawStereoScene();
// Renders the raw left (side 0) or right (side 1) image.
cv::Mat RenderRawImage(const RawStereoScene& scene, int side);
// The scene's calibration as a calibration.json of model pinhole_radtan.
std::string RadtanCalibrationJson(const RawStereoScene& scene);

// EuRoC MAV: mav0/cam{0,1}/sensor.yaml, data.csv, data/<ns>.png of the raw scene.
void WriteEurocFlight(const std::string& dir, const RawStereoScene& scene, int num_frames);
// The EuRoC body-from-cam0 transform the fixture writes (not the identity, so that the
// reader must compose the two T_BS correctly).
Eigen::Matrix4d EurocBodyFromCam0();

// Intensity-weighted centroids of the bright blobs of an 8-bit image.
std::vector<Eigen::Vector2d> FindBlobCentroids(const cv::Mat& gray, int threshold = 90);
// The centroid nearest to `expected`; returns false when none is within max_distance_px.
bool NearestCentroid(const std::vector<Eigen::Vector2d>& centroids,
                     const Eigen::Vector2d& expected, double max_distance_px,
                     Eigen::Vector2d* found);

}  // namespace testing
}  // namespace pavemap
