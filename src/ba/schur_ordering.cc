#include "ba/schur_ordering.h"

#include <ceres/problem.h>

#include <algorithm>

namespace pavemap {

std::shared_ptr<ceres::ParameterBlockOrdering> LandmarksFirstOrdering(
    const ceres::Problem& problem, const std::vector<double*>& landmarks,
    const std::vector<double*>& last) {
  // Ceres drops constant blocks from the ordering; with every landmark constant (a segment
  // whose landmarks earlier segments hold) the poses would become the eliminated group,
  // which they cannot be. Then Ceres chooses.
  const bool any_free_landmark =
      std::any_of(landmarks.begin(), landmarks.end(),
                  [&](double* landmark) { return !problem.IsParameterBlockConstant(landmark); });
  if (!any_free_landmark) return nullptr;
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  for (double* landmark : landmarks) ordering->AddElementToGroup(landmark, 0);
  for (double* block : last) ordering->AddElementToGroup(block, 2);
  std::vector<double*> blocks;
  problem.GetParameterBlocks(&blocks);
  for (double* block : blocks) {
    if (!ordering->IsMember(block)) ordering->AddElementToGroup(block, 1);
  }
  return ordering;
}

}  // namespace pavemap
