#include "ba/schur_ordering.h"

#include <ceres/problem.h>

namespace pavemap {

std::shared_ptr<ceres::ParameterBlockOrdering> LandmarksFirstOrdering(
    const ceres::Problem& problem, const std::vector<double*>& landmarks,
    const std::vector<double*>& last) {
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
