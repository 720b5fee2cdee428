#pragma once

#include <string>

namespace pavemap {
namespace testing {

// A short synthetic flight (pavemap synth with ground truth and GPS) at half the demo
// resolution (412x225, f = 212.5 px, b = 0.05 m) so that end-to-end tests stay fast. Rendered
// once per (seed, duration) into $TMPDIR/pavemap_test_flights/ and reused by later tests and
// runs; rendering is deterministic, so a reused flight equals a fresh one.
std::string SyntheticTestFlight(int seed, double duration_s);

// Copies a directory tree (for corrupting a copy of a cached flight).
void CopyTree(const std::string& from, const std::string& to);

}  // namespace testing
}  // namespace pavemap
