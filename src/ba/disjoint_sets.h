#pragma once

// Union–find over 0..size−1 with path halving. The smaller root wins, so a group's root is
// its smallest member (for frames in time order: the group's earliest frame).

#include <numeric>
#include <utility>
#include <vector>

namespace pavemap {

class DisjointSets {
 public:
  explicit DisjointSets(int size) : parent_(size) { std::iota(parent_.begin(), parent_.end(), 0); }
  int Find(int i) {
    while (parent_[i] != i) {
      parent_[i] = parent_[parent_[i]];
      i = parent_[i];
    }
    return i;
  }
  void Union(int a, int b) {
    a = Find(a);
    b = Find(b);
    if (a == b) return;
    if (b < a) std::swap(a, b);
    parent_[b] = a;
  }

 private:
  std::vector<int> parent_;
};

}  // namespace pavemap
