#include "ba/bundle_adjuster.h"

#include <ceres/loss_function.h>
#include <ceres/problem.h>
#include <ceres/solver.h>
#include <ceres/types.h>
#include <glog/logging.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>
#include <utility>
#include <vector>

#include "ba/cost_functions.h"
#include "ba/disjoint_sets.h"
#include "ba/pose_parameterization.h"
#include "ba/schur_ordering.h"
#include "core/median.h"
#include "core/progress.h"
#include "core/timer.h"

namespace pavemap {
namespace {

std::unique_ptr<ceres::LossFunction> MakeLoss(BaLoss loss, double scale) {
  switch (loss) {
    case BaLoss::kTrivial:
      return nullptr;
    case BaLoss::kHuber:
      return std::make_unique<ceres::HuberLoss>(scale);
    case BaLoss::kCauchy:
      return std::make_unique<ceres::CauchyLoss>(scale);
  }
  return nullptr;
}

int EffectiveThreads(int requested) {
  if (requested > 0) return requested;
  return std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

// Whitened squared reprojection error (the χ² value) of an observation; false when the
// point is at or behind the camera.
bool ChiSquare(const StereoRig& rig, const StereoObservation& observation,
               const Rigid3d& cam_from_world, const Eigen::Vector3d& point_in_world,
               double sqrt_weight, double disparity_weight, double* chi2) {
  const Eigen::Vector3d point_in_cam = cam_from_world * point_in_world;
  if (!(point_in_cam.z() > 1e-9)) return false;
  *chi2 = ReprojectionChiSquare(rig, observation.measurement, observation.has_right, point_in_cam,
                                sqrt_weight, disparity_weight);
  return true;
}

// The correction world_new_from_world_old of a frame optimised from `old_cam_from_world`.
Rigid3d Correction(const Rigid3d& new_cam_from_world, const Rigid3d& old_cam_from_world) {
  return new_cam_from_world.Inverse() * old_cam_from_world;
}

std::string TerminationName(ceres::TerminationType type) {
  return ceres::TerminationTypeToString(type);
}

// The scratch state of one Solve call; keeps BundleAdjuster itself const and reusable.
class FullBaRun {
 public:
  // `source` null: every observation is in the map. Otherwise see BundleAdjuster::Solve.
  FullBaRun(const BaOptions& options, const BaProblemConfig& config, SparseMap* map,
            ObservationSource* source, std::vector<char>* streamed_rejected,
            const std::function<void()>& before_other_frames)
      : options_(options),
        before_other_frames_(before_other_frames),
        config_(config),
        map_(map),
        source_(source),
        streamed_rejected_(streamed_rejected),
        rejected_(map->observations.size(), 0),
        optimised_landmark_(map->landmarks.size(), 0) {
    old_cam_from_world_.reserve(map_->frames.size());
    for (const MapFrame& frame : map_->frames) old_cam_from_world_.push_back(frame.cam_from_world);
    if (source_ != nullptr) {
      streamed_had_observation_.assign(map_->landmarks.size(), 0);
      streamed_observed_.assign(map_->landmarks.size(), 0);
    }
  }

  BaSummary Run() {
    Timer total;
    BaSummary summary;
    summary.normal_in_world_before = map_->normal_in_world.normalized();
    ChooseNormalWeight(&summary);
    summary.normal_factor_used = normal_weight_ > 0.0;
    RejectBehindCamera(&summary);
    const int segment_min = options_.segment_min_keyframes;
    if (segment_min > 0 && static_cast<int>(config_.frames().size()) >= segment_min) {
      SolveSegments(&summary);
    } else {
      SolveKeyframes(config_, nullptr, &summary);
    }
    summary.num_iterations = summary.first_solve.num_iterations + summary.second_solve.num_iterations;
    map_->normal_in_world.normalize();
    summary.normal_in_world_after = map_->normal_in_world;
    summary.normal_in_world_change_deg =
        std::acos(std::clamp(summary.normal_in_world_before.dot(summary.normal_in_world_after),
                             -1.0, 1.0)) *
        180.0 / M_PI;

    FollowKeyframeCorrections();
    if (before_other_frames_) before_other_frames_();
    Timer frames_timer;
    ReestimateOtherFrames(&summary);
    if (source_ != nullptr && !streamed_) RefineStreamedFrames(false, &summary);
    summary.frames_time_s = frames_timer.ElapsedSeconds();
    summary.num_landmarks_invalidated = RemoveRejectedObservations();
    summary.total_time_s = total.ElapsedSeconds();
    return summary;
  }

 private:
  bool InProblemFrames(int frame_id) const { return config_.HasFrame(frame_id); }

  // Computed where needed rather than stored: one double per observation of a long flight
  // is tens of MiB, and the function is cheap and exact (same value every time).
  double SqrtWeight(const StereoObservation& observation) const {
    return PyramidLevelSqrtWeight(observation.octave, options_.pyramid_scale_factor);
  }

  void RejectBehindCamera(BaSummary* summary) {
    for (size_t i = 0; i < map_->observations.size(); ++i) {
      const StereoObservation& observation = map_->observations[i];
      if (!InProblemFrames(observation.frame_id)) continue;
      const MapLandmark& landmark = map_->landmarks[observation.landmark_id];
      if (!landmark.valid) continue;
      const Eigen::Vector3d point_in_cam =
          map_->frames[observation.frame_id].cam_from_world * landmark.point_in_world;
      if (!(point_in_cam.z() > 1e-9)) {
        rejected_[i] = 1;
        ++summary->num_behind_camera_removed;
      }
    }
  }

  // The two solves and χ² tests of one keyframe problem (the whole problem, or a segment
  // with `anchor` flagging its frames held at the previous segment's solution): fills the
  // problem counts, the two solves, the outliers and the final cost of `part`.
  void SolveKeyframes(const BaProblemConfig& problem, const std::vector<char>* anchor,
                      BaSummary* part) {
    UseMeasuredSigma(0.0);
    Solve(problem, anchor, &part->first_solve, part);
    LogSolve("first solve", part->first_solve);
    if (options_.measure_pixel_sigma) {
      part->pixel_sigma_measured = MeasurePixelSigma(problem);
      UseMeasuredSigma(part->pixel_sigma_measured);
    }
    part->pixel_sigma_used = pixel_sigma_;
    part->normal_weight_in_solve = NormalWeightInSolve();
    // The second solve runs when the χ² test removed observations, or when the measured σ
    // changed the losses or the normal terms' weight.
    const bool sigma_changed =
        pixel_sigma_ != options_.pixel_sigma || noise_sigma_ != options_.pixel_sigma;
    const int rejected = options_.reject_outliers ? RejectOutliers(problem) : 0;
    part->num_outliers_removed = rejected;
    const bool second_solve = rejected > 0 || sigma_changed;
    if (second_solve) {
      LOG(INFO) << "ba: " << progress_label_ << rejected << " observations fail the chi2 test";
      Solve(problem, anchor, &part->second_solve, nullptr);
      LogSolve("second solve", part->second_solve);
      // As ORB-SLAM2's local BA: test again after the second solve and drop what still
      // fails (mostly observations of landmarks that had absorbed an outlier) without a
      // third solve.
      if (options_.reject_outliers) part->num_outliers_removed += RejectOutliers(problem);
    }
    part->initial_cost = part->first_solve.initial_cost;
    part->final_cost = second_solve ? part->second_solve.final_cost : part->first_solve.final_cost;
  }

  // A long BA says where it is (a 10-minute flight's BA takes minutes).
  void LogSolve(const char* which, const BaSolveSummary& solve) const {
    LOG(INFO) << "ba: " << progress_label_ << which << ": cost " << solve.initial_cost << " -> "
              << solve.final_cost << " in " << solve.num_iterations << " iterations, "
              << solve.time_s << " s";
  }

  // Long flights (BaOptions::segment_min_keyframes): the keyframes in time order, solved in
  // overlapping segments, each segment's first segment_fixed_keyframes held at the previous
  // segment's solution; n_w held at the keyframes' mean world normal. The summary's costs,
  // iterations and times are sums over the segments, its residual counts sums over the
  // segments' problems (the overlaps counted in each), its keyframes and landmarks distinct.
  void SolveSegments(BaSummary* summary) {
    if (config_.normal_in_world_free()) {
      Eigen::Vector3d normal_in_world;
      if (MeanWorldNormal(&normal_in_world)) map_->normal_in_world = normal_in_world;
    }
    const std::vector<int> frames(config_.frames().begin(), config_.frames().end());
    const int num = static_cast<int>(frames.size());
    const int length = options_.segment_keyframes;
    const int overlap = options_.segment_overlap_keyframes;
    const int fixed = options_.segment_fixed_keyframes;
    std::vector<char> anchor(map_->frames.size(), 0);
    solved_frame_.assign(map_->frames.size(), 0);
    old_point_in_world_.reserve(map_->landmarks.size());
    for (const MapLandmark& landmark : map_->landmarks) {
      old_point_in_world_.push_back(landmark.point_in_world);
    }
    std::vector<int> position(map_->frames.size(), -1);  // of each problem frame in `frames`
    for (int i = 0; i < num; ++i) position[frames[i]] = i;
    std::vector<char> held(map_->landmarks.size(), 0);
    std::vector<double> measured_sigmas;
    summary->num_segments = 0;
    for (int start = 0;; start += length - overlap) {
      const int end = std::min(num, start + length);
      BaProblemConfig segment;
      segment.SetAutomaticGauge(config_.automatic_gauge());
      segment.SetNormalInWorldFree(false);
      std::fill(anchor.begin(), anchor.end(), 0);
      for (int i = start; i < end; ++i) {
        const int frame_id = frames[i];
        segment.AddFrame(frame_id);
        if (config_.HasNormalTerm(frame_id)) segment.AddNormalTerm(frame_id);
        if (config_.IsConstantPose(frame_id)) segment.SetConstantPose(frame_id);
        if (start > 0 && i < start + fixed) {
          segment.SetConstantPose(frame_id);
          anchor[frame_id] = 1;
        }
      }
      // A landmark that an earlier segment optimised and that keyframes before this segment
      // see is held there: this segment lacks those observations, and re-fitting it to its
      // own keyframes alone would pull it away from them (a flight that passes the same road
      // twice, whose VO re-associates landmarks across the passes, is not banded: without
      // this, the 5400-frame back-and-forth replay's ATE doubled).
      std::fill(held.begin(), held.end(), 0);
      if (start > 0) {
        for (size_t i = 0; i < map_->observations.size(); ++i) {
          const StereoObservation& observation = map_->observations[i];
          const int at = position[observation.frame_id];
          if (rejected_[i] || at < 0 || at >= start) continue;
          if (optimised_landmark_[observation.landmark_id]) held[observation.landmark_id] = 1;
        }
      }
      held_landmark_ = &held;
      BaSummary part;
      progress_label_ = "segment " + std::to_string(summary->num_segments + 1) + " (keyframes " +
                        std::to_string(start + 1) + "-" + std::to_string(end) + " of " +
                        std::to_string(num) + "): ";
      SolveKeyframes(segment, &anchor, &part);
      progress_label_.clear();
      held_landmark_ = nullptr;
      AddSolve(part.first_solve, &summary->first_solve);
      AddSolve(part.second_solve, &summary->second_solve);
      summary->initial_cost += part.initial_cost;
      summary->final_cost += part.final_cost;
      summary->num_outliers_removed += part.num_outliers_removed;
      summary->num_constant_keyframes += part.num_constant_keyframes;
      summary->num_stereo_residuals += part.num_stereo_residuals;
      summary->num_mono_residuals += part.num_mono_residuals;
      summary->num_normal_residuals += part.num_normal_residuals;
      if (summary->linear_solver.empty()) summary->linear_solver = part.linear_solver;
      summary->ceres_threads = part.ceres_threads;
      if (part.pixel_sigma_measured > 0.0) measured_sigmas.push_back(part.pixel_sigma_measured);
      ++summary->num_segments;
      if (end == num) break;
      PropagateCorrection(frames, position, end);
    }
    // The frame re-estimation, which spans the segments, uses their median σ.
    summary->pixel_sigma_measured = Median(measured_sigmas);
    UseMeasuredSigma(summary->pixel_sigma_measured);
    summary->pixel_sigma_used = pixel_sigma_;
    summary->normal_weight_in_solve = NormalWeightInSolve();
    summary->num_keyframes =
        static_cast<int>(std::count(solved_frame_.begin(), solved_frame_.end(), 1));
    summary->num_landmarks = 0;
    for (size_t i = 0; i < optimised_landmark_.size(); ++i) {
      if (optimised_landmark_[i] && map_->landmarks[i].valid) ++summary->num_landmarks;
    }
  }

  // Before the next segment: the keyframes from frames[end] on, and the landmarks not yet
  // optimised that they see, take the correction of the segment's last keyframe, so the next
  // segment starts where this one left the trajectory (otherwise its first solve starts from
  // a step between moved landmarks and unmoved keyframes, and its χ² test rejects good
  // observations). Rigid, from the VO's poses: the later keyframes stay as consistent with
  // each other and their landmarks as the VO left them.
  void PropagateCorrection(const std::vector<int>& frames, const std::vector<int>& position,
                           int end) {
    const int last = frames[end - 1];
    const Rigid3d world_new_from_world_old =
        Correction(map_->frames[last].cam_from_world, old_cam_from_world_[last]);
    const Rigid3d world_old_from_world_new = world_new_from_world_old.Inverse();
    for (size_t i = end; i < frames.size(); ++i) {
      map_->frames[frames[i]].cam_from_world =
          old_cam_from_world_[frames[i]] * world_old_from_world_new;
    }
    std::vector<char> moved(map_->landmarks.size(), 0);
    for (size_t i = 0; i < map_->observations.size(); ++i) {
      const StereoObservation& observation = map_->observations[i];
      const int landmark_id = observation.landmark_id;
      if (position[observation.frame_id] < end || optimised_landmark_[landmark_id] ||
          moved[landmark_id]) {
        continue;
      }
      map_->landmarks[landmark_id].point_in_world =
          world_new_from_world_old * old_point_in_world_[landmark_id];
      moved[landmark_id] = 1;
    }
  }

  // Sums a segment's solve into the total (a solve that did not run is skipped).
  static void AddSolve(const BaSolveSummary& part, BaSolveSummary* total) {
    if (part.termination.empty()) return;
    if (total->termination.empty()) {
      *total = part;
      return;
    }
    total->initial_cost += part.initial_cost;
    total->final_cost += part.final_cost;
    total->num_iterations += part.num_iterations;
    total->time_s += part.time_s;
    if (part.termination != "CONVERGENCE" && part.termination != "EMPTY_PROBLEM") {
      total->termination = part.termination;
    }
    total->usable = total->usable && part.usable;
    if (part.schur_structure != total->schur_structure) total->schur_structure = "mixed";
  }

  // The mean over the problem keyframes with a normal term of R_kᵀ n_k: the least-squares
  // n_w for the current attitudes. False when there is none.
  bool MeanWorldNormal(Eigen::Vector3d* normal_in_world) const {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int frame_id : config_.frames()) {
      const MapFrame& frame = map_->frames[frame_id];
      if (!frame.ground.valid || !config_.HasNormalTerm(frame_id)) continue;
      sum += frame.cam_from_world.rotation.toRotationMatrix().transpose() *
             frame.ground.normal_in_cam.normalized();
    }
    if (sum.norm() == 0.0) return false;
    *normal_in_world = sum.normalized();
    return true;
  }

  // Marks which landmarks have enough distinct problem frames among the live observations
  // (and, with `anchor`, at least one observation from a frame that is not an anchor: a
  // landmark seen only by held frames constrains nothing and keeps its earlier solution).
  std::vector<char> LandmarksInProblem(const BaProblemConfig& problem,
                                       const std::vector<char>* anchor) const {
    std::vector<std::pair<int, int>> landmark_frames;
    std::vector<char> seen_by_free;
    if (anchor != nullptr) seen_by_free.assign(map_->landmarks.size(), 0);
    for (size_t i = 0; i < map_->observations.size(); ++i) {
      const StereoObservation& observation = map_->observations[i];
      if (rejected_[i] || !problem.HasFrame(observation.frame_id)) continue;
      if (!map_->landmarks[observation.landmark_id].valid) continue;
      landmark_frames.emplace_back(observation.landmark_id, observation.frame_id);
      if (anchor != nullptr && !(*anchor)[observation.frame_id]) {
        seen_by_free[observation.landmark_id] = 1;
      }
    }
    std::sort(landmark_frames.begin(), landmark_frames.end());
    landmark_frames.erase(std::unique(landmark_frames.begin(), landmark_frames.end()),
                          landmark_frames.end());
    std::vector<int> count(map_->landmarks.size(), 0);
    for (const auto& [landmark_id, frame_id] : landmark_frames) ++count[landmark_id];
    std::vector<char> in_problem(map_->landmarks.size(), 0);
    for (size_t i = 0; i < count.size(); ++i) {
      in_problem[i] = count[i] >= options_.min_landmark_keyframes ? 1 : 0;
      if (anchor != nullptr && !seen_by_free[i]) in_problem[i] = 0;
    }
    return in_problem;
  }

  // λ of this solve: the option, or (kAuto) estimated from the residuals of the keyframes'
  // normals against their mean world normal, which then also starts n_w when it is free.
  void ChooseNormalWeight(BaSummary* summary) {
    normal_weight_ = options_.normal_weight;
    summary->normal_weight_used = normal_weight_;
    if (options_.normal_weight <= 0.0 || options_.normal_weight_mode != NormalWeightMode::kAuto) {
      return;
    }
    std::vector<int> frames;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (int frame_id : config_.frames()) {  // ascending = time order
      const MapFrame& frame = map_->frames[frame_id];
      if (!frame.ground.valid || !config_.HasNormalTerm(frame_id)) continue;
      frames.push_back(frame_id);
      sum += frame.cam_from_world.rotation.toRotationMatrix().transpose() *
             frame.ground.normal_in_cam.normalized();
    }
    if (frames.empty() || sum.norm() == 0.0) return;
    const Eigen::Vector3d normal_in_world =
        config_.normal_in_world_free() ? Eigen::Vector3d(sum.normalized())
                                       : Eigen::Vector3d(map_->normal_in_world.normalized());
    std::vector<Eigen::Vector2d> residuals;
    for (int frame_id : frames) {
      const MapFrame& frame = map_->frames[frame_id];
      residuals.push_back(NormalResidual(frame.cam_from_world.rotation.toRotationMatrix(),
                                         normal_in_world, frame.ground.normal_in_cam));
    }
    const NormalWeightEstimate estimate =
        EstimateNormalWeight(residuals, kMinNormalSigmaRad, kMaxNormalWeight);
    summary->normal_sigma_deg = estimate.sigma_rad * 180.0 / M_PI;
    summary->normal_tau = estimate.tau;
    if (!estimate.valid) return;
    normal_weight_ = estimate.weight;
    summary->normal_weight_used = normal_weight_;
    if (config_.normal_in_world_free()) map_->normal_in_world = normal_in_world;
  }

  // Builds the problem over the live observations of `problem`'s frames and solves it in
  // place; with `summary`, fills its problem counts.
  void Solve(const BaProblemConfig& problem_config, const std::vector<char>* anchor,
             BaSolveSummary* solve_summary, BaSummary* summary) {
    const std::vector<char> landmark_in_problem = LandmarksInProblem(problem_config, anchor);
    const StereoRig& rig = map_->rig;

    // The cost functions are owned here, not by the problem: a problem that owns them keeps
    // a hash map entry per residual block to count references (~40 bytes per residual, the
    // full BA has a million). Declared before the problem, so they outlive it.
    std::vector<std::unique_ptr<ceres::CostFunction>> cost_functions;
    size_t max_residuals = problem_config.frames().size();
    for (size_t i = 0; i < map_->observations.size(); ++i) {
      if (!rejected_[i] && problem_config.HasFrame(map_->observations[i].frame_id)) ++max_residuals;
    }
    cost_functions.reserve(max_residuals);
    const auto own = [&cost_functions](ceres::CostFunction* cost) {
      cost_functions.emplace_back(cost);
      return cost;
    };
    ceres::Problem::Options problem_options;
    problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    problem_options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
    ceres::Problem problem(problem_options);
    const std::unique_ptr<ceres::LossFunction> reprojection_loss =
        MakeLoss(options_.reprojection_loss, options_.reprojection_loss_scale * pixel_sigma_);
    const std::unique_ptr<ceres::LossFunction> normal_loss = std::make_unique<ceres::ScaledLoss>(
        new ceres::HuberLoss(options_.normal_loss_scale), NormalWeightInSolve(),
        ceres::TAKE_OWNERSHIP);

    // Reprojection residuals, in observation order (deterministic problem layout).
    std::vector<int> frame_residuals(map_->frames.size(), 0);
    int num_stereo = 0;
    int num_mono = 0;
    DisjointSets groups(static_cast<int>(map_->frames.size()));
    std::vector<int> landmark_first_frame(map_->landmarks.size(), -1);
    std::vector<double*> problem_landmarks;  // for the Schur ordering
    for (size_t i = 0; i < map_->observations.size(); ++i) {
      const StereoObservation& observation = map_->observations[i];
      if (rejected_[i] || !problem_config.HasFrame(observation.frame_id)) continue;
      if (!landmark_in_problem[observation.landmark_id]) continue;
      MapFrame& frame = map_->frames[observation.frame_id];
      MapLandmark& landmark = map_->landmarks[observation.landmark_id];
      AddPoseParameterBlocks(&problem, &frame.cam_from_world);
      if (observation.has_right) {
        problem.AddResidualBlock(own(StereoReprojectionCost::Create(
                                     rig, observation.measurement, SqrtWeight(observation),
                                     options_.stereo_disparity_weight)),
                                 reprojection_loss.get(), Rotation(&frame.cam_from_world),
                                 Translation(&frame.cam_from_world),
                                 landmark.point_in_world.data());
        ++num_stereo;
      } else {
        problem.AddResidualBlock(
            own(MonoReprojectionCost::Create(rig, observation.measurement.head<2>(),
                                             SqrtWeight(observation))),
            reprojection_loss.get(), Rotation(&frame.cam_from_world),
            Translation(&frame.cam_from_world), landmark.point_in_world.data());
        ++num_mono;
      }
      optimised_landmark_[observation.landmark_id] = 1;
      ++frame_residuals[observation.frame_id];
      int& first = landmark_first_frame[observation.landmark_id];
      if (first < 0) {
        first = observation.frame_id;
        problem_landmarks.push_back(landmark.point_in_world.data());
      } else {
        groups.Union(first, observation.frame_id);
      }
    }

    // Normal residuals on the frames that are in the problem.
    int num_normal = 0;
    const bool use_normals = options_.normal_weight > 0.0;
    if (use_normals) {
      for (int frame_id : problem_config.frames()) {
        MapFrame& frame = map_->frames[frame_id];
        if (frame_residuals[frame_id] == 0 || !frame.ground.valid ||
            !problem_config.HasNormalTerm(frame_id)) {
          continue;
        }
        if (num_normal == 0) AddUnitVectorParameterBlock(&problem, &map_->normal_in_world);
        problem.AddResidualBlock(own(GroundNormalCost::Create(frame.ground.normal_in_cam)),
                                 normal_loss.get(), Rotation(&frame.cam_from_world),
                                 map_->normal_in_world.data());
        ++num_normal;
      }
      if (num_normal > 0 && !problem_config.normal_in_world_free()) {
        problem.SetParameterBlockConstant(map_->normal_in_world.data());
      }
    }
    // Segmented: landmarks an earlier segment optimised that keyframes before this segment
    // also see stay where that segment put them (see SolveSegments).
    if (held_landmark_ != nullptr) {
      for (size_t l = 0; l < held_landmark_->size(); ++l) {
        if ((*held_landmark_)[l] && landmark_in_problem[l] &&
            problem.HasParameterBlock(map_->landmarks[l].point_in_world.data())) {
          problem.SetParameterBlockConstant(map_->landmarks[l].point_in_world.data());
        }
      }
    }

    // Constant poses: the user's, then one per connected group (the gauge).
    std::vector<char> group_has_constant(map_->frames.size(), 0);
    int num_frames = 0;
    int num_constant = 0;
    for (int frame_id : problem_config.frames()) {
      if (frame_residuals[frame_id] == 0) continue;
      ++num_frames;
      if (!solved_frame_.empty()) solved_frame_[frame_id] = 1;
      if (problem_config.IsConstantPose(frame_id)) {
        group_has_constant[groups.Find(frame_id)] = 1;
      }
    }
    for (int frame_id : problem_config.frames()) {  // ascending: each group's earliest first
      if (frame_residuals[frame_id] == 0) continue;
      const int group = groups.Find(frame_id);
      bool constant = problem_config.IsConstantPose(frame_id);
      if (!constant && problem_config.automatic_gauge() && !group_has_constant[group]) {
        constant = true;
        group_has_constant[group] = 1;
      }
      if (constant) {
        SetPoseConstant(&problem, &map_->frames[frame_id].cam_from_world);
        // A segment's anchors are not counted: they were free in the previous segment.
        if (anchor == nullptr || !(*anchor)[frame_id]) ++num_constant;
      }
    }

    if (summary != nullptr) {
      summary->num_keyframes = num_frames;
      summary->num_constant_keyframes = num_constant;
      summary->num_stereo_residuals = num_stereo;
      summary->num_mono_residuals = num_mono;
      summary->num_normal_residuals = num_normal;
      int num_landmarks = 0;
      for (size_t i = 0; i < landmark_in_problem.size(); ++i) {
        if (landmark_in_problem[i] && map_->landmarks[i].valid) ++num_landmarks;
      }
      summary->num_landmarks = num_landmarks;
    }
    if (problem.NumResidualBlocks() == 0) {
      solve_summary->usable = true;
      solve_summary->termination = "EMPTY_PROBLEM";
      return;
    }

    ceres::Solver::Options solver_options;
    const int free_frames = num_frames - num_constant;
    BaLinearSolver choice = options_.linear_solver;
    if (choice == BaLinearSolver::kAuto) {
      choice = free_frames >= options_.iterative_schur_min_keyframes
                   ? BaLinearSolver::kIterativeSchur
                   : BaLinearSolver::kSparseSchur;
    }
    if (choice == BaLinearSolver::kSparseSchur &&
        solver_options.sparse_linear_algebra_library_type == ceres::NO_SPARSE) {
      choice = BaLinearSolver::kIterativeSchur;  // Ceres built without a sparse library
    }
    if (choice == BaLinearSolver::kSparseSchur) {
      solver_options.linear_solver_type = ceres::SPARSE_SCHUR;
    } else {
      solver_options.linear_solver_type = ceres::ITERATIVE_SCHUR;
      solver_options.preconditioner_type = ceres::SCHUR_JACOBI;
    }
    // Deterministic: one Ceres thread, since its multithreaded Schur elimination and
    // gradient sums add in scheduling order (see BaOptions::deterministic).
    solver_options.num_threads =
        options_.deterministic ? 1 : EffectiveThreads(options_.num_threads);
    std::vector<double*> last;
    if (problem.HasParameterBlock(map_->normal_in_world.data())) {
      last.push_back(map_->normal_in_world.data());
    }
    solver_options.linear_solver_ordering =
        LandmarksFirstOrdering(problem, problem_landmarks, last);
    solver_options.max_num_iterations = options_.max_num_iterations;
    solver_options.function_tolerance = options_.function_tolerance;
    solver_options.gradient_tolerance = options_.gradient_tolerance;
    solver_options.parameter_tolerance = options_.parameter_tolerance;
    solver_options.logging_type = ceres::SILENT;
    solver_options.minimizer_progress_to_stdout = false;

    ceres::Solver::Summary ceres_summary;
    ceres::Solve(solver_options, &problem, &ceres_summary);
    solve_summary->initial_cost = ceres_summary.initial_cost;
    solve_summary->final_cost = ceres_summary.final_cost;
    solve_summary->num_iterations =
        ceres_summary.num_successful_steps + ceres_summary.num_unsuccessful_steps;
    solve_summary->time_s = ceres_summary.total_time_in_seconds;
    solve_summary->termination = TerminationName(ceres_summary.termination_type);
    solve_summary->usable = ceres_summary.IsSolutionUsable();
    solve_summary->schur_structure = ceres_summary.schur_structure_used;
    if (summary != nullptr) {
      summary->linear_solver = ceres::LinearSolverTypeToString(solver_options.linear_solver_type);
      summary->ceres_threads = solver_options.num_threads;
    }
    for (MapFrame& frame : map_->frames) frame.cam_from_world.rotation.normalize();
  }

  // The σ and the unit of what follows from a measured σ; 0 (not measured): pixel_sigma.
  void UseMeasuredSigma(double measured) {
    noise_sigma_ = options_.pixel_sigma;
    pixel_sigma_ = options_.pixel_sigma;
    if (!(measured > 0.0)) return;
    noise_sigma_ = std::clamp(measured, options_.min_pixel_sigma, options_.pixel_sigma);
    pixel_sigma_ = std::clamp(options_.measured_sigma_factor * measured, options_.min_pixel_sigma,
                              options_.pixel_sigma);
  }

  // λ as the normal residuals' weight against the reprojection residuals. λ (normal_weight,
  // or estimated as 1 / (τ σ_n²)) is the information of a normal residual, and the
  // reprojection residuals are whitened for a 1-px σ; their information is really 1 / σ²,
  // so the normal terms weigh λ σ² against them (as in the normal test,
  // normal_consistency.h). With 1-px corners that is λ; aligned features (σ ≈ 0.03–0.05 px)
  // would otherwise hold the tilt ~500 times more to the frame normals than the images
  // warrant.
  double NormalWeightInSolve() const { return normal_weight_ * noise_sigma_ * noise_sigma_; }

  // The χ² bound of `observation` at the current pixel σ.
  double Chi2Threshold(const StereoObservation& observation) const {
    const double chi2 = observation.has_right ? options_.chi2_stereo : options_.chi2_mono;
    return chi2 * pixel_sigma_ * pixel_sigma_;
  }

  // Calls visit(i, observation, in_front, chi2) for every live observation i of `problem`'s
  // frames whose landmark a solve optimised (a landmark outside the problem was placed by
  // this very observation: nothing to test it against), with its χ² at the current solution.
  template <typename Visit>
  void ForEachTestedObservation(const BaProblemConfig& problem, Visit visit) const {
    for (size_t i = 0; i < map_->observations.size(); ++i) {
      const StereoObservation& observation = map_->observations[i];
      if (rejected_[i] || !problem.HasFrame(observation.frame_id)) continue;
      if (!optimised_landmark_[observation.landmark_id]) continue;
      const MapLandmark& landmark = map_->landmarks[observation.landmark_id];
      if (!landmark.valid) continue;
      double chi2 = 0.0;
      const bool in_front =
          ChiSquare(map_->rig, observation, map_->frames[observation.frame_id].cam_from_world,
                    landmark.point_in_world, SqrtWeight(observation),
                    options_.stereo_disparity_weight, &chi2);
      visit(i, observation, in_front, chi2);
    }
  }

  // σ of one whitened residual component over the live observations of `problem` at the
  // current solution; 0 when they are too few to say. The median of chi2 / (median of the
  // χ² distribution of the observation's dof) is robust to the outliers the χ² test is
  // about to remove; the residuals of a fitted problem are smaller than the errors by the
  // parameters fitted, hence the factor residuals / (residuals - parameters).
  double MeasurePixelSigma(const BaProblemConfig& problem) const {
    constexpr double kChi2MedianStereo = 2.36597;  // χ²(3) median
    constexpr double kChi2MedianMono = 1.38629;    // χ²(2) median
    constexpr size_t kMinObservations = 30;
    std::vector<double> normalised;
    std::vector<char> landmark_seen(map_->landmarks.size(), 0);
    std::vector<char> frame_seen(map_->frames.size(), 0);
    double num_residuals = 0.0;
    double num_parameters = 0.0;
    ForEachTestedObservation(problem, [&](size_t, const StereoObservation& observation,
                                          bool in_front, double chi2) {
      if (!in_front) return;
      normalised.push_back(chi2 / (observation.has_right ? kChi2MedianStereo : kChi2MedianMono));
      num_residuals += observation.has_right ? 3.0 : 2.0;
      if (!landmark_seen[observation.landmark_id]) {
        landmark_seen[observation.landmark_id] = 1;
        num_parameters += 3.0;
      }
      if (!frame_seen[observation.frame_id]) {
        frame_seen[observation.frame_id] = 1;
        num_parameters += 6.0;
      }
    });
    if (normalised.size() < kMinObservations || num_residuals <= num_parameters) return 0.0;
    return std::sqrt(Median(std::move(normalised)) * num_residuals /
                     (num_residuals - num_parameters));
  }

  // χ² test of every live observation in the problem frames; returns how many it rejected.
  int RejectOutliers(const BaProblemConfig& problem) {
    int rejected = 0;
    ForEachTestedObservation(problem, [&](size_t i, const StereoObservation& observation,
                                          bool in_front, double chi2) {
      if (!in_front || chi2 > Chi2Threshold(observation)) {
        rejected_[i] = 1;
        ++rejected;
      }
    });
    return rejected;
  }

  // Landmarks that were never in a solve (seen by too few problem frames) move rigidly with
  // the first problem frame that observes them, so they stay consistent with its new pose.
  void FollowKeyframeCorrections() {
    std::vector<char> moved(map_->landmarks.size(), 0);
    for (size_t i = 0; i < map_->observations.size(); ++i) {
      const StereoObservation& observation = map_->observations[i];
      if (rejected_[i] || !InProblemFrames(observation.frame_id)) continue;
      const int landmark_id = observation.landmark_id;
      if (optimised_landmark_[landmark_id] || moved[landmark_id]) continue;
      MapLandmark& landmark = map_->landmarks[landmark_id];
      if (!landmark.valid) continue;
      const Rigid3d world_new_from_world_old =
          Correction(map_->frames[observation.frame_id].cam_from_world,
                     old_cam_from_world_[observation.frame_id]);
      // Segmented, the point may have been moved ahead of a segment (PropagateCorrection):
      // start from the VO's, as without segments.
      const Eigen::Vector3d& old_point = old_point_in_world_.empty()
                                             ? landmark.point_in_world
                                             : old_point_in_world_[landmark_id];
      landmark.point_in_world = world_new_from_world_old * old_point;
      moved[landmark_id] = 1;
    }
  }

  // Frames outside the problem: interpolated correction of the neighbouring problem frames,
  // then (with enough observations) a pose-only optimisation against the optimised map.
  void ReestimateOtherFrames(BaSummary* summary) {
    const int num_frames = static_cast<int>(map_->frames.size());
    std::vector<int> problem_frames(config_.frames().begin(), config_.frames().end());
    if (problem_frames.empty()) return;
    std::vector<int> others;
    for (int i = 0; i < num_frames; ++i) {
      if (!InProblemFrames(i)) others.push_back(i);
    }
    if (others.empty()) return;

    // Interpolated corrections (sequential, cheap).
    for (int frame_id : others) {
      const auto next = std::upper_bound(problem_frames.begin(), problem_frames.end(), frame_id);
      const int next_id = next == problem_frames.end() ? -1 : *next;
      const int prev_id = next == problem_frames.begin() ? -1 : *(next - 1);
      Rigid3d correction;
      if (prev_id >= 0 && next_id >= 0) {
        const double t0 = map_->frames[prev_id].timestamp_s;
        const double t1 = map_->frames[next_id].timestamp_s;
        const double t = t1 > t0 ? std::clamp((map_->frames[frame_id].timestamp_s - t0) / (t1 - t0),
                                              0.0, 1.0)
                                 : 0.0;
        correction = Interpolate(
            Correction(map_->frames[prev_id].cam_from_world, old_cam_from_world_[prev_id]),
            Correction(map_->frames[next_id].cam_from_world, old_cam_from_world_[next_id]), t);
      } else {
        const int anchor = prev_id >= 0 ? prev_id : next_id;
        correction = Correction(map_->frames[anchor].cam_from_world, old_cam_from_world_[anchor]);
      }
      map_->frames[frame_id].cam_from_world =
          old_cam_from_world_[frame_id] * correction.Inverse();
    }
    if (source_ != nullptr) {
      RefineStreamedFrames(options_.refine_non_keyframes, summary);
      summary->num_frames_interpolated =
          static_cast<int>(others.size()) - summary->num_frames_refined;
      return;
    }
    if (!options_.refine_non_keyframes) {
      summary->num_frames_interpolated = static_cast<int>(others.size());
      return;
    }

    std::vector<std::vector<const StereoObservation*>> observations_of_frame(num_frames);
    std::vector<std::vector<int>> ids_of_frame(num_frames);
    for (size_t i = 0; i < map_->observations.size(); ++i) {
      const StereoObservation& observation = map_->observations[i];
      if (rejected_[i] || !IsRefinementObservation(observation)) continue;
      observations_of_frame[observation.frame_id].push_back(&observation);
      ids_of_frame[observation.frame_id].push_back(static_cast<int>(i));
    }
    std::vector<int> frames_with_observations;
    std::vector<std::vector<const StereoObservation*>> observations_of_refined;
    for (int frame_id : others) {
      if (observations_of_frame[frame_id].empty()) continue;
      frames_with_observations.push_back(frame_id);
      observations_of_refined.push_back(std::move(observations_of_frame[frame_id]));
    }
    std::vector<std::vector<char>> outliers;
    const std::vector<char> refined =
        RefineFrames(frames_with_observations, observations_of_refined, &outliers);
    for (size_t k = 0; k < frames_with_observations.size(); ++k) {
      if (!refined[k]) continue;
      const std::vector<int>& ids = ids_of_frame[frames_with_observations[k]];
      for (size_t j = 0; j < ids.size(); ++j) {
        if (outliers[k][j]) rejected_[ids[j]] = 1;
      }
      CountRefined(outliers[k], summary);
    }
    summary->num_frames_interpolated = static_cast<int>(others.size()) - summary->num_frames_refined;
  }

  // Whether a frame's observation takes part in its pose-only re-estimation.
  bool IsRefinementObservation(const StereoObservation& observation) const {
    if (InProblemFrames(observation.frame_id)) return false;
    // Only landmarks the BA optimised: the others carry the VO's error unchanged.
    if (!optimised_landmark_[observation.landmark_id]) return false;
    return map_->landmarks[observation.landmark_id].valid;
  }

  void CountRefined(const std::vector<char>& outliers, BaSummary* summary) const {
    ++summary->num_frames_refined;
    summary->num_frame_outliers_removed +=
        static_cast<int>(std::count(outliers.begin(), outliers.end(), 1));
  }

  // Pose-only re-estimation of `frames` (frames[k]'s observations in observations[k]).
  // Each frame is an independent problem writing only its own pose and its own outlier flags,
  // so a static split over threads is deterministic. Returns per frame whether it was refined;
  // (*outliers)[k] flags frame k's observations (meaningful when refined).
  std::vector<char> RefineFrames(
      const std::vector<int>& frames,
      const std::vector<std::vector<const StereoObservation*>>& observations,
      std::vector<std::vector<char>>* outliers) {
    std::vector<char> refined(frames.size(), 0);
    outliers->assign(frames.size(), {});
    if (frames.empty()) return refined;
    const int requested =
        options_.frame_threads > 0 ? options_.frame_threads : EffectiveThreads(options_.num_threads);
    const int num_threads = std::min<int>(requested, static_cast<int>(frames.size()));
    auto work = [&](int thread) {
      for (size_t k = thread; k < frames.size(); k += num_threads) {
        refined[k] = RefineFrame(frames[k], observations[k], &(*outliers)[k]);
      }
    };
    std::vector<std::thread> threads;
    for (int thread = 1; thread < num_threads; ++thread) threads.emplace_back(work, thread);
    work(0);
    for (std::thread& thread : threads) thread.join();
    return refined;
  }

  // The streamed variant: reads the source once, in batches of whole frames, refines each
  // batch (RefineFrames, when `refine`) and flags every streamed observation. The problem
  // frames' observations are the map's (checked one by one) and take their flags from
  // rejected_. Run() calls it too when there was nothing to re-estimate, for the flags.
  void RefineStreamedFrames(bool refine, BaSummary* summary) {
    streamed_ = true;
    // A batch is a few tens of frames: enough work for the threads, little memory.
    constexpr size_t kBatchObservations = 1 << 15;
    const int num_frames = static_cast<int>(map_->frames.size());
    streamed_rejected_->clear();
    std::vector<StereoObservation> chunk;
    std::vector<StereoObservation> batch;
    std::vector<uint64_t> batch_index;  // each batch observation's position in the stream
    std::vector<int> batch_frames;
    std::vector<size_t> frame_begin;  // per batch frame: its first batch observation
    ProgressReporter progress("ba: re-estimating the other frames, up to frame", num_frames);
    auto process_batch = [&] {
      if (batch_frames.empty()) return;
      frame_begin.push_back(batch.size());
      // Pointers into `batch`, which does not change until the batch is done.
      std::vector<std::vector<const StereoObservation*>> observations(batch_frames.size());
      for (size_t f = 0; f < batch_frames.size(); ++f) {
        for (size_t j = frame_begin[f]; j < frame_begin[f + 1]; ++j) {
          observations[f].push_back(&batch[j]);
        }
      }
      std::vector<std::vector<char>> outliers;
      const std::vector<char> refined = RefineFrames(batch_frames, observations, &outliers);
      progress.Update(batch_frames.back() + 1);
      for (size_t f = 0; f < batch_frames.size(); ++f) {
        for (size_t j = frame_begin[f]; j < frame_begin[f + 1]; ++j) {
          const bool outlier = refined[f] && outliers[f][j - frame_begin[f]];
          if (outlier) {
            (*streamed_rejected_)[batch_index[j]] = 1;
          } else {
            streamed_observed_[batch[j].landmark_id] = 1;
          }
        }
        if (refined[f]) CountRefined(outliers[f], summary);
      }
      batch.clear();
      batch_index.clear();
      batch_frames.clear();
      frame_begin.clear();
    };

    size_t next_in_map = 0;
    int last_frame = -1;
    while (source_->Next(&chunk)) {
      for (const StereoObservation& observation : chunk) {
        const uint64_t index = streamed_rejected_->size();
        streamed_rejected_->push_back(0);
        if (observation.frame_id < 0 || observation.frame_id >= num_frames ||
            observation.landmark_id < 0 ||
            observation.landmark_id >= static_cast<int>(map_->landmarks.size())) {
          throw std::invalid_argument("streamed observation " + std::to_string(index) +
                                      " refers to frame " + std::to_string(observation.frame_id) +
                                      " / landmark " + std::to_string(observation.landmark_id) +
                                      " outside the map");
        }
        if (observation.frame_id < last_frame) {
          throw std::invalid_argument("streamed observation " + std::to_string(index) +
                                      " of frame " + std::to_string(observation.frame_id) +
                                      " follows frame " + std::to_string(last_frame) +
                                      ": the stream must be in frame order");
        }
        last_frame = observation.frame_id;
        if (InProblemFrames(observation.frame_id)) {
          if (next_in_map >= map_->observations.size() ||
              map_->observations[next_in_map].frame_id != observation.frame_id ||
              map_->observations[next_in_map].landmark_id != observation.landmark_id) {
            throw std::invalid_argument(
                "streamed observation " + std::to_string(index) +
                " of a problem frame is not the map's next observation: the map must hold "
                "exactly the problem frames' observations, in the stream's order");
          }
          (*streamed_rejected_)[index] = rejected_[next_in_map++];
          continue;
        }
        streamed_had_observation_[observation.landmark_id] = 1;
        if (!refine || !IsRefinementObservation(observation)) {
          streamed_observed_[observation.landmark_id] = 1;
          continue;
        }
        if (batch_frames.empty() || batch_frames.back() != observation.frame_id) {
          if (batch.size() >= kBatchObservations) process_batch();
          batch_frames.push_back(observation.frame_id);
          frame_begin.push_back(batch.size());
        }
        batch.push_back(observation);
        batch_index.push_back(index);
      }
    }
    process_batch();
    if (refine) {
      progress.Update(num_frames);
      progress.Finish();
    }
    if (next_in_map != map_->observations.size()) {
      throw std::invalid_argument("the stream ended before the map's observation " +
                                  std::to_string(next_in_map) +
                                  ": the map must hold exactly the problem frames' observations");
    }
  }

  // Pose-only optimisation of one frame (paper Eq. 7 with n_w constant). Returns false, and
  // leaves the interpolated pose, when too few observations remain inliers; otherwise
  // (*outlier)[k] says whether observations[k] is rejected.
  bool RefineFrame(int frame_id, const std::vector<const StereoObservation*>& observations,
                   std::vector<char>* outlier_flags) {
    if (static_cast<int>(observations.size()) < std::max(1, options_.min_frame_observations)) {
      return false;
    }
    MapFrame& frame = map_->frames[frame_id];
    const Rigid3d interpolated = frame.cam_from_world;
    const StereoRig& rig = map_->rig;
    std::vector<char>& outlier = *outlier_flags;
    outlier.assign(observations.size(), 0);
    const std::unique_ptr<ceres::LossFunction> reprojection_loss =
        MakeLoss(options_.reprojection_loss, options_.reprojection_loss_scale * pixel_sigma_);
    const std::unique_ptr<ceres::LossFunction> normal_loss = std::make_unique<ceres::ScaledLoss>(
        new ceres::HuberLoss(options_.normal_loss_scale), NormalWeightInSolve(),
        ceres::TAKE_OWNERSHIP);
    int inliers = 0;
    // The cost functions are made once and shared by the rounds (each round's problem holds
    // the inliers of the previous one): half the allocations of this, the BA's most
    // allocation-heavy loop.
    std::vector<std::unique_ptr<ceres::CostFunction>> costs(observations.size());
    std::unique_ptr<ceres::CostFunction> normal_cost;
    for (int round = 0; round < options_.frame_rounds; ++round) {
      ceres::Problem::Options problem_options;
      problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
      problem_options.cost_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
      ceres::Problem problem(problem_options);
      AddPoseParameterBlocks(&problem, &frame.cam_from_world);
      int num_residuals = 0;
      for (size_t k = 0; k < observations.size(); ++k) {
        if (outlier[k]) continue;
        if (costs[k] == nullptr) {
          const StereoObservation& observation = *observations[k];
          const Eigen::Vector3d& point = map_->landmarks[observation.landmark_id].point_in_world;
          const double sqrt_weight = SqrtWeight(observation);
          costs[k].reset(observation.has_right
                             ? StereoReprojectionPoseOnlyCost::Create(
                                   rig, observation.measurement, point, sqrt_weight,
                                   options_.stereo_disparity_weight)
                             : MonoReprojectionPoseOnlyCost::Create(
                                   rig, observation.measurement.head<2>(), point, sqrt_weight));
        }
        problem.AddResidualBlock(costs[k].get(), reprojection_loss.get(),
                                 Rotation(&frame.cam_from_world),
                                 Translation(&frame.cam_from_world));
        ++num_residuals;
      }
      if (num_residuals < options_.min_frame_observations) break;
      if (options_.normal_weight > 0.0 && frame.ground.valid) {
        if (normal_cost == nullptr) {
          normal_cost.reset(GroundNormalFixedWorldCost::Create(frame.ground.normal_in_cam,
                                                               map_->normal_in_world));
        }
        problem.AddResidualBlock(normal_cost.get(), normal_loss.get(),
                                 Rotation(&frame.cam_from_world));
      }
      ceres::Solver::Options solver_options;
      solver_options.linear_solver_type = ceres::DENSE_QR;
      solver_options.max_num_iterations = options_.frame_iterations;
      solver_options.num_threads = 1;
      solver_options.logging_type = ceres::SILENT;
      ceres::Solver::Summary ceres_summary;
      ceres::Solve(solver_options, &problem, &ceres_summary);
      frame.cam_from_world.rotation.normalize();
      if (!ceres_summary.IsSolutionUsable()) break;
      // Re-classify every observation (an outlier may come back), as ORB-SLAM2's tracking.
      inliers = 0;
      for (size_t k = 0; k < observations.size(); ++k) {
        const StereoObservation& observation = *observations[k];
        double chi2 = 0.0;
        const bool in_front =
            ChiSquare(rig, observation, frame.cam_from_world,
                      map_->landmarks[observation.landmark_id].point_in_world,
                      SqrtWeight(observation), options_.stereo_disparity_weight, &chi2);
        const double threshold = Chi2Threshold(observation);
        outlier[k] = (!in_front || chi2 > threshold) ? 1 : 0;
        if (!outlier[k]) ++inliers;
      }
    }
    if (inliers < options_.min_frame_observations) {
      frame.cam_from_world = interpolated;
      return false;
    }
    return true;
  }

  // Drops rejected observations from the map; landmarks left unobserved (by the map's and
  // the streamed observations) become invalid.
  int RemoveRejectedObservations() {
    size_t kept = 0;
    std::vector<char> observed(map_->landmarks.size(), 0);
    std::vector<char> had_observation(map_->landmarks.size(), 0);
    for (size_t i = 0; i < map_->observations.size(); ++i) {
      had_observation[map_->observations[i].landmark_id] = 1;
      if (rejected_[i]) continue;
      observed[map_->observations[i].landmark_id] = 1;
      map_->observations[kept++] = map_->observations[i];  // in place: no second copy
    }
    map_->observations.resize(kept);
    map_->observations.shrink_to_fit();
    if (source_ != nullptr) {
      for (size_t i = 0; i < map_->landmarks.size(); ++i) {
        had_observation[i] = had_observation[i] | streamed_had_observation_[i];
        observed[i] = observed[i] | streamed_observed_[i];
      }
    }
    int invalidated = 0;
    for (size_t i = 0; i < map_->landmarks.size(); ++i) {
      if (map_->landmarks[i].valid && had_observation[i] && !observed[i]) {
        map_->landmarks[i].valid = false;
        ++invalidated;
      }
    }
    return invalidated;
  }

  const BaOptions& options_;
  const std::function<void()>& before_other_frames_;
  const BaProblemConfig& config_;
  double normal_weight_ = 0.0;  // λ of this run (ChooseNormalWeight)
  // The unit of the losses and χ² bounds (BaOptions::pixel_sigma, or measured_sigma_factor
  // times the measured σ: SolveKeyframes), and the σ itself (pixel_sigma, or the measured
  // one), which sets the normal terms' weight (NormalWeightInSolve).
  double pixel_sigma_ = 1.0;
  double noise_sigma_ = 1.0;
  SparseMap* map_;
  ObservationSource* source_;             // null: every observation is in the map
  bool streamed_ = false;                 // source_ has been read
  std::vector<char>* streamed_rejected_;  // with source_: one flag per streamed observation
  std::vector<Rigid3d> old_cam_from_world_;
  std::vector<char> rejected_;  // per map observation
  std::vector<char> optimised_landmark_;
  std::vector<char> solved_frame_;  // segmented: frames that were in a segment's problem
  std::vector<Eigen::Vector3d> old_point_in_world_;  // segmented: the landmarks before the BA
  const std::vector<char>* held_landmark_ = nullptr;  // segmented: held in this segment
  std::string progress_label_;  // segmented: which segment the log lines are about
  // With source_: landmarks the streamed (non-problem-frame) observations saw / kept.
  std::vector<char> streamed_had_observation_;
  std::vector<char> streamed_observed_;
};

nlohmann::ordered_json SolveToJson(const BaSolveSummary& solve) {
  nlohmann::ordered_json j;
  j["initial_cost"] = solve.initial_cost;
  j["final_cost"] = solve.final_cost;
  j["iterations"] = solve.num_iterations;
  j["time_s"] = solve.time_s;
  j["termination"] = solve.termination;
  j["usable"] = solve.usable;
  j["schur_structure"] = solve.schur_structure;
  return j;
}

nlohmann::ordered_json VectorToJson(const Eigen::Vector3d& v) {
  return nlohmann::ordered_json::array({v.x(), v.y(), v.z()});
}

}  // namespace

BaProblemConfig BaProblemConfig::AllKeyframes(const SparseMap& map) {
  BaProblemConfig config;
  for (size_t i = 0; i < map.frames.size(); ++i) {
    if (!map.frames[i].is_keyframe) continue;
    config.AddFrame(static_cast<int>(i));
    if (map.frames[i].ground.valid) config.AddNormalTerm(static_cast<int>(i));
  }
  return config;
}

bool BaSummary::IsSolutionUsable() const {
  const bool second_ok = num_outliers_removed == 0 || second_solve.usable;
  return (first_solve.usable || num_keyframes == 0) && second_ok;
}

nlohmann::ordered_json BaSummaryToJson(const BaSummary& summary) {
  nlohmann::ordered_json j;
  j["keyframes"] = summary.num_keyframes;
  j["constant_keyframes"] = summary.num_constant_keyframes;
  j["landmarks"] = summary.num_landmarks;
  j["residuals"] = {{"stereo_reprojection", summary.num_stereo_residuals},
                    {"mono_reprojection", summary.num_mono_residuals},
                    {"ground_normal", summary.num_normal_residuals}};
  j["linear_solver"] = summary.linear_solver;
  j["ceres_threads"] = summary.ceres_threads;
  j["segments"] = summary.num_segments;
  j["initial_cost"] = summary.initial_cost;
  j["final_cost"] = summary.final_cost;
  j["iterations"] = summary.num_iterations;
  j["first_solve"] = SolveToJson(summary.first_solve);
  j["second_solve"] = SolveToJson(summary.second_solve);
  j["pixel_sigma_measured"] = summary.pixel_sigma_measured;
  j["pixel_sigma_used"] = summary.pixel_sigma_used;
  j["normal_weight_in_solve"] = summary.normal_weight_in_solve;
  j["outliers_removed"] = summary.num_outliers_removed;
  j["behind_camera_removed"] = summary.num_behind_camera_removed;
  j["landmarks_invalidated"] = summary.num_landmarks_invalidated;
  j["normal_in_world_before"] = VectorToJson(summary.normal_in_world_before);
  j["normal_in_world_after"] = VectorToJson(summary.normal_in_world_after);
  j["normal_in_world_change_deg"] = summary.normal_in_world_change_deg;
  j["normal_weight_used"] = summary.normal_weight_used;
  j["normal_sigma_deg"] = summary.normal_sigma_deg;
  j["normal_tau_keyframes"] = summary.normal_tau;
  if (summary.normal_test_ran) {
    j["normal_test"] = summary.normal_test;
    j["normal_test"]["time_with_image_only_ba_s"] = summary.normal_test_time_s;
  }
  j["normal_factor_used"] = summary.normal_factor_used;
  j["frames_refined"] = summary.num_frames_refined;
  j["frames_interpolated"] = summary.num_frames_interpolated;
  j["frame_outliers_removed"] = summary.num_frame_outliers_removed;
  j["frames_time_s"] = summary.frames_time_s;
  j["grounds_measured"] = summary.num_grounds_measured;
  j["grounds_time_s"] = summary.grounds_time_s;
  j["grounds_missing"] = summary.num_grounds_missing;
  j["total_time_s"] = summary.total_time_s;
  j["usable"] = summary.IsSolutionUsable();
  return j;
}

namespace {

// Throws std::invalid_argument when the problem names a frame the map does not have.
void CheckConfigFrames(const BaProblemConfig& config, int num_frames) {
  for (int frame_id : config.frames()) {
    if (frame_id < 0 || frame_id >= num_frames) {
      throw std::invalid_argument("BaProblemConfig names frame " + std::to_string(frame_id) +
                                  ", but the map has " + std::to_string(num_frames) + " frames");
    }
  }
}

}  // namespace

BundleAdjuster::BundleAdjuster(const BaOptions& options) : options_(options) { options_.Check(); }

BaSummary BundleAdjuster::Solve(const BaProblemConfig& config, SparseMap* map,
                                const std::function<void()>& before_other_frames) const {
  const int num_frames = static_cast<int>(map->frames.size());
  CheckConfigFrames(config, num_frames);
  for (const StereoObservation& observation : map->observations) {
    if (observation.frame_id < 0 || observation.frame_id >= num_frames ||
        observation.landmark_id < 0 ||
        observation.landmark_id >= static_cast<int>(map->landmarks.size())) {
      throw std::invalid_argument("SparseMap observation refers to frame " +
                                  std::to_string(observation.frame_id) + " / landmark " +
                                  std::to_string(observation.landmark_id) + " outside the map");
    }
  }
  FullBaRun run(options_, config, map, nullptr, nullptr, before_other_frames);
  return run.Run();
}

BaSummary BundleAdjuster::Solve(const BaProblemConfig& config, SparseMap* map,
                                ObservationSource* source, std::vector<char>* rejected,
                                const std::function<void()>& before_other_frames) const {
  if (source == nullptr || rejected == nullptr) {
    throw std::invalid_argument("BundleAdjuster::Solve: the streamed variant needs a source");
  }
  const int num_frames = static_cast<int>(map->frames.size());
  CheckConfigFrames(config, num_frames);
  for (const StereoObservation& observation : map->observations) {
    if (observation.frame_id < 0 || observation.frame_id >= num_frames ||
        !config.HasFrame(observation.frame_id) || observation.landmark_id < 0 ||
        observation.landmark_id >= static_cast<int>(map->landmarks.size())) {
      throw std::invalid_argument("SparseMap observation of frame " +
                                  std::to_string(observation.frame_id) + " / landmark " +
                                  std::to_string(observation.landmark_id) +
                                  ": the streamed BA's map holds the problem frames' only");
    }
  }
  FullBaRun run(options_, config, map, source, rejected, before_other_frames);
  return run.Run();
}

}  // namespace pavemap
