// One reprojection residual block's evaluation with its Jacobians, as Ceres calls it in every
// iteration of the VO's and the BA's solves: the AnalyticReprojectionCost the Create
// functions return (arg 1) against Ceres' automatic differentiation of the same functor
// (arg 0). BM_StereoReprojection: rotation, translation and point free (local BA, full BA);
// BM_StereoReprojectionPoseOnly: the point constant (tracking, frame re-estimation).

#include <benchmark/benchmark.h>

#include <memory>
#include <vector>

#include "ba/cost_functions.h"
#include "core/rigid3d.h"
#include "core/stereo_rig.h"

namespace pavemap {
namespace {

struct Block {
  Eigen::Quaterniond rotation =
      Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d(0.2, -0.5, 1.0).normalized()));
  Eigen::Vector3d translation = Eigen::Vector3d(0.4, -0.2, 1.5);
  Eigen::Vector3d point_in_world = Eigen::Vector3d(0.3, 0.1, 2.5);
  Eigen::Vector3d measurement() const {
    return StereoRig().ProjectStereo(Rigid3d(rotation, translation) * point_in_world) +
           Eigen::Vector3d(0.3, -0.2, 0.25);
  }
};

void Run(benchmark::State& state, const ceres::CostFunction& cost,
         const std::vector<const double*>& parameters) {
  double residuals[3];
  double jacobian_rotation[12], jacobian_translation[9], jacobian_point[9];
  double* jacobians[] = {jacobian_rotation, jacobian_translation, jacobian_point};
  for (auto _ : state) {
    benchmark::DoNotOptimize(cost.Evaluate(parameters.data(), residuals, jacobians));
    benchmark::ClobberMemory();
  }
}

void BM_StereoReprojection(benchmark::State& state) {
  const Block block;
  const StereoRig rig;
  const std::unique_ptr<ceres::CostFunction> cost(
      state.range(0) == 1 ? StereoReprojectionCost::Create(rig, block.measurement(), 0.7)
                          : new ceres::AutoDiffCostFunction<StereoReprojectionCost, 3, 4, 3, 3>(
                                new StereoReprojectionCost(rig, block.measurement(), 0.7)));
  Run(state, *cost,
      {block.rotation.coeffs().data(), block.translation.data(), block.point_in_world.data()});
}
BENCHMARK(BM_StereoReprojection)->Arg(0)->Arg(1);

void BM_StereoReprojectionPoseOnly(benchmark::State& state) {
  const Block block;
  const StereoRig rig;
  const std::unique_ptr<ceres::CostFunction> cost(
      state.range(0) == 1
          ? StereoReprojectionPoseOnlyCost::Create(rig, block.measurement(), block.point_in_world,
                                                   0.7)
          : new ceres::AutoDiffCostFunction<StereoReprojectionPoseOnlyCost, 3, 4, 3>(
                new StereoReprojectionPoseOnlyCost(rig, block.measurement(), block.point_in_world,
                                                   0.7)));
  Run(state, *cost, {block.rotation.coeffs().data(), block.translation.data()});
}
BENCHMARK(BM_StereoReprojectionPoseOnly)->Arg(0)->Arg(1);

}  // namespace
}  // namespace pavemap

BENCHMARK_MAIN();
