#pragma once

// The weight λ of the ground-normal factor, estimated from the data instead of assumed.
//
// The residual e_k = B_k (R_k n_w − n_k) has two error sources: the measurement noise of n_k
// (white: independent from frame to frame) and the model error of a single world normal n_w
// on a real road (vertical curves, camber, the camera's lateral position over the crown),
// which is strongly correlated from keyframe to keyframe. Weighting every term by 1/σ² (σ² of
// the whole residual) counts a slowly varying bias once per keyframe, so N keyframes pull
// the attitudes towards the wrong normal with N times the information the bias deserves. The
// textbook correction for correlated errors is the integrated autocorrelation time τ of the
// residual series: the mean of N samples has variance σ² τ / N, so each term is given
//
//     λ = 1 / (τ σ²)           (τ = 1 for white noise, τ → N for a constant bias)
//
// σ² is the mean square of one residual component about zero (bias included) over the
// components within 3 · 1.4826 · median |e|, τ = 1 + 2 Σ_j ρ_j over the lags j ≥ 1 up to the first ρ_j < 0.05 (at most N/2),
// with ρ_j the lag-j autocorrelation of the (3σ-clipped) residuals about zero. See docs/vo.md.

#include <Eigen/Core>
#include <string>
#include <vector>

namespace pavemap {

// How λ of the normal factor is chosen (vo.normal_weight_mode, ba.normal_weight_mode).
enum class NormalWeightMode {
  kFixed,  // λ = normal_weight, as the paper
  kAuto,   // λ = 1 / (τ σ²) from the residuals of the keyframes (EstimateNormalWeight)
};
const char* ToString(NormalWeightMode mode);
// Throws InputError naming `context` for an unknown name ("fixed", "auto").
NormalWeightMode ParseNormalWeightMode(const std::string& name, const std::string& context);

// n_k is never trusted below 0.02° per component, so λ never exceeds 1 / (0.02°)² ≈ 8.2e6. The
// frame normals' best measured error is 0.033° RMS per component, 2.5 m above a planar road
// (results/normal_test.md, session 22); the floor sits below it so that the normal test's σ_n
// follows the measurement wherever n_k is good (at 0.05° it inflated σ_n up to 1.7x at 2.5-4 m).
constexpr double kMinNormalSigmaRad = 0.02 * 3.14159265358979323846 / 180.0;
constexpr double kMaxNormalWeight = 1.0 / (kMinNormalSigmaRad * kMinNormalSigmaRad);

struct NormalWeightEstimate {
  bool valid = false;        // at least kMinSamples residuals
  int num_samples = 0;
  double sigma_rad = 0.0;    // robust RMS of one residual component (floored)
  double tau = 1.0;          // integrated autocorrelation time, in samples
  double weight = 0.0;       // λ = 1 / (τ σ²), capped by max_weight
};

// Residuals of a sequence of keyframes (in time order, the 2-vector B_k (R_k n_w − n_k),
// radians). σ is never taken below `min_sigma_rad` (the floor of what n_k can be trusted to)
// and λ never above `max_weight`.
NormalWeightEstimate EstimateNormalWeight(const std::vector<Eigen::Vector2d>& residuals,
                                          double min_sigma_rad, double max_weight);

// The residual of one frame normal against a world normal, in the world frame and in n_w's
// tangent basis (so the two components mean the same thing for every keyframe of a series,
// which n_k's own basis B_k does not guarantee): B(n_w) (n_w − R_kᵀ n_k). Its norm equals
// the GroundNormalCost residual's at unit weight to first order (both ≈ the angle).
Eigen::Vector2d NormalResidual(const Eigen::Matrix3d& rotation_cam_from_world,
                               const Eigen::Vector3d& normal_in_world,
                               const Eigen::Vector3d& normal_in_cam);

}  // namespace pavemap
