#pragma once

// Files of the stereo stage (docs/stereo.md): 16-bit disparity PNGs (x256, 0 = invalid),
// normal maps as NumPy .npy float32 (H, W, 3) plus a colour PNG for people, and planes.csv.
// Every writer goes through AtomicFile.

#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "stereo/ground_plane.h"

namespace pavemap {

// Disparity (CV_32F, <= 0 invalid) as a 16-bit PNG of round(256 * d); values above
// 65535/256 px are clamped. Reading gives CV_32F with 0 for invalid pixels.
void WriteDisparityPng(const std::string& path, const cv::Mat& disparity);
// InputError naming the file when it is missing or not a 16-bit single-channel PNG.
cv::Mat ReadDisparityPng(const std::string& path);

// CV_32FC3 normal map as .npy (little-endian float32, C order, shape (rows, cols, 3), channel
// order x, y, z of the camera frame; (0, 0, 0) invalid).
void WriteNormalMapNpy(const std::string& path, const cv::Mat& normals);
cv::Mat ReadNormalMapNpy(const std::string& path);
// Colour rendering (CV_8UC3, BGR for cv::imwrite) in the usual normal-map convention with the
// y and z axes flipped to "up" and "toward the viewer": R, G, B = 127.5 * (1 + n.x, 1 - n.y,
// 1 - n.z), so a surface facing the camera is (128, 128, 255); invalid pixels black.
cv::Mat NormalMapToColor(const cv::Mat& normals);

// One row of planes.csv.
struct PlaneRecord {
  int frame = 0;
  double timestamp_s = 0.0;
  GroundPlane plane;
};
// Header: frame,timestamp_s,nx,ny,nz,d,inlier_ratio,rms_m,valid,reason
void WritePlanesCsv(const std::string& path, const std::vector<PlaneRecord>& records);
// InputError naming the file, line and column on a bad row.
std::vector<PlaneRecord> ReadPlanesCsv(const std::string& path);

}  // namespace pavemap
