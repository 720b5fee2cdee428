// Replays a map.ply through the damage detector twice: all points at once (what the detector
// computed before regions were decided early) and tile by tile in the file's order (the order
// DepthFusion emitted them in), and prints whether the candidates are identical, how many
// regions were decided early and the largest state held by each.
//   mapping_damage_replay MAP.PLY [TILE_SIZE_M (8)]
// Only for maps in a frame whose ground-aligned basis is the identity (ENU maps from
// ground-truth poses, `pavemap fuse --poses ... --poses-frame enu`). The file does not record
// the tiles: a point's tile is taken from its position, and runs of fewer than 50 points with
// another tile (points moved just across a border by the height smoothing) stay with the run
// before them. Empty tiles are not replayed, which only delays some decisions.

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <utility>
#include <vector>

#include "core/error.h"
#include "mapping/damage.h"
#include "mapping/ply_map.h"

namespace {

using pavemap::DamageCandidate;

bool Same(const DamageCandidate& a, const DamageCandidate& b) {
  return a.id == b.id && a.centre_in_map == b.centre_in_map && a.area_m2 == b.area_m2 &&
         a.max_depth_m == b.max_depth_m &&
         (a.max_depth_noise_m == b.max_depth_noise_m ||
          (std::isnan(a.max_depth_noise_m) && std::isnan(b.max_depth_noise_m))) &&
         (a.rim_area_m2 == b.rim_area_m2 ||
          (std::isnan(a.rim_area_m2) && std::isnan(b.rim_area_m2))) &&
         a.mean_depth_m == b.mean_depth_m &&
         a.num_points == b.num_points && a.noise_sigma_m == b.noise_sigma_m &&
         a.significance == b.significance && a.polygon_in_map == b.polygon_in_map;
}

// Approximate heap bytes: a depressed cell is a hash-map node (~72 B with its bucket), an
// occupancy chunk 512 B of bits plus its own map (~100 B) and its cells' depth sums and
// counts (4096 x 6 B), a noise block 256 B of counts plus its node (~40 B).
double MiB(size_t cells, size_t chunks, size_t blocks) {
  return (72.0 * cells + (612.0 + 4096.0 * 6.0) * chunks + 296.0 * blocks) / (1024.0 * 1024.0);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s MAP.PLY [TILE_SIZE_M]\n", argv[0]);
    return 2;
  }
  const double tile_size = argc > 2 ? std::atof(argv[2]) : 8.0;
  try {
    const std::vector<pavemap::MapPoint> points = pavemap::ReadPlyMap(argv[1], nullptr);
    // Runs of one tile key in file order.
    std::vector<std::pair<std::pair<int, int>, std::vector<pavemap::MapPoint>>> tiles;
    for (const pavemap::MapPoint& p : points) {
      const std::pair<int, int> key(static_cast<int>(std::floor(p.position_in_map.x() / tile_size)),
                                    static_cast<int>(std::floor(p.position_in_map.y() / tile_size)));
      if (tiles.empty() || tiles.back().first != key) tiles.push_back({key, {}});
      tiles.back().second.push_back(p);
    }
    std::vector<std::pair<std::pair<int, int>, std::vector<pavemap::MapPoint>>> merged;
    for (auto& tile : tiles) {
      if (!merged.empty() && (tile.second.size() < 50 || merged.back().first == tile.first)) {
        merged.back().second.insert(merged.back().second.end(), tile.second.begin(), tile.second.end());
      } else {
        merged.push_back(std::move(tile));
      }
    }
    const pavemap::DamageOptions options;
    pavemap::DamageDetector whole(options, Eigen::Matrix3d::Identity());
    pavemap::DamageDetector tiled(options, Eigen::Matrix3d::Identity());
    double whole_s = 0.0, tiled_s = 0.0;
    for (const auto& [key, tile_points] : merged) {
      auto t0 = std::chrono::steady_clock::now();
      whole.Consume(tile_points);
      auto t1 = std::chrono::steady_clock::now();
      pavemap::MapTile tile;
      tile.x = key.first;
      tile.y = key.second;
      tile.size_m = tile_size;
      tiled.ConsumeTile(tile, tile_points);
      auto t2 = std::chrono::steady_clock::now();
      whole_s += std::chrono::duration<double>(t1 - t0).count();
      tiled_s += std::chrono::duration<double>(t2 - t1).count();
    }
    pavemap::DamageStats whole_stats, tiled_stats;
    auto t0 = std::chrono::steady_clock::now();
    const std::vector<DamageCandidate> expected = whole.Candidates(&whole_stats);
    auto t1 = std::chrono::steady_clock::now();
    const std::vector<DamageCandidate> got = tiled.Candidates(&tiled_stats);
    auto t2 = std::chrono::steady_clock::now();
    whole_s += std::chrono::duration<double>(t1 - t0).count();
    tiled_s += std::chrono::duration<double>(t2 - t1).count();
    bool same = expected.size() == got.size() && whole_stats.regions == tiled_stats.regions &&
                whole_stats.rejected_small == tiled_stats.rejected_small &&
                whole_stats.rejected_border == tiled_stats.rejected_border &&
                whole_stats.rejected_noise == tiled_stats.rejected_noise;
    for (size_t i = 0; same && i < got.size(); ++i) same = Same(got[i], expected[i]);
    const pavemap::DamageMemory& w = whole.memory();
    const pavemap::DamageMemory& t = tiled.memory();
    std::printf(
        "%s: %zu points, %zu tile runs; candidates %zu (%s), regions %d, decided early %d, "
        "points beyond tile %ld, far-noise regions %d, max overhang %.4f m; whole map: %zu cells, "
        "%zu chunks, %zu noise blocks (~%.1f MiB); tile by tile: max %zu cells, %zu chunks, %zu "
        "blocks (~%.1f MiB), left at the end %zu cells; CPU %.2f s whole, %.2f s tile by tile\n",
        argv[1], points.size(), merged.size(), got.size(), same ? "identical" : "DIFFERENT",
        tiled_stats.regions, tiled_stats.closed_early, tiled_stats.points_beyond_tile,
        tiled_stats.far_noise_regions, tiled_stats.max_tile_overhang_m, w.cells, w.chunks,
        w.noise_blocks, MiB(w.cells, w.chunks, w.noise_blocks), t.max_cells, t.max_chunks,
        t.max_noise_blocks, MiB(t.max_cells, t.max_chunks, t.max_noise_blocks), t.cells, whole_s,
        tiled_s);
    return same ? 0 : 1;
  } catch (const std::exception& error) {
    std::fprintf(stderr, "%s\n", error.what());
    return 1;
  }
}
