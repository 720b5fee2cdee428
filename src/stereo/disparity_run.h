#pragma once

// `pavemap disparity FLIGHT -o OUT`: the stereo stage run alone over a whole flight.
//
// OUT/disparity/NNNNNN.png     16-bit, disparity x 256, 0 = invalid (left image pixels)
// OUT/normals/NNNNNN.npy       float32 (rows, cols, 3) unit normals toward the camera, 0 invalid
// OUT/normals_color/NNNNNN.png colour rendering of the normals
// OUT/planes.csv               frame,timestamp_s,nx,ny,nz,d,inlier_ratio,rms_m,valid,reason
// OUT/stereo_options.json      the options used
// OUT/disparity_report.json    counts, timings, warnings

#include <string>
#include <vector>

#include "core/error.h"
#include "io/flight_reader.h"
#include "stereo/stereo_options.h"

namespace pavemap {

struct DisparityOptions {
  std::string flight_dir;
  std::string output_dir;
  FlightReaderOptions input;
  StereoOptions stereo;
  // Write the dense maps (disparity PNG, normal .npy and colour PNG); planes.csv always.
  bool write_maps = true;
  // Process every n-th frame only (1 = all).
  int frame_step = 1;
  // Stop after this many processed frames (0 = all).
  int max_frames = 0;

  // Throws InputError naming the field.
  void Check() const;
};

struct DisparitySummary {
  int frames_processed = 0;
  int valid_planes = 0;
  int failed_frames = 0;  // unreadable or unmatchable: invalid plane + warning
  double mean_disparity_ms = 0.0;  // dense full-resolution stereo + normals
  double mean_plane_ms = 0.0;      // the per-frame ground-plane fast path
  std::vector<InputWarning> warnings;
};

// Throws InputError for a bad flight or options; a bad frame only adds a warning (under the
// skip policy) and an invalid plane row.
DisparitySummary RunDisparity(const DisparityOptions& options);

}  // namespace pavemap
