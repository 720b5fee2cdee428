#include "ba/normal_consistency.h"

#include <ceres/problem.h>
#include <ceres/solver.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <unordered_map>
#include <vector>

#include "ba/cost_functions.h"
#include "ba/disjoint_sets.h"
#include "ba/normal_weight.h"
#include "ba/pose_parameterization.h"
#include "ba/schur_ordering.h"
#include "core/median.h"
#include "core/timer.h"

namespace pavemap {
namespace {

// Fewer keyframes with normals than this: no test (the χ² approximation and σ_n need them).
constexpr int kMinKeyframes = 10;

struct SolveResult {
  int iterations = 0;
  double sum_of_squares = 0.0;  // of every residual at the end (Ceres' cost is half of it)
};

// Ends the joint solve once the flight's χ² is sure to exceed `chi2_limit`
// (internal::LeastReachableCost).
class DecideAboveLimit : public ceres::IterationCallback {
 public:
  // χ² of an iterate of cost C (Ceres' half sum of squares): chi2_before + (2 C − offset) /
  // sigma_px2, the segment's offset being its image-only sum of squares.
  DecideAboveLimit(double chi2_before, double offset, double sigma_px2, double chi2_limit)
      : chi2_before_(chi2_before), offset_(offset), sigma_px2_(sigma_px2),
        chi2_limit_(chi2_limit) {}

  ceres::CallbackReturnType operator()(const ceres::IterationSummary& summary) override {
    if (summary.iteration == 0 || !summary.step_is_successful) return ceres::SOLVER_CONTINUE;
    decreases_.push_back(summary.cost_change);
    const double least_cost = internal::LeastReachableCost(decreases_, summary.cost);
    if (chi2_before_ + (2.0 * least_cost - offset_) / sigma_px2_ <= chi2_limit_) {
      return ceres::SOLVER_CONTINUE;
    }
    decided_ = true;
    return ceres::SOLVER_TERMINATE_SUCCESSFULLY;
  }

  bool decided() const { return decided_; }

 private:
  const double chi2_before_, offset_, sigma_px2_, chi2_limit_;
  std::vector<double> decreases_;
  bool decided_ = false;
};

// The final cost comes from the solver (Problem::Evaluate over a subset of the blocks would
// build a new program over them on every call). `callback` may be null.
SolveResult SolveInPlace(ceres::Problem* problem, std::vector<Eigen::Vector3d>* points,
                         Eigen::Vector3d* normal_in_world, const NormalConsistencyOptions& options,
                         ceres::IterationCallback* callback = nullptr) {
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::SPARSE_SCHUR;
  if (solver_options.sparse_linear_algebra_library_type == ceres::NO_SPARSE) {
    solver_options.linear_solver_type = ceres::ITERATIVE_SCHUR;
    solver_options.preconditioner_type = ceres::SCHUR_JACOBI;
  }
  std::vector<double*> landmarks;
  landmarks.reserve(points->size());
  for (Eigen::Vector3d& point : *points) landmarks.push_back(point.data());
  std::vector<double*> last;
  if (problem->HasParameterBlock(normal_in_world->data())) last.push_back(normal_in_world->data());
  solver_options.linear_solver_ordering = LandmarksFirstOrdering(*problem, landmarks, last);
  solver_options.max_num_iterations = options.max_iterations;
  // Both solves start at or next to their optimum (x0 after a BA; x1 from x0 with new terms
  // that are nearly linear in the attitudes), where Powell's dogleg takes Gauss–Newton steps
  // and Levenberg–Marquardt's damping only slows them: measured on five flights, 3–8 dogleg
  // iterations (24 on the worst) against 9–48 LM iterations to the same χ² (within 0.3 %).
  solver_options.trust_region_strategy_type = ceres::DOGLEG;
  solver_options.num_threads = 1;  // deterministic, as the full BA (BaOptions::deterministic)
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.logging_type = ceres::SILENT;
  if (callback != nullptr) solver_options.callbacks.push_back(callback);
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, problem, &summary);
  return {summary.num_successful_steps + summary.num_unsuccessful_steps,
          2.0 * summary.final_cost};
}

// σ of the white part of the normal residuals: consecutive keyframes' residuals differ by
// their measurement noise (twice its variance) and hardly by the road's bend or the VO's
// drift between them. Robust (MAD of the components); not floored.
double WhiteNormalSigma(const std::vector<Eigen::Vector2d>& residuals) {
  std::vector<double> magnitudes;
  for (size_t k = 1; k < residuals.size(); ++k) {
    const Eigen::Vector2d difference = residuals[k] - residuals[k - 1];
    magnitudes.push_back(std::abs(difference.x()));
    magnitudes.push_back(std::abs(difference.y()));
  }
  return 1.4826 * Median(magnitudes) / std::sqrt(2.0);
}

// One segment's test: its keyframes' poses, the landmarks they see and n_w, copied and
// solved twice (images alone, then with the normals). Adds the segment's terms to `result`;
// a segment too small to test adds nothing.
class SegmentTest {
 public:
  SegmentTest(const SparseMap& map, const std::vector<int>& keyframes,
              const std::vector<std::vector<int>>& observations_of_frame,
              const NormalConsistencyOptions& options)
      : map_(map), keyframes_(keyframes), observations_of_frame_(observations_of_frame),
        options_(options), problem_(ProblemOptions()) {}

  // `chi2_limit` > 0: the joint solve stops once the flight's χ² (the segments' before this
  // one, in `result`, and this one's) is sure to exceed it; then result->decided_early.
  void Run(double chi2_limit, NormalConsistency* result) {
    BuildReprojection();
    std::vector<int> normal_frames;  // local indices
    for (size_t i = 0; i < keyframes_.size(); ++i) {
      if (observed_[i] && map_.frames[keyframes_[i]].ground.valid) {
        normal_frames.push_back(static_cast<int>(i));
      }
    }
    if (static_cast<int>(normal_frames.size()) < kMinKeyframes || reprojection_dof_ <= 0) {
      return;
    }
    // x0: the image-only optimum (the input is close to it after a BA; polished so that the
    // test compares two optima of one problem).
    const SolveResult image_only = SolveInPlace(&problem_, &points_, &normal_in_world_, options_);
    result->image_only_iterations += image_only.iterations;
    const double reprojection_x0 = image_only.sum_of_squares;
    const double sigma_px = std::sqrt(reprojection_x0 / reprojection_dof_);

    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int i : normal_frames) {
      sum += poses_[i].cam_from_world_rotation.conjugate() * NormalInCam(i).normalized();
    }
    normal_in_world_ = sum.normalized();
    std::vector<Eigen::Vector2d> residuals;
    for (int i : normal_frames) {
      residuals.push_back(NormalResidual(poses_[i].cam_from_world_rotation.toRotationMatrix(),
                                         normal_in_world_, NormalInCam(i)));
    }
    const double measured_sigma_normal = WhiteNormalSigma(residuals);
    const double sigma_normal = std::max(measured_sigma_normal, kMinNormalSigmaRad);

    // x1: images and normals, each whitened (the normals' weight relative to the pixels' σ).
    AddUnitVectorParameterBlock(&problem_, &normal_in_world_);
    std::vector<const ceres::CostFunction*> normal_costs;  // owned by cost_functions_
    for (int i : normal_frames) {
      ceres::CostFunction* cost =
          Own(GroundNormalCost::Create(NormalInCam(i), sigma_px / sigma_normal));
      problem_.AddResidualBlock(cost, nullptr, Rotation(&poses_[i]), normal_in_world_.data());
      normal_costs.push_back(cost);
    }
    const double sigma_px2 = sigma_px * sigma_px;
    std::unique_ptr<DecideAboveLimit> decide;
    if (chi2_limit > 0.0) {
      decide = std::make_unique<DecideAboveLimit>(
          result->reprojection_increase + result->normal_remaining, reprojection_x0, sigma_px2,
          chi2_limit);
    }
    const SolveResult joint =
        SolveInPlace(&problem_, &points_, &normal_in_world_, options_, decide.get());
    result->joint_iterations += joint.iterations;
    result->decided_early = decide != nullptr && decide->decided();
    double normal_sum = 0.0;
    for (size_t k = 0; k < normal_frames.size(); ++k) {
      const double* parameters[] = {Rotation(&poses_[normal_frames[k]]), normal_in_world_.data()};
      double residual[2];
      normal_costs[k]->Evaluate(parameters, residual, nullptr);
      normal_sum += residual[0] * residual[0] + residual[1] * residual[1];
    }
    const double remaining = normal_sum / sigma_px2;
    const double increase = (joint.sum_of_squares - normal_sum - reprojection_x0) / sigma_px2;

    const int keyframes = static_cast<int>(normal_frames.size());
    result->num_keyframes += keyframes;
    result->num_reprojection_residuals += num_reprojection_blocks_;
    result->reprojection_increase += increase;
    result->normal_remaining += remaining;
    result->dof += 2 * keyframes - 2;  // n_w's two degrees of freedom are estimated
    // The segments' σ, weighted by their keyframes (reported, not used).
    result->sigma_px += sigma_px * keyframes;
    result->sigma_normal_deg += sigma_normal * 180.0 / M_PI * keyframes;
    result->measured_sigma_normal_deg += measured_sigma_normal * 180.0 / M_PI * keyframes;
    ++result->num_segments;
  }

 private:
  // As the full BA's: the cost functions owned here, not in a per-block hash set of the
  // problem, and no per-block checks (the blocks are distinct by construction).
  static ceres::Problem::Options ProblemOptions() {
    ceres::Problem::Options options;
    options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    options.disable_all_safety_checks = true;
    return options;
  }

  ceres::CostFunction* Own(ceres::CostFunction* cost) {
    cost_functions_.emplace_back(cost);
    return cost;
  }

  const Eigen::Vector3d& NormalInCam(int i) const {
    return map_.frames[keyframes_[i]].ground.normal_in_cam;
  }

  // The reprojection residuals of the segment's keyframes on copies of their poses and of
  // the landmarks at least two of them see (as the full BA's min_landmark_keyframes: a point
  // seen once is fitted exactly and constrains no pose, and a monocular one has no depth);
  // the gauge is the earliest keyframe of each group connected by landmarks.
  void BuildReprojection() {
    const int num = static_cast<int>(keyframes_.size());
    poses_.reserve(num);
    for (int frame_id : keyframes_) poses_.emplace_back(map_.frames[frame_id].cam_from_world);
    std::unordered_map<int, int> last_seen_by;  // landmark → local keyframe, while counting
    std::unordered_map<int, int> num_seen_by;
    for (int i = 0; i < num; ++i) {
      for (int o : observations_of_frame_[keyframes_[i]]) {
        const int landmark = map_.observations[o].landmark_id;
        const auto [it, inserted] = last_seen_by.emplace(landmark, i);
        if (inserted || it->second != i) ++num_seen_by[landmark];
        it->second = i;
      }
    }
    std::unordered_map<int, int> local_landmark;
    std::vector<int> landmark_first_frame;
    DisjointSets groups(num);
    int components = 0;
    for (int i = 0; i < num; ++i) {
      for (int o : observations_of_frame_[keyframes_[i]]) {
        const int landmark = map_.observations[o].landmark_id;
        if (num_seen_by[landmark] < 2) continue;
        const auto [it, inserted] =
            local_landmark.emplace(landmark, static_cast<int>(points_.size()));
        if (inserted) {
          points_.push_back(map_.landmarks[landmark].point_in_world);
          landmark_first_frame.push_back(i);
        } else {
          groups.Union(landmark_first_frame[it->second], i);
        }
      }
    }
    // Both copies are complete before any residual block points into them.
    observed_.assign(num, 0);
    for (int i = 0; i < num; ++i) {
      RotationAndCentre* pose = &poses_[i];
      for (int o : observations_of_frame_[keyframes_[i]]) {
        const StereoObservation& observation = map_.observations[o];
        const auto local = local_landmark.find(observation.landmark_id);
        if (local == local_landmark.end()) continue;
        observed_[i] = 1;
        double* point = points_[local->second].data();
        const double sqrt_weight =
            PyramidLevelSqrtWeight(observation.octave, options_.pyramid_scale_factor);
        ceres::CostFunction* cost =
            observation.has_right ? ReprojectionFromCentreCost::CreateStereo(
                                        map_.rig, observation.measurement, sqrt_weight,
                                        options_.stereo_disparity_weight)
                                  : ReprojectionFromCentreCost::CreateMono(
                                        map_.rig, observation.measurement.head<2>(), sqrt_weight);
        AddPoseParameterBlocks(&problem_, pose);
        problem_.AddResidualBlock(Own(cost), nullptr, Rotation(pose), Centre(pose), point);
        ++num_reprojection_blocks_;
        components += observation.has_right ? 3 : 2;
      }
    }
    std::vector<char> group_fixed(num, 0);
    int free_frames = 0;
    for (int i = 0; i < num; ++i) {
      if (!observed_[i]) continue;
      char& fixed = group_fixed[groups.Find(i)];
      if (fixed) {
        ++free_frames;
      } else {
        fixed = 1;
        SetPoseConstant(&problem_, &poses_[i]);
      }
    }
    reprojection_dof_ =
        components - 6 * free_frames - 3 * static_cast<int>(points_.size());
  }

  const SparseMap& map_;
  const std::vector<int>& keyframes_;
  const std::vector<std::vector<int>>& observations_of_frame_;
  const NormalConsistencyOptions& options_;
  // Declared before the problem, so they outlive it.
  std::vector<std::unique_ptr<ceres::CostFunction>> cost_functions_;
  ceres::Problem problem_;
  // Camera-centre layout: the joint solve re-tilts every keyframe, which is nearly linear
  // about each camera's centre and far from it about the world origin.
  std::vector<RotationAndCentre> poses_;
  std::vector<Eigen::Vector3d> points_;
  Eigen::Vector3d normal_in_world_ = Eigen::Vector3d(0, 0, -1);
  std::vector<char> observed_;  // keyframes with a residual in the problem
  int num_reprojection_blocks_ = 0;
  int reprojection_dof_ = 0;
};

// The keyframes with observations in time order, cut into consecutive segments of at most
// `length` (0: one segment); a short remainder joins the segment before it.
std::vector<std::vector<int>> Segments(const std::vector<int>& keyframes, int length) {
  std::vector<std::vector<int>> segments;
  const int num = static_cast<int>(keyframes.size());
  if (length <= 0 || num <= length) return {keyframes};
  for (int start = 0; start < num; start += length) {
    const int end = std::min(num, start + length);
    if (!segments.empty() && end - start < length / 2) {
      segments.back().insert(segments.back().end(), keyframes.begin() + start,
                             keyframes.begin() + end);
    } else {
      segments.emplace_back(keyframes.begin() + start, keyframes.begin() + end);
    }
  }
  return segments;
}

}  // namespace

namespace internal {

double LeastReachableCost(const std::vector<double>& decreases, double cost) {
  constexpr double kMaxRatio = 0.9;
  constexpr double kSafety = 10.0;
  const size_t n = decreases.size();
  if (n < 3 || !(decreases[n - 3] > 0.0) || !(decreases[n - 2] > 0.0)) {
    return -std::numeric_limits<double>::infinity();
  }
  const double ratio =
      std::max(decreases[n - 1] / decreases[n - 2], decreases[n - 2] / decreases[n - 3]);
  if (!(ratio < kMaxRatio) || !(ratio >= 0.0)) return -std::numeric_limits<double>::infinity();
  return cost - kSafety * decreases[n - 1] * ratio / (1.0 - ratio);
}

}  // namespace internal

NormalConsistency TestNormalConsistency(const SparseMap& map,
                                        const NormalConsistencyOptions& options) {
  Timer timer;
  NormalConsistency result;
  std::vector<std::vector<int>> observations_of_frame(map.frames.size());
  for (size_t o = 0; o < map.observations.size(); ++o) {
    const StereoObservation& observation = map.observations[o];
    if (!map.frames[observation.frame_id].is_keyframe) continue;
    if (!map.landmarks[observation.landmark_id].valid) continue;
    observations_of_frame[observation.frame_id].push_back(static_cast<int>(o));
  }
  std::vector<int> keyframes;
  for (size_t f = 0; f < map.frames.size(); ++f) {
    if (!observations_of_frame[f].empty()) keyframes.push_back(static_cast<int>(f));
  }
  // The limit on χ² that decides the flight: the threshold times a bound on the dof (every
  // keyframe with a normal, two each), since the segments' dof are known only once built.
  double chi2_limit = 0.0;
  if (options.decide_above_chi2_per_dof > 0.0) {
    int keyframes_with_normal = 0;
    for (int f : keyframes) keyframes_with_normal += map.frames[f].ground.valid ? 1 : 0;
    chi2_limit = options.decide_above_chi2_per_dof * 2.0 * keyframes_with_normal;
  }
  const std::vector<std::vector<int>> segments = Segments(keyframes, options.segment_keyframes);
  result.segments_in_map = static_cast<int>(segments.size());
  for (const std::vector<int>& segment : segments) {
    SegmentTest(map, segment, observations_of_frame, options).Run(chi2_limit, &result);
    if (result.decided_early) break;
  }
  if (result.num_segments > 0) {
    result.valid = true;
    result.sigma_px /= result.num_keyframes;
    result.sigma_normal_deg /= result.num_keyframes;
    result.measured_sigma_normal_deg /= result.num_keyframes;
    result.chi2 = result.reprojection_increase + result.normal_remaining;
    result.chi2_per_dof = result.chi2 / result.dof;
  }
  result.time_s = timer.ElapsedSeconds();
  return result;
}

void to_json(nlohmann::ordered_json& j, const NormalConsistency& result) {
  j = nlohmann::ordered_json{
      {"valid", result.valid},
      {"num_segments", result.num_segments},
      {"num_keyframes", result.num_keyframes},
      {"num_reprojection_residuals", result.num_reprojection_residuals},
      {"sigma_px", result.sigma_px},
      {"sigma_normal_deg", result.sigma_normal_deg},
      {"measured_sigma_normal_deg", result.measured_sigma_normal_deg},
      {"chi2", result.chi2},
      {"dof", result.dof},
      {"chi2_per_dof", result.chi2_per_dof},
      {"reprojection_increase", result.reprojection_increase},
      {"normal_remaining", result.normal_remaining},
      {"image_only_iterations", result.image_only_iterations},
      {"joint_iterations", result.joint_iterations},
      {"decided_early", result.decided_early},
      {"segments_in_map", result.segments_in_map},
      {"time_s", result.time_s},
  };
}

}  // namespace pavemap
