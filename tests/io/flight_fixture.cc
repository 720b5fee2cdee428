#include "io/flight_fixture.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "support/test_support.h"

namespace pavemap {
namespace testing {
namespace fs = std::filesystem;
namespace {

std::string Numbers(const std::vector<double>& values) {
  std::ostringstream out;
  out.precision(17);
  for (size_t i = 0; i < values.size(); ++i) out << (i == 0 ? "" : ", ") << values[i];
  return out.str();
}

std::vector<double> MatValues(const cv::Mat& m) {
  std::vector<double> values;
  for (int r = 0; r < m.rows; ++r) {
    for (int c = 0; c < m.cols; ++c) values.push_back(m.at<double>(r, c));
  }
  return values;
}

}  // namespace

cv::Mat NoiseImage(int width, int height, int channels, unsigned seed) {
  cv::Mat image(height, width, CV_8UC(channels));
  cv::RNG rng(seed);
  rng.fill(image, cv::RNG::UNIFORM, 0, 256);
  // Blur a little so that the texture looks like something a matcher could use.
  cv::GaussianBlur(image, image, cv::Size(3, 3), 0.8);
  return image;
}

void WriteImage(const std::string& path, const cv::Mat& image) {
  fs::create_directories(fs::path(path).parent_path());
  ASSERT_TRUE(cv::imwrite(path, image)) << path;
}

void TruncateFileToHalf(const std::string& path) {
  const std::string bytes = ReadTextFile(path);
  ASSERT_GT(bytes.size(), 8u) << path;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes.substr(0, bytes.size() / 2);
}

std::string PavemapCalibrationJson(int width, int height) {
  return "{\"camera_model\": \"pinhole\", \"image_width\": " + std::to_string(width) +
         ", \"image_height\": " + std::to_string(height) +
         ", \"fx\": 40.0, \"fy\": 40.0, \"cx\": " + std::to_string(width / 2.0 - 0.5) +
         ", \"cy\": " + std::to_string(height / 2.0 - 0.5) + ", \"baseline_m\": 0.05}\n";
}

void WritePavemapFlight(const std::string& dir, const PavemapFlightSpec& spec) {
  fs::create_directories(dir);
  WriteTextFile(dir + "/calibration.json", PavemapCalibrationJson(spec.width, spec.height));
  std::string frames = "timestamp_s,left,right\n";
  for (int i = 0; i < spec.num_frames; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", i);
    char row[128];
    std::snprintf(row, sizeof(row), "%.6f,left/%s,right/%s\n", i * spec.frame_interval_s, name,
                  name);
    frames += row;
    WriteImage(dir + "/left/" + name, NoiseImage(spec.width, spec.height, spec.channels, 2 * i + 1));
    WriteImage(dir + "/right/" + name,
               NoiseImage(spec.width, spec.height, spec.channels, 2 * i + 2));
  }
  WriteTextFile(dir + "/frames.csv", frames);
  if (spec.with_gps) {
    WriteTextFile(dir + "/gps.csv",
                  "timestamp_s,latitude_deg,longitude_deg,altitude_m\n"
                  "0.0,48.1000000,11.5000000,520.0\n"
                  "0.1,48.1000010,11.5000010,520.1\n"
                  "0.2,48.1000020,11.5000020,520.2\n");
  }
}

void WriteKittiFlight(const std::string& dir, const KittiFlightSpec& spec) {
  fs::create_directories(dir);
  std::string times;
  for (int i = 0; i < spec.num_frames; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.png", i);
    WriteImage(dir + "/image_0/" + name, NoiseImage(spec.width, spec.height, 1, 10 + i));
    WriteImage(dir + "/image_1/" + name, NoiseImage(spec.width, spec.height, 1, 100 + i));
    char line[64];
    std::snprintf(line, sizeof(line), "%e\n", 0.103638 * i);
    times += line;
  }
  WriteTextFile(dir + "/times.txt", times);
  const std::vector<double> p0 = {spec.fx, 0, spec.cx, 0, 0, spec.fy, spec.cy, 0, 0, 0, 1, 0};
  std::vector<double> p1 = p0;
  p1[3] = -spec.fx * spec.baseline_m;
  std::vector<double> p2 = p0;
  p2[3] = 44.857;  // the colour cameras: present in real files, ignored by the reader
  std::ostringstream calib;
  calib.precision(12);
  const auto line = [&calib](const char* key, const std::vector<double>& values) {
    calib << key << ":";
    for (double v : values) calib << " " << std::scientific << v;
    calib << "\n";
  };
  line("P0", p0);
  line("P1", p1);
  line("P2", p2);
  line("P3", p2);
  line("Tr", {0, -1, 0, 0, 0, 0, -1, 0, 1, 0, 0, 0});
  WriteTextFile(dir + "/calib.txt", calib.str());
}

RawStereoScene MakeRawStereoScene() {
  RawStereoScene scene;
  scene.k_left = (cv::Mat_<double>(3, 3) << 300, 0, 158, 0, 302, 121, 0, 0, 1);
  scene.k_right = (cv::Mat_<double>(3, 3) << 305, 0, 163, 0, 304, 117, 0, 0, 1);
  scene.dist_left = (cv::Mat_<double>(1, 4) << -0.15, 0.03, 0.0008, -0.0005);
  scene.dist_right = (cv::Mat_<double>(1, 4) << -0.12, 0.02, -0.0006, 0.0004);
  // The right camera is rotated by about 1.5 degrees, mostly about x, so raw rows disagree.
  scene.right_from_left_rotation =
      (Eigen::AngleAxisd(0.025, Eigen::Vector3d::UnitX()) *
       Eigen::AngleAxisd(-0.012, Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(0.01, Eigen::Vector3d::UnitZ()))
          .toRotationMatrix();
  // Right camera centre at +0.1 m along the left camera's x (and a little off the axis).
  const Eigen::Vector3d right_centre_in_left(0.1, 0.002, -0.001);
  scene.right_from_left_translation = -scene.right_from_left_rotation * right_centre_in_left;
  for (int row = -1; row <= 1; ++row) {
    for (int col = -2; col <= 2; ++col) {
      scene.dots_in_left.emplace_back(0.05 + 0.13 * col, 0.12 * row, scene.plane_depth_m);
    }
  }
  return scene;
}

cv::Mat RenderRawImage(const RawStereoScene& scene, int side) {
  std::vector<cv::Point2d> pixels;
  pixels.reserve(static_cast<size_t>(scene.width) * scene.height);
  for (int v = 0; v < scene.height; ++v) {
    for (int u = 0; u < scene.width; ++u) pixels.emplace_back(u, v);
  }
  const cv::Mat& k = side == 0 ? scene.k_left : scene.k_right;
  const cv::Mat& dist = side == 0 ? scene.dist_left : scene.dist_right;
  std::vector<cv::Point2d> normalized;
  // Many iterations: the default 5 leave ~0.1 px of error in the corners at this distortion.
  cv::undistortPoints(pixels, normalized, k, dist, cv::noArray(), cv::noArray(),
                      cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 100, 1e-12));
  // Ray origin and direction in the left raw frame.
  const Eigen::Matrix3d left_from_right_rotation = scene.right_from_left_rotation.transpose();
  const Eigen::Vector3d origin = side == 0 ? Eigen::Vector3d::Zero()
                                           : Eigen::Vector3d(-left_from_right_rotation *
                                                             scene.right_from_left_translation);
  cv::Mat image(scene.height, scene.width, CV_8UC1);
  const double inv_two_sigma2 = 1.0 / (2.0 * scene.dot_sigma_m * scene.dot_sigma_m);
  for (int v = 0; v < scene.height; ++v) {
    for (int u = 0; u < scene.width; ++u) {
      const cv::Point2d& n = normalized[static_cast<size_t>(v) * scene.width + u];
      Eigen::Vector3d direction(n.x, n.y, 1.0);
      if (side == 1) direction = left_from_right_rotation * direction;
      const double s = (scene.plane_depth_m - origin.z()) / direction.z();
      const Eigen::Vector3d point = origin + s * direction;
      double intensity = 20.0;
      for (const Eigen::Vector3d& dot : scene.dots_in_left) {
        intensity += 220.0 * std::exp(-(point - dot).squaredNorm() * inv_two_sigma2);
      }
      image.at<uint8_t>(v, u) = cv::saturate_cast<uint8_t>(intensity);
    }
  }
  return image;
}

std::string RadtanCalibrationJson(const RawStereoScene& scene) {
  std::vector<double> rotation, translation;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) rotation.push_back(scene.right_from_left_rotation(r, c));
    translation.push_back(scene.right_from_left_translation(r));
  }
  return "{\n  \"camera_model\": \"pinhole_radtan\",\n  \"image_width\": " +
         std::to_string(scene.width) + ",\n  \"image_height\": " + std::to_string(scene.height) +
         ",\n  \"left_K\": [" + Numbers(MatValues(scene.k_left)) + "],\n  \"left_distortion\": [" +
         Numbers(MatValues(scene.dist_left)) + "],\n  \"right_K\": [" +
         Numbers(MatValues(scene.k_right)) + "],\n  \"right_distortion\": [" +
         Numbers(MatValues(scene.dist_right)) + "],\n  \"right_from_left_rotation\": [" +
         Numbers(rotation) + "],\n  \"right_from_left_translation_m\": [" + Numbers(translation) +
         "]\n}\n";
}

Eigen::Matrix4d EurocBodyFromCam0() {
  Eigen::Matrix4d body_from_cam0 = Eigen::Matrix4d::Identity();
  body_from_cam0.topLeftCorner<3, 3>() =
      (Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()) *
       Eigen::AngleAxisd(0.02, Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  body_from_cam0.topRightCorner<3, 1>() = Eigen::Vector3d(-0.02, -0.06, 0.01);
  return body_from_cam0;
}

void WriteEurocFlight(const std::string& dir, const RawStereoScene& scene, int num_frames) {
  Eigen::Matrix4d right_from_left = Eigen::Matrix4d::Identity();
  right_from_left.topLeftCorner<3, 3>() = scene.right_from_left_rotation;
  right_from_left.topRightCorner<3, 1>() = scene.right_from_left_translation;
  const Eigen::Matrix4d body_from_cam0 = EurocBodyFromCam0();
  const Eigen::Matrix4d body_from_cam1 = body_from_cam0 * right_from_left.inverse();
  const cv::Mat images[2] = {RenderRawImage(scene, 0), RenderRawImage(scene, 1)};
  for (int cam = 0; cam < 2; ++cam) {
    const std::string cam_dir = dir + "/mav0/cam" + std::to_string(cam);
    const Eigen::Matrix4d& body_from_cam = cam == 0 ? body_from_cam0 : body_from_cam1;
    std::vector<double> t_bs;
    for (int r = 0; r < 4; ++r) {
      for (int c = 0; c < 4; ++c) t_bs.push_back(body_from_cam(r, c));
    }
    const cv::Mat& k = cam == 0 ? scene.k_left : scene.k_right;
    const cv::Mat& dist = cam == 0 ? scene.dist_left : scene.dist_right;
    // Laid out as in the EuRoC distribution, including a list spread over several lines.
    std::string yaml =
        "# General sensor definitions.\n"
        "sensor_type: camera\n"
        "comment: VI-Sensor cam" + std::to_string(cam) + " (MT9M034)\n\n"
        "# Sensor extrinsics wrt. the body-frame.\n"
        "T_BS:\n"
        "  cols: 4\n"
        "  rows: 4\n"
        "  data: [" + Numbers({t_bs.begin(), t_bs.begin() + 8}) + ",\n         " +
        Numbers({t_bs.begin() + 8, t_bs.end()}) + "]\n\n"
        "# Camera specific definitions.\n"
        "rate_hz: 20\n"
        "resolution: [" + std::to_string(scene.width) + ", " + std::to_string(scene.height) +
        "]\n"
        "camera_model: pinhole\n"
        "intrinsics: [" +
        Numbers({k.at<double>(0, 0), k.at<double>(1, 1), k.at<double>(0, 2), k.at<double>(1, 2)}) +
        "] #fu, fv, cu, cv\n"
        "distortion_model: radial-tangential\n"
        "distortion_coefficients: [" + Numbers(MatValues(dist)) + "]\n";
    WriteTextFile(cam_dir + "/sensor.yaml", yaml);
    std::string csv = "#timestamp [ns],filename\n";
    for (int i = 0; i < num_frames; ++i) {
      const std::string stamp = std::to_string(1403636579763555584LL + 50000000LL * i);
      csv += stamp + "," + stamp + ".png\n";
      WriteImage(cam_dir + "/data/" + stamp + ".png", images[cam]);
    }
    WriteTextFile(cam_dir + "/data.csv", csv);
  }
}

std::vector<Eigen::Vector2d> FindBlobCentroids(const cv::Mat& gray, int threshold) {
  cv::Mat mask;
  cv::threshold(gray, mask, threshold, 255, cv::THRESH_BINARY);
  cv::Mat labels, stats, centroids;
  const int count = cv::connectedComponentsWithStats(mask, labels, stats, centroids, 8, CV_32S);
  std::vector<Eigen::Vector2d> out;
  for (int label = 1; label < count; ++label) {
    // Weighted over the component's box grown by a margin, not over the thresholded pixels
    // only: cutting a blob at a threshold biases the centroid where the blob is warped.
    double sum = 0.0, su = 0.0, sv = 0.0;
    const int margin = 4;
    const int x0 = std::max(0, stats.at<int>(label, cv::CC_STAT_LEFT) - margin);
    const int y0 = std::max(0, stats.at<int>(label, cv::CC_STAT_TOP) - margin);
    const int x1 = std::min(gray.cols, stats.at<int>(label, cv::CC_STAT_LEFT) +
                                           stats.at<int>(label, cv::CC_STAT_WIDTH) + margin);
    const int y1 = std::min(gray.rows, stats.at<int>(label, cv::CC_STAT_TOP) +
                                           stats.at<int>(label, cv::CC_STAT_HEIGHT) + margin);
    for (int v = y0; v < y1; ++v) {
      for (int u = x0; u < x1; ++u) {
        const double w = std::max(0.0, gray.at<uint8_t>(v, u) - 24.0);
        sum += w;
        su += w * u;
        sv += w * v;
      }
    }
    if (sum > 0.0) out.emplace_back(su / sum, sv / sum);
  }
  return out;
}

bool NearestCentroid(const std::vector<Eigen::Vector2d>& centroids,
                     const Eigen::Vector2d& expected, double max_distance_px,
                     Eigen::Vector2d* found) {
  double best = max_distance_px;
  bool any = false;
  for (const Eigen::Vector2d& c : centroids) {
    const double d = (c - expected).norm();
    if (d <= best) {
      best = d;
      *found = c;
      any = true;
    }
  }
  return any;
}

}  // namespace testing
}  // namespace pavemap
