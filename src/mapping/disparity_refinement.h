#pragma once

// Sub-pixel refinement of a dense disparity map before fusion. SGBM's parabola sub-pixel
// step is biased toward integer disparities ("pixel locking"); at the few-pixel disparities
// of a 5 cm baseline at 3 m (7-8 px) that bias (up to ~0.2 px, measured on synthetic flights,
// see results/mapping.md) is a several-cm depth error that repeats in every view of the same
// ground, so fusing more views does not remove it. This step runs a few Gauss-Newton
// iterations of a windowed 1-D photometric alignment along the epipolar line (Lucas-Kanade
// on rows), which has no such bias, starting from the SGBM disparity.

#include <opencv2/core/mat.hpp>

#include "mapping/mapping_options.h"

namespace pavemap {

// left_gray, right_gray: CV_8UC1 rectified pair; disparity: CV_32FC1 (<= 0 invalid, kept).
// Returns the refined CV_32FC1 disparity (x_right = x_left - d).
cv::Mat RefineDisparity(const cv::Mat& left_gray, const cv::Mat& right_gray,
                        const cv::Mat& disparity, const DisparityRefinementOptions& options);

}  // namespace pavemap
