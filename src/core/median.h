#pragma once

#include <algorithm>
#include <vector>

namespace pavemap {

// The upper median (the element at size / 2 in sorted order) of `values`, taken by value
// because it is partially sorted; 0 for none.
inline double Median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  const auto middle = values.begin() + values.size() / 2;
  std::nth_element(values.begin(), middle, values.end());
  return *middle;
}

}  // namespace pavemap
