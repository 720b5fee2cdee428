#pragma once

// Deterministic hashing and lattice value noise for the synthetic scene. Every value is a pure
// function of integer lattice coordinates and a seed, so any part of the (unbounded) scene can
// be generated on demand, in any order, on any thread, and always comes out identical.

#include <cmath>
#include <cstdint>

namespace pavemap {
namespace synth_internal {

// A 64-bit mix (splitmix64 finaliser).
inline uint64_t Mix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

inline uint64_t Hash3(int64_t a, int64_t b, uint64_t seed) {
  return Mix64(Mix64(Mix64(seed) ^ static_cast<uint64_t>(a)) ^
               (static_cast<uint64_t>(b) * 0x632be59bd9b4e019ULL));
}

// Uniform in [0, 1).
inline double HashUnit(int64_t a, int64_t b, uint64_t seed) {
  return static_cast<double>(Hash3(a, b, seed) >> 11) * (1.0 / 9007199254740992.0);
}

inline double SmoothStep(double edge0, double edge1, double x) {
  double t = (x - edge0) / (edge1 - edge0);
  t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
  return t * t * (3.0 - 2.0 * t);
}

inline int64_t FloorDiv(int64_t a, int64_t b) {
  int64_t q = a / b;
  if ((a % b != 0) && ((a < 0) != (b < 0))) --q;
  return q;
}

// Value noise in [0, 1) on a square lattice of the given spacing (metres), with a quintic
// fade so the lattice does not show as a diamond pattern.
inline double ValueNoise(double x, double y, double spacing, uint64_t seed) {
  const double fx = x / spacing;
  const double fy = y / spacing;
  const double ix = std::floor(fx);
  const double iy = std::floor(fy);
  const int64_t i = static_cast<int64_t>(ix);
  const int64_t j = static_cast<int64_t>(iy);
  const double tx = fx - ix;
  const double ty = fy - iy;
  const double wx = tx * tx * tx * (tx * (tx * 6.0 - 15.0) + 10.0);
  const double wy = ty * ty * ty * (ty * (ty * 6.0 - 15.0) + 10.0);
  const double v00 = HashUnit(i, j, seed);
  const double v10 = HashUnit(i + 1, j, seed);
  const double v01 = HashUnit(i, j + 1, seed);
  const double v11 = HashUnit(i + 1, j + 1, seed);
  return (v00 * (1.0 - wx) + v10 * wx) * (1.0 - wy) + (v01 * (1.0 - wx) + v11 * wx) * wy;
}

// A small deterministic generator (the same numbers on every platform, unlike the
// distributions of <random>, whose algorithms the standard leaves open).
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(Mix64(seed ^ 0x5851f42d4c957f2dULL)) {}
  uint64_t Next() {
    state_ += 0x9e3779b97f4a7c15ULL;
    return Mix64(state_);
  }
  // Uniform in [0, 1).
  double Unit() { return static_cast<double>(Next() >> 11) * (1.0 / 9007199254740992.0); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Unit(); }
  int UniformInt(int lo, int hi_inclusive) {
    return lo + static_cast<int>(Next() % static_cast<uint64_t>(hi_inclusive - lo + 1));
  }
  // Standard normal (Box-Muller, one value per call).
  double Normal() {
    const double u1 = 1.0 - Unit();
    const double u2 = Unit();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }

 private:
  uint64_t state_;
};

}  // namespace synth_internal
}  // namespace pavemap
