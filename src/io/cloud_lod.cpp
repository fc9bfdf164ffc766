// SPDX-License-Identifier: GPL-3.0-or-later
// Level-of-detail cache of a large cloud: one streaming pass over the file
// (bounds from a sampled preview, points outside them clamped into the
// border tiles), then the tiles assembled from a spill file.
#include "geoyolo_slam/io/cloud_lod.h"

#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::io {

namespace fs = std::filesystem;

namespace {

constexpr char kMagic[8] = {'G', 'Y', 'L', 'O', 'D', '0', '1', '\0'};
constexpr size_t kRecord = 15;  // x y z float, r g b

struct FileCloser {
  void operator()(std::FILE* f) const {
    if (f) std::fclose(f);
  }
};
using File = std::unique_ptr<std::FILE, FileCloser>;

File openFile(const std::string& path, const char* mode) {
  File f(std::fopen(path.c_str(), mode));
  if (!f) throw Error("cannot open " + path + ": " + std::strerror(errno));
  return f;
}

void put(std::FILE* f, const void* p, size_t n, const std::string& path) {
  if (n && std::fwrite(p, 1, n, f) != n) throw Error("cannot write " + path + ": " + std::strerror(errno) + " (disk full?)");
}

void get(std::FILE* f, void* p, size_t n, const std::string& path) {
  if (n && std::fread(p, 1, n, f) != n) throw Error("cannot read " + path + ": truncated");
}

void packPoints(const CloudPoint* p, size_t n, std::vector<char>& buf) {
  buf.resize(n * kRecord);
  char* o = buf.data();
  for (size_t i = 0; i < n; ++i, o += kRecord) {
    std::memcpy(o, &p[i].x, 12);
    o[12] = static_cast<char>(p[i].r), o[13] = static_cast<char>(p[i].g), o[14] = static_cast<char>(p[i].b);
  }
}

void unpackPoints(const char* in, size_t n, CloudPoint* p) {
  for (size_t i = 0; i < n; ++i, in += kRecord) {
    std::memcpy(&p[i].x, in, 12);
    p[i].r = static_cast<uint8_t>(in[12]), p[i].g = static_cast<uint8_t>(in[13]), p[i].b = static_cast<uint8_t>(in[14]);
  }
}

int64_t mtimeNs(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return 0;
  return static_cast<int64_t>(st.st_mtim.tv_sec) * 1'000'000'000 + st.st_mtim.tv_nsec;
}

/// A set of voxel keys with open addressing in one flat array: no node
/// allocations (std::unordered_set spent 2 us a point here, mostly in
/// malloc). Capacity fixed at construction, a power of two over twice the
/// keys it may hold.
class FlatKeySet {
 public:
  explicit FlatKeySet(size_t max_keys) {
    size_t cap = 16;
    while (cap < 2 * max_keys + 2) cap <<= 1;
    const size_t bytes = ((cap * sizeof(uint64_t) + kHuge - 1) / kHuge) * kHuge;
    slots_.reset(static_cast<uint64_t*>(std::aligned_alloc(kHuge, bytes)));
    if (!slots_) throw Error("out of memory for a " + std::to_string(bytes >> 20) + " MB voxel table");
    // Huge pages where the kernel grants them, asked for before the first
    // touch: a random probe then misses the cache but not also the TLB.
    ::madvise(slots_.get(), bytes, MADV_HUGEPAGE);
    cap_ = cap;
    mask_ = cap - 1;
    clear();
  }
  /// True when `key` was not in the set (it is now).
  bool insert(uint64_t key) {
    size_t i = mix(key) & mask_;
    while (slots_[i] != kEmpty) {
      if (slots_[i] == key) return false;
      i = (i + 1) & mask_;
    }
    slots_[i] = key;
    return true;
  }
  void clear() { std::fill(slots_.get(), slots_.get() + cap_, kEmpty); }

 private:
  static constexpr size_t kHuge = size_t{2} << 20;
  static constexpr uint64_t kEmpty = ~uint64_t{0};  // never a key: keys use 63 bits
  static uint64_t mix(uint64_t k) {  // splitmix64's finaliser: lattice keys spread over the slots
    k ^= k >> 30;
    k *= 0xbf58476d1ce4e5b9ULL;
    k ^= k >> 27;
    k *= 0x94d049bb133111ebULL;
    return k ^ (k >> 31);
  }
  struct Free {
    void operator()(uint64_t* p) const { std::free(p); }
  };
  std::unique_ptr<uint64_t[], Free> slots_;
  size_t cap_ = 0, mask_ = 0;
};

/// One preview level: a point per voxel, the voxel doubled whenever the
/// level outgrows its budget. Voxels are `base * 2^j` aligned at the same
/// origin for every level, so a finer level's voxel lies in one of each
/// coarser level's: a point that is not new at the finest level is new at
/// none (the build probes the finest first).
struct LevelBuilder {
  explicit LevelBuilder(size_t budget_points) : budget(budget_points), seen(budget_points + 1) {}
  size_t budget = 0;
  float voxel = 0;
  std::array<float, 3> origin{};
  FlatKeySet seen;
  std::vector<CloudPoint> points;

  uint64_t key(const CloudPoint& p) const {
    auto axis = [&](float v, float o) {
      const double c = std::floor((v - o) / voxel) + (1 << 20);
      return static_cast<uint64_t>(std::clamp(c, 0.0, double((1 << 21) - 1)));
    };
    return (axis(p.x, origin[0]) << 42) | (axis(p.y, origin[1]) << 21) | axis(p.z, origin[2]);
  }
  bool add(const CloudPoint& p) {
    if (!seen.insert(key(p))) return false;
    points.push_back(p);
    if (points.size() <= budget) return true;
    // Too dense: double the voxel, keep a point per new voxel, until half the
    // budget is left -- rebuilding only to just under it would rebuild again
    // a few points later (near the point spacing a doubling merges little).
    while (points.size() > budget / 2) {
      voxel *= 2;
      seen.clear();
      std::vector<CloudPoint> kept;
      for (const CloudPoint& q : points) {
        if (seen.insert(key(q))) kept.push_back(q);
      }
      points.swap(kept);
    }
    return true;
  }
};

}  // namespace

std::string CloudLod::cachePath(const std::string& cloud, const LodOptions& o) {
  if (o.cache_dir.empty()) return cloud + ".lod";
  const std::string flat = fs::absolute(cloud).lexically_normal().string();
  std::string name;
  for (char c : flat) name += (c == '/' ? '_' : c);
  return (fs::path(o.cache_dir) / (name + ".lod")).string();
}

void CloudLod::build(const std::string& cloud, const std::string& out, const LodOptions& o,
                     const std::function<void(double)>& progress) {
  CloudReader reader(cloud);
  const uint64_t n = reader.points();
  // Bounds from a sample: no pass of its own over a file of many GB.
  std::vector<CloudPoint> preview = reader.binary() ? reader.sample(200'000) : std::vector<CloudPoint>{};
  std::array<float, 3> lo{std::numeric_limits<float>::max(), std::numeric_limits<float>::max(),
                          std::numeric_limits<float>::max()};
  std::array<float, 3> hi{-lo[0], -lo[1], -lo[2]};
  auto grow = [&](const CloudPoint& p) {
    const float c[3] = {p.x, p.y, p.z};
    for (int a = 0; a < 3; ++a) {
      if (std::isfinite(c[a])) lo[a] = std::min(lo[a], c[a]), hi[a] = std::max(hi[a], c[a]);
    }
  };
  for (const CloudPoint& p : preview) grow(p);
  if (preview.empty()) {  // ASCII: one pass for the bounds
    CloudReader first(cloud);
    std::vector<CloudPoint> block;
    while (first.read(block, 1 << 20) > 0) {
      for (const CloudPoint& p : block) grow(p);
    }
  }
  if (lo[0] > hi[0]) lo = hi = {0, 0, 0};
  // Tiles: a grid of about points / tile_points cells of equal side.
  const size_t want = static_cast<size_t>(std::clamp<uint64_t>((n + o.tile_points - 1) / std::max<size_t>(1, o.tile_points), 1,
                                                               std::max<size_t>(1, o.max_tiles)));
  std::array<float, 3> extent{};
  for (int a = 0; a < 3; ++a) extent[a] = std::max(hi[a] - lo[a], 1e-3f);
  double side = std::cbrt(double(extent[0]) * extent[1] * extent[2] / double(want));
  std::array<int, 3> dims{};
  for (;;) {
    for (int a = 0; a < 3; ++a) dims[a] = std::max(1, static_cast<int>(std::ceil(extent[a] / side)));
    if (static_cast<size_t>(dims[0]) * dims[1] * dims[2] <= std::max<size_t>(1, o.max_tiles)) break;
    side *= 1.1;
  }
  const size_t tile_count = static_cast<size_t>(dims[0]) * dims[1] * dims[2];
  auto tileOf = [&](const CloudPoint& p) {
    const float c[3] = {p.x, p.y, p.z};
    size_t t = 0;
    for (int a = 0; a < 3; ++a) {
      const int i = std::isfinite(c[a]) ? std::clamp(static_cast<int>((c[a] - lo[a]) / side), 0, dims[a] - 1) : 0;
      t = t * static_cast<size_t>(dims[a]) + static_cast<size_t>(i);
    }
    return t;
  };

  std::vector<LevelBuilder> levels;
  const float diag = std::sqrt(extent[0] * extent[0] + extent[1] * extent[1] + extent[2] * extent[2]);
  for (size_t budget : o.level_points) {
    levels.emplace_back(budget);
    levels.back().origin = lo;
    levels.back().voxel = diag / float(1 << 19);  // grown as the level fills
  }
  std::vector<size_t> by_budget(levels.size());
  for (size_t k = 0; k < by_budget.size(); ++k) by_budget[k] = k;
  std::sort(by_budget.begin(), by_budget.end(), [&](size_t a, size_t b) { return levels[a].budget > levels[b].budget; });

  // The points, tile by tile, into a spill file in chunks; the chunks of a tile are joined later.
  const std::string spill_path = out + ".spill-" + std::to_string(::getpid());
  File spill = openFile(spill_path, "w+b");
  struct Chunk {
    uint64_t offset, points;
  };
  std::vector<std::vector<Chunk>> chunks(tile_count);
  std::vector<std::vector<CloudPoint>> pending(tile_count);
  std::vector<Tile> tiles(tile_count);
  for (Tile& t : tiles) {
    t.min = {std::numeric_limits<float>::max(), std::numeric_limits<float>::max(), std::numeric_limits<float>::max()};
    t.max = {-t.min[0], -t.min[1], -t.min[2]};
  }
  const size_t chunk_points = std::clamp<size_t>((size_t{64} << 20) / (tile_count * sizeof(CloudPoint)), 256, 65536);
  uint64_t spilled = 0;
  std::vector<char> packed;
  auto flush = [&](size_t t) {
    std::vector<CloudPoint>& v = pending[t];
    if (v.empty()) return;
    packPoints(v.data(), v.size(), packed);
    put(spill.get(), packed.data(), packed.size(), spill_path);
    chunks[t].push_back({spilled, v.size()});
    spilled += packed.size();
    v.clear();
  };
  // The levels look at every point of a cloud of up to 16x the finest
  // level, and at an even share of the points beyond: each look is a miss in
  // a table of many MB (0.3 us), and a denser look changes few voxels.
  size_t finest = 1;
  for (size_t b : o.level_points) finest = std::max(finest, b);
  const uint64_t level_stride = std::max<uint64_t>(1, n / (16 * uint64_t{finest}));
  std::vector<CloudPoint> block;
  uint64_t done = 0;
  try {
    while (reader.read(block, 1 << 20) > 0) {
      for (size_t i = 0; i < block.size(); ++i) {
        const CloudPoint& p = block[i];
        const size_t t = tileOf(p);
        Tile& tile = tiles[t];
        const float c[3] = {p.x, p.y, p.z};
        for (int a = 0; a < 3; ++a) tile.min[a] = std::min(tile.min[a], c[a]), tile.max[a] = std::max(tile.max[a], c[a]);
        ++tile.points;
        pending[t].push_back(p);
        if (pending[t].size() >= chunk_points) flush(t);
        if ((done + i) % level_stride != 0) continue;
        for (size_t k : by_budget) {
          if (!levels[k].add(p)) break;  // not new at this level: new at no coarser one
        }
      }
      done += block.size();
      if (progress) progress(0.8 * double(done) / double(std::max<uint64_t>(n, 1)));
    }
    for (size_t t = 0; t < tile_count; ++t) flush(t);

    // The cache: header, level and tile tables, the levels' points, the tiles' points.
    const std::string tmp = out + ".tmp-" + std::to_string(::getpid());
    File f = openFile(tmp, "wb");
    const uint64_t source_bytes = fs::file_size(cloud);
    const int64_t source_mtime = mtimeNs(cloud);
    const uint32_t nl = static_cast<uint32_t>(levels.size()), nt = static_cast<uint32_t>(tile_count);
    const uint64_t header_bytes = 8 + 8 + 8 + 8 + 4 + 4 + nl * (4 + 4 + 8 + 8) + nt * (8 + 8 + 24);
    uint64_t offset = header_bytes;
    std::vector<Level> table(nl);
    for (uint32_t k = 0; k < nl; ++k) {
      table[k] = {levels[k].voxel, levels[k].points.size(), offset};
      offset += levels[k].points.size() * kRecord;
    }
    for (Tile& t : tiles) {
      t.offset = offset;
      offset += t.points * kRecord;
    }
    put(f.get(), kMagic, 8, tmp);
    put(f.get(), &source_bytes, 8, tmp);
    put(f.get(), &source_mtime, 8, tmp);
    put(f.get(), &n, 8, tmp);
    put(f.get(), &nl, 4, tmp);
    put(f.get(), &nt, 4, tmp);
    for (const Level& l : table) {
      const uint32_t pad = 0;
      put(f.get(), &l.voxel_m, 4, tmp);
      put(f.get(), &pad, 4, tmp);
      put(f.get(), &l.points, 8, tmp);
      put(f.get(), &l.offset, 8, tmp);
    }
    for (const Tile& t : tiles) {
      put(f.get(), &t.points, 8, tmp);
      put(f.get(), &t.offset, 8, tmp);
      put(f.get(), t.min.data(), 12, tmp);
      put(f.get(), t.max.data(), 12, tmp);
    }
    for (const LevelBuilder& l : levels) {
      packPoints(l.points.data(), l.points.size(), packed);
      put(f.get(), packed.data(), packed.size(), tmp);
    }
    std::vector<char> buf;
    uint64_t copied = 0;
    for (size_t t = 0; t < tile_count; ++t) {
      for (const Chunk& c : chunks[t]) {
        buf.resize(c.points * kRecord);
        if (std::fseek(spill.get(), static_cast<long>(c.offset), SEEK_SET) != 0) throw Error("cannot seek in " + spill_path);
        get(spill.get(), buf.data(), buf.size(), spill_path);
        put(f.get(), buf.data(), buf.size(), tmp);
        copied += c.points;
      }
      if (progress) progress(0.8 + 0.2 * double(copied) / double(std::max<uint64_t>(n, 1)));
    }
    if (std::fflush(f.get()) != 0 || ::fsync(::fileno(f.get())) != 0) throw Error("cannot write " + tmp);
    f.reset();
    fs::rename(tmp, out);
  } catch (...) {
    std::error_code ec;
    fs::remove(spill_path, ec);
    fs::remove(out + ".tmp-" + std::to_string(::getpid()), ec);
    throw;
  }
  spill.reset();
  fs::remove(spill_path);
}

void CloudLod::load(const std::string& cache, uint64_t source_bytes, int64_t source_mtime) {
  File f = openFile(cache, "rb");
  char magic[8];
  uint64_t bytes = 0, n = 0;
  int64_t mtime = 0;
  uint32_t nl = 0, nt = 0;
  get(f.get(), magic, 8, cache);
  if (std::memcmp(magic, kMagic, 8) != 0) throw Error(cache + " is not a GeoYOLO LOD cache");
  get(f.get(), &bytes, 8, cache);
  get(f.get(), &mtime, 8, cache);
  if (bytes != source_bytes || mtime != source_mtime) throw Error(cache + " is stale");
  get(f.get(), &n, 8, cache);
  get(f.get(), &nl, 4, cache);
  get(f.get(), &nt, 4, cache);
  if (nl > 64 || nt > 1'000'000) throw Error(cache + " has a corrupt header");
  levels_.resize(nl);
  for (Level& l : levels_) {
    uint32_t pad = 0;
    get(f.get(), &l.voxel_m, 4, cache);
    get(f.get(), &pad, 4, cache);
    get(f.get(), &l.points, 8, cache);
    get(f.get(), &l.offset, 8, cache);
  }
  tiles_.resize(nt);
  uint64_t total = 0;
  for (Tile& t : tiles_) {
    get(f.get(), &t.points, 8, cache);
    get(f.get(), &t.offset, 8, cache);
    get(f.get(), t.min.data(), 12, cache);
    get(f.get(), t.max.data(), 12, cache);
    total += t.points;
  }
  if (total != n) throw Error(cache + " has a corrupt tile table");
  const uint64_t size = fs::file_size(cache);
  for (const Tile& t : tiles_) {
    if (t.offset + t.points * kRecord > size) throw Error(cache + " is truncated");
  }
  path_ = cache;
  points_ = n;
}

CloudLod CloudLod::openOrBuild(const std::string& cloud, const LodOptions& options,
                               const std::function<void(double)>& progress) {
  if (!fs::is_regular_file(cloud)) throw Error("cannot read " + cloud + ": no such file");
  const uint64_t bytes = fs::file_size(cloud);
  const int64_t mtime = mtimeNs(cloud);
  std::string cache = cachePath(cloud, options);
  CloudLod lod;
  try {
    lod.load(cache, bytes, mtime);
    return lod;
  } catch (const Error&) {  // missing, stale or damaged: build it again
  }
  try {
    build(cloud, cache, options, progress);
  } catch (const Error& e) {
    // A read-only folder beside the cloud: the user's cache folder instead.
    if (!options.cache_dir.empty() || std::string(e.what()).find("cannot open") == std::string::npos) throw;
    LodOptions o = options;
    const char* home = std::getenv("HOME");
    o.cache_dir = std::string(home ? home : "/tmp") + "/.cache/geoyolo/lod";
    fs::create_directories(o.cache_dir);
    cache = cachePath(cloud, o);
    build(cloud, cache, o, progress);
  }
  lod.load(cache, bytes, mtime);
  lod.built_now_ = true;
  return lod;
}

std::vector<CloudPoint> CloudLod::readPoints(uint64_t offset, uint64_t count) const {
  File f = openFile(path_, "rb");
  std::vector<char> buf(count * kRecord);
  if (std::fseek(f.get(), static_cast<long>(offset), SEEK_SET) != 0) throw Error("cannot seek in " + path_);
  get(f.get(), buf.data(), buf.size(), path_);
  std::vector<CloudPoint> out(count);
  unpackPoints(buf.data(), count, out.data());
  return out;
}

std::vector<CloudPoint> CloudLod::readLevel(size_t k) const {
  const Level& l = levels_.at(k);
  return readPoints(l.offset, l.points);
}

const std::vector<CloudPoint>& CloudLod::tilePoints(size_t t) {
  for (auto it = tile_cache_.begin(); it != tile_cache_.end(); ++it) {
    if (it->first == t) {
      tile_cache_.splice(tile_cache_.begin(), tile_cache_, it);
      return tile_cache_.front().second;
    }
  }
  tile_cache_.emplace_front(t, readPoints(tiles_[t].offset, tiles_[t].points));
  if (tile_cache_.size() > 8) tile_cache_.pop_back();
  return tile_cache_.front().second;
}

bool CloudLod::nearest(const std::array<float, 3>& q, float radius_m, CloudPoint& out, double* distance_m) {
  double best = double(radius_m) * radius_m;
  bool found = false;
  for (size_t t = 0; t < tiles_.size(); ++t) {
    const Tile& tile = tiles_[t];
    if (tile.points == 0) continue;
    double gap = 0;  // squared distance from q to the tile's box
    for (int a = 0; a < 3; ++a) {
      const double d = std::max({double(tile.min[a]) - q[a], 0.0, double(q[a]) - tile.max[a]});
      gap += d * d;
    }
    if (gap > best) continue;
    for (const CloudPoint& p : tilePoints(t)) {
      const double dx = p.x - q[0], dy = p.y - q[1], dz = p.z - q[2];
      const double d2 = dx * dx + dy * dy + dz * dz;
      if (d2 <= best) {
        best = d2;
        out = p;
        found = true;
      }
    }
  }
  if (found && distance_m) *distance_m = std::sqrt(best);
  return found;
}

}  // namespace geoyolo::io
