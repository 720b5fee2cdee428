#include "ba/ba_options.h"

#include <cmath>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "core/error.h"
#include "core/json_fields.h"

namespace pavemap {
namespace {

[[noreturn]] void Invalid(const char* field, const std::string& expected, double value) {
  throw std::invalid_argument(std::string("field '") + field + "': expected " + expected +
                              ", got " + std::to_string(value));
}

void RequirePositive(const char* field, double value) {
  if (!(value > 0.0) || !std::isfinite(value)) Invalid(field, "a positive number", value);
}

void RequireNonNegative(const char* field, double value) {
  if (!(value >= 0.0) || !std::isfinite(value)) Invalid(field, "a number >= 0", value);
}

}  // namespace

const char* ToString(BaLoss loss) {
  switch (loss) {
    case BaLoss::kTrivial:
      return "trivial";
    case BaLoss::kHuber:
      return "huber";
    case BaLoss::kCauchy:
      return "cauchy";
  }
  return "?";
}

BaLoss ParseBaLoss(const std::string& name, const std::string& context) {
  if (name == "trivial") return BaLoss::kTrivial;
  if (name == "huber") return BaLoss::kHuber;
  if (name == "cauchy") return BaLoss::kCauchy;
  throw InputError(context + ": unknown loss '" + name + "' (expected trivial, huber or cauchy)");
}

const char* ToString(BaLinearSolver solver) {
  switch (solver) {
    case BaLinearSolver::kAuto:
      return "auto";
    case BaLinearSolver::kSparseSchur:
      return "sparse_schur";
    case BaLinearSolver::kIterativeSchur:
      return "iterative_schur";
  }
  return "?";
}

BaLinearSolver ParseBaLinearSolver(const std::string& name, const std::string& context) {
  if (name == "auto") return BaLinearSolver::kAuto;
  if (name == "sparse_schur") return BaLinearSolver::kSparseSchur;
  if (name == "iterative_schur") return BaLinearSolver::kIterativeSchur;
  throw InputError(context + ": unknown linear solver '" + name +
                   "' (expected auto, sparse_schur or iterative_schur)");
}

void BaOptions::Check() const {
  RequirePositive("reprojection_loss_scale", reprojection_loss_scale);
  RequirePositive("pixel_sigma", pixel_sigma);
  RequirePositive("measured_sigma_factor", measured_sigma_factor);
  RequirePositive("min_pixel_sigma", min_pixel_sigma);
  RequireNonNegative("normal_weight", normal_weight);
  if (!(normal_test_max_chi2_per_dof >= 1.0)) {
    Invalid("normal_test_max_chi2_per_dof", "a number >= 1", normal_test_max_chi2_per_dof);
  }
  RequirePositive("normal_loss_scale", normal_loss_scale);
  if (!(pyramid_scale_factor >= 1.0)) Invalid("pyramid_scale_factor", "a number >= 1", pyramid_scale_factor);
  RequirePositive("chi2_stereo", chi2_stereo);
  RequirePositive("chi2_mono", chi2_mono);
  if (!(stereo_disparity_weight >= 0.0 && stereo_disparity_weight <= 100.0)) {
    Invalid("stereo_disparity_weight", "a number in 0..100", stereo_disparity_weight);
  }
  if (min_landmark_keyframes < 1) Invalid("min_landmark_keyframes", "an integer >= 1", min_landmark_keyframes);
  RequirePositive("iterative_schur_min_keyframes", iterative_schur_min_keyframes);
  if (segment_min_keyframes < 0) {
    Invalid("segment_min_keyframes", "an integer >= 0 (0 = never segment)", segment_min_keyframes);
  }
  if (segment_keyframes < 2) Invalid("segment_keyframes", "an integer >= 2", segment_keyframes);
  if (segment_overlap_keyframes < 1 || segment_overlap_keyframes >= segment_keyframes) {
    Invalid("segment_overlap_keyframes", "an integer in [1, segment_keyframes)",
            segment_overlap_keyframes);
  }
  if (segment_fixed_keyframes < 1 || segment_fixed_keyframes > segment_overlap_keyframes) {
    Invalid("segment_fixed_keyframes", "an integer in [1, segment_overlap_keyframes]",
            segment_fixed_keyframes);
  }
  RequirePositive("max_num_iterations", max_num_iterations);
  RequirePositive("function_tolerance", function_tolerance);
  RequireNonNegative("gradient_tolerance", gradient_tolerance);
  RequireNonNegative("parameter_tolerance", parameter_tolerance);
  if (num_threads < 0) Invalid("num_threads", "an integer >= 0 (0 = all cores)", num_threads);
  RequirePositive("frame_rounds", frame_rounds);
  RequirePositive("frame_iterations", frame_iterations);
  RequireNonNegative("min_frame_observations", min_frame_observations);
  if (frame_threads < 0) Invalid("frame_threads", "an integer >= 0 (0 = num_threads)", frame_threads);
}

nlohmann::ordered_json BaOptionsToJson(const BaOptions& options) {
  nlohmann::ordered_json j;
  j["reprojection_loss"] = ToString(options.reprojection_loss);
  j["reprojection_loss_scale"] = options.reprojection_loss_scale;
  j["pixel_sigma"] = options.pixel_sigma;
  j["measure_pixel_sigma"] = options.measure_pixel_sigma;
  j["measured_sigma_factor"] = options.measured_sigma_factor;
  j["min_pixel_sigma"] = options.min_pixel_sigma;
  j["normal_weight"] = options.normal_weight;
  j["normal_weight_mode"] = ToString(options.normal_weight_mode);
  j["normal_test"] = options.normal_test;
  j["normal_test_max_chi2_per_dof"] = options.normal_test_max_chi2_per_dof;
  j["normal_loss_scale"] = options.normal_loss_scale;
  j["pyramid_scale_factor"] = options.pyramid_scale_factor;
  j["reject_outliers"] = options.reject_outliers;
  j["chi2_stereo"] = options.chi2_stereo;
  j["chi2_mono"] = options.chi2_mono;
  j["stereo_disparity_weight"] = options.stereo_disparity_weight;
  j["min_landmark_keyframes"] = options.min_landmark_keyframes;
  j["linear_solver"] = ToString(options.linear_solver);
  j["iterative_schur_min_keyframes"] = options.iterative_schur_min_keyframes;
  j["segment_min_keyframes"] = options.segment_min_keyframes;
  j["segment_keyframes"] = options.segment_keyframes;
  j["segment_overlap_keyframes"] = options.segment_overlap_keyframes;
  j["segment_fixed_keyframes"] = options.segment_fixed_keyframes;
  j["max_num_iterations"] = options.max_num_iterations;
  j["function_tolerance"] = options.function_tolerance;
  j["gradient_tolerance"] = options.gradient_tolerance;
  j["parameter_tolerance"] = options.parameter_tolerance;
  j["num_threads"] = options.num_threads;
  j["deterministic"] = options.deterministic;
  j["refine_non_keyframes"] = options.refine_non_keyframes;
  j["frame_rounds"] = options.frame_rounds;
  j["frame_iterations"] = options.frame_iterations;
  j["min_frame_observations"] = options.min_frame_observations;
  j["frame_threads"] = options.frame_threads;
  return j;
}

void BaOptionsFromJson(const nlohmann::json& json, const std::string& context, BaOptions* options) {
  JsonObjectReader reader(json, context);
  std::string name;
  if (reader.Read("reprojection_loss", &name)) {
    options->reprojection_loss = ParseBaLoss(name, context + ": field 'reprojection_loss'");
  }
  reader.Read("reprojection_loss_scale", &options->reprojection_loss_scale);
  reader.Read("pixel_sigma", &options->pixel_sigma);
  reader.Read("measure_pixel_sigma", &options->measure_pixel_sigma);
  reader.Read("measured_sigma_factor", &options->measured_sigma_factor);
  reader.Read("min_pixel_sigma", &options->min_pixel_sigma);
  reader.Read("normal_weight", &options->normal_weight);
  if (reader.Read("normal_weight_mode", &name)) {
    options->normal_weight_mode = ParseNormalWeightMode(name, context + ": field 'normal_weight_mode'");
  }
  reader.Read("normal_test", &options->normal_test);
  reader.Read("normal_test_max_chi2_per_dof", &options->normal_test_max_chi2_per_dof);
  reader.Read("normal_loss_scale", &options->normal_loss_scale);
  reader.Read("pyramid_scale_factor", &options->pyramid_scale_factor);
  reader.Read("reject_outliers", &options->reject_outliers);
  reader.Read("chi2_stereo", &options->chi2_stereo);
  reader.Read("chi2_mono", &options->chi2_mono);
  reader.Read("stereo_disparity_weight", &options->stereo_disparity_weight);
  reader.Read("min_landmark_keyframes", &options->min_landmark_keyframes);
  if (reader.Read("linear_solver", &name)) {
    options->linear_solver = ParseBaLinearSolver(name, context + ": field 'linear_solver'");
  }
  reader.Read("iterative_schur_min_keyframes", &options->iterative_schur_min_keyframes);
  reader.Read("segment_min_keyframes", &options->segment_min_keyframes);
  reader.Read("segment_keyframes", &options->segment_keyframes);
  reader.Read("segment_overlap_keyframes", &options->segment_overlap_keyframes);
  reader.Read("segment_fixed_keyframes", &options->segment_fixed_keyframes);
  reader.Read("max_num_iterations", &options->max_num_iterations);
  reader.Read("function_tolerance", &options->function_tolerance);
  reader.Read("gradient_tolerance", &options->gradient_tolerance);
  reader.Read("parameter_tolerance", &options->parameter_tolerance);
  reader.Read("num_threads", &options->num_threads);
  reader.Read("deterministic", &options->deterministic);
  reader.Read("refine_non_keyframes", &options->refine_non_keyframes);
  reader.Read("frame_rounds", &options->frame_rounds);
  reader.Read("frame_iterations", &options->frame_iterations);
  reader.Read("min_frame_observations", &options->min_frame_observations);
  reader.Read("frame_threads", &options->frame_threads);
  reader.Finish();
  try {
    options->Check();
  } catch (const std::invalid_argument& error) {
    throw InputError(context + ": " + error.what());
  }
}

}  // namespace pavemap
