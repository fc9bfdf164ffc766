// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <list>
#include <memory>
#include <string>
#include <vector>

#include "geoyolo_slam/io/cloud_stream.h"

namespace geoyolo::io {

struct LodOptions {
  /// Points of each preview level, coarse to fine (one point per voxel, the
  /// voxel grown until the level fits).
  std::vector<size_t> level_points = {250'000, 1'000'000, 4'000'000};
  size_t tile_points = 500'000;  ///< target points per full-resolution tile (picking reads whole tiles)
  size_t max_tiles = 2048;
  std::string cache_dir;         ///< "" : beside the cloud (cloud + ".lod"); used too when that folder is read-only
};

/// A level-of-detail cache of a large cloud (docs/archive.md, maps of any
/// size), built once in two streaming passes and kept beside the file as
/// `<cloud>.lod`: preview levels of growing density for display, and every
/// point sorted into spatial tiles, so that a pick is answered from the full
/// resolution by reading the one or few tiles near the click. Stale when the
/// cloud's size or modification time changed. Thread-compatible: one user
/// per object (the tile cache is not locked).
class CloudLod {
 public:
  /// The cache of `cloud`, built when missing or stale. `progress` gets the
  /// fraction done (0..1) while building. Throws geoyolo::Error naming the
  /// file when the cloud cannot be read or the cache not written.
  static CloudLod openOrBuild(const std::string& cloud, const LodOptions& options = {},
                              const std::function<void(double)>& progress = {});
  /// Where the cache of `cloud` is (or would be).
  static std::string cachePath(const std::string& cloud, const LodOptions& options = {});

  uint64_t points() const { return points_; }
  size_t levels() const { return levels_.size(); }
  uint64_t levelPoints(size_t k) const { return levels_.at(k).points; }
  float levelVoxel(size_t k) const { return levels_.at(k).voxel_m; }
  std::vector<CloudPoint> readLevel(size_t k) const;
  size_t tiles() const { return tiles_.size(); }
  const std::string& path() const { return path_; }
  bool builtNow() const { return built_now_; }  ///< false: an existing cache was reused

  /// The full-resolution point nearest to `q` within `radius_m`; false when
  /// there is none. Reads (and keeps a few of) the tiles near `q`.
  bool nearest(const std::array<float, 3>& q, float radius_m, CloudPoint& out, double* distance_m = nullptr);

 private:
  struct Level {
    float voxel_m = 0;
    uint64_t points = 0, offset = 0;
  };
  struct Tile {
    uint64_t points = 0, offset = 0;
    std::array<float, 3> min{}, max{};
  };
  const std::vector<CloudPoint>& tilePoints(size_t t);
  std::vector<CloudPoint> readPoints(uint64_t offset, uint64_t count) const;
  static void build(const std::string& cloud, const std::string& out, const LodOptions& o,
                    const std::function<void(double)>& progress);
  void load(const std::string& cache, uint64_t source_bytes, int64_t source_mtime);

  std::string path_;
  uint64_t points_ = 0;
  std::vector<Level> levels_;
  std::vector<Tile> tiles_;
  bool built_now_ = false;
  std::list<std::pair<size_t, std::vector<CloudPoint>>> tile_cache_;  ///< most recent first
};

}  // namespace geoyolo::io
