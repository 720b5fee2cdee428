#pragma once

// The elimination order for Ceres' Schur solvers (SPARSE_SCHUR, ITERATIVE_SCHUR): the
// landmarks are eliminated; the poses, and after them the blocks given as `last` (n_w), form
// the reduced system.
//
// Left to choose (AUTOMATIC), Ceres eliminates a greedy independent set of low-degree blocks,
// and that set takes n_w too: it shares no residual with a landmark. The eliminated blocks
// are then not all 3-vectors, no fixed-size kernel of the Schur eliminator applies, and the
// whole problem runs on the dynamic one, which allocates per block: measured on a
// 235-keyframe flight, 0.178 s per iteration against 0.097 s with this ordering (and with
// monocular residuals padded to three rows, see MonoReprojectionCost).
//
// Ceres puts the blocks of one group in address order, so the order is deterministic only
// if each group's blocks live in one array in a fixed order, as the map's landmarks and
// frames do. n_w lives elsewhere; its own group keeps its address from deciding where it
// goes among the poses.

#include <ceres/ordered_groups.h>

#include <memory>
#include <vector>

namespace ceres {
class Problem;
}  // namespace ceres

namespace pavemap {

// `landmarks` and `last` are blocks of `problem` (repeats allowed); every other block of it
// goes between them. Null (Ceres' automatic ordering) when no landmark is free.
std::shared_ptr<ceres::ParameterBlockOrdering> LandmarksFirstOrdering(
    const ceres::Problem& problem, const std::vector<double*>& landmarks,
    const std::vector<double*>& last = {});

}  // namespace pavemap
