// SPDX-License-Identifier: GPL-3.0-or-later
// Clouds of any size (docs/archive.md): block-wise PLY / PCD reading and
// writing, conversion in bounded memory, and the level-of-detail cache that
// answers picks from the full resolution.
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/dense/dense_mapper.h"
#include "geoyolo_slam/io/cloud_lod.h"
#include "geoyolo_slam/io/cloud_stream.h"
#include "test_support.h"

using namespace geoyolo;
namespace fs = std::filesystem;

namespace {

/// A room's walls and floor, `n` points, colours from the position.
std::vector<io::CloudPoint> room(size_t n, uint32_t seed = 7) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<io::CloudPoint> pts(n);
  for (size_t i = 0; i < n; ++i) {
    io::CloudPoint& p = pts[i];
    const float a = 6 * u(rng), b = 4 * u(rng);
    switch (i % 3) {
      case 0: p.x = a, p.y = b, p.z = 0; break;          // floor
      case 1: p.x = a, p.y = 0, p.z = 2.5f * u(rng); break;  // a wall
      default: p.x = 0, p.y = b, p.z = 2.5f * u(rng);    // another
    }
    p.r = static_cast<uint8_t>(40 * p.x), p.g = static_cast<uint8_t>(60 * p.y), p.b = static_cast<uint8_t>(100 * p.z);
  }
  return pts;
}

void writeCloud(const std::string& path, const std::vector<io::CloudPoint>& pts) {
  io::CloudWriter w(path, pts.size());
  w.write(pts.data(), pts.size());
  w.finish();
}

std::vector<io::CloudPoint> readAll(const std::string& path) {
  io::CloudReader r(path);
  std::vector<io::CloudPoint> all, block;
  while (r.read(block, 1000) > 0) all.insert(all.end(), block.begin(), block.end());
  return all;
}

bool same(const io::CloudPoint& a, const io::CloudPoint& b) {
  return a.x == b.x && a.y == b.y && a.z == b.z && a.r == b.r && a.g == b.g && a.b == b.b;
}

}  // namespace

TEST(CloudStream, PlyAndPcdRoundTripBitExactAndPclReadsWhatIsWritten) {
  const std::string dir = test::makeTempDir("cloud_stream");
  const std::vector<io::CloudPoint> pts = room(12'345);
  writeCloud(dir + "/a.ply", pts);
  const io::ConversionStats s = io::convertCloudFile(dir + "/a.ply", dir + "/b.pcd", 1000);
  EXPECT_EQ(s.points, pts.size());
  io::convertCloudFile(dir + "/b.pcd", dir + "/c.ply", 777);
  const std::vector<io::CloudPoint> back = readAll(dir + "/c.ply");
  ASSERT_EQ(back.size(), pts.size());
  for (size_t i = 0; i < pts.size(); ++i) ASSERT_TRUE(same(back[i], pts[i])) << i;
  EXPECT_EQ(test::readText(dir + "/a.ply").substr(200), test::readText(dir + "/c.ply").substr(200));

  // PCL reads both files as the points written, and writes files this reader reads.
  for (const char* name : {"/a.ply", "/b.pcd"}) {
    const dense::Cloud::Ptr c = dense::loadCloud(dir + name);
    ASSERT_EQ(c->size(), pts.size()) << name;
    EXPECT_EQ(c->points[100].x, pts[100].x) << name;
    EXPECT_EQ(c->points[100].g, pts[100].g) << name;
    dense::saveCloud(*c, dir + "/pcl" + name);
    const std::vector<io::CloudPoint> again = readAll(dir + "/pcl" + name);
    ASSERT_EQ(again.size(), pts.size()) << name;
    EXPECT_TRUE(same(again[12'000], pts[12'000])) << name;
  }
  // ASCII, as other tools write it.
  std::ofstream(dir + "/t.ply") << "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                                   "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
                                   "property float intensity\nend_header\n1 2 3 10 20 30 0.5\n-1 0.5 2 1 2 3 0.1\n";
  std::ofstream(dir + "/t.pcd") << "VERSION .7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\nWIDTH 2\n"
                                   "HEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3 660510\n-1 0.5 2 66051\n";
  for (const char* name : {"/t.ply", "/t.pcd"}) {
    const std::vector<io::CloudPoint> t = readAll(dir + name);
    ASSERT_EQ(t.size(), 2u) << name;
    EXPECT_EQ(t[1].x, -1.f) << name;
    EXPECT_EQ(t[1].y, 0.5f) << name;
    EXPECT_EQ(t[0].g, 20) << name;  // PCD: 660510 = 0x0A141E
    EXPECT_EQ(t[0].b, 30) << name;
  }
}

TEST(CloudStream, BadFilesAreRefusedWithAMessageAndLeaveNoOutput) {
  const std::string dir = test::makeTempDir("cloud_bad");
  writeCloud(dir + "/ok.ply", room(1000));
  const std::string whole = test::readText(dir + "/ok.ply");
  auto refused = [&](const std::string& name, const std::string& text, const std::string& why) {
    test::writeText(dir + "/" + name, text);
    try {
      io::convertCloudFile(dir + "/" + name, dir + "/out.pcd");
      ADD_FAILURE() << name << " was converted";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(why), std::string::npos) << name << ": " << e.what();
    }
    EXPECT_FALSE(fs::exists(dir + "/out.pcd")) << name;
  };
  refused("short.ply", whole.substr(0, whole.size() - 100), "shorter than its header says");
  refused("big.ply", "ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\nend_header\n", "binary_big_endian");
  refused("noxyz.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float a\nend_header\n1\n", "no x, y, z");
  refused("z.pcd", "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary_compressed\n",
          "a block at a time");
  refused("empty.ply", "", "not a PLY file");
  refused("text.txt", "hello", "extension");
  refused("few.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
                     "end_header\n1 2 3\n4 5\n", "too few values");
}

TEST(CloudStream, AFileConvertsInMemoryFarBelowItsSize) {
  const std::string dir = test::makeTempDir("cloud_big");
  // 16 M points: a 240 MB PLY, written in blocks here too.
  constexpr size_t kPoints = 16u << 20;
  {
    io::CloudWriter w(dir + "/big.ply", kPoints);
    const std::vector<io::CloudPoint> block = room(1 << 20);
    for (size_t i = 0; i < kPoints / block.size(); ++i) w.write(block.data(), block.size());
    w.finish();
  }
  const uint64_t bytes = fs::file_size(dir + "/big.ply");
  ASSERT_GT(bytes, 200u << 20);
  writeCloud(dir + "/small.ply", room(1000));
  // Peak memory of the converter on a small and on the big file: the
  // difference is what the points cost (the libraries' share is the same).
  auto peakMb = [&](const std::string& in, const std::string& out) {
    const pid_t pid = fork();
    if (pid == 0) {
      const std::string bin = std::string(GEOYOLO_BIN_DIR) + "/geoyolo_convert_cloud";
      execl(bin.c_str(), bin.c_str(), in.c_str(), out.c_str(), static_cast<char*>(nullptr));
      _exit(127);
    }
    int status = 0;
    rusage use{};
    EXPECT_EQ(wait4(pid, &status, 0, &use), pid);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << in;
    return use.ru_maxrss / 1024.0;
  };
  const double small_mb = peakMb(dir + "/small.ply", dir + "/small.pcd");
  const double big_mb = peakMb(dir + "/big.ply", dir + "/big.pcd");
  EXPECT_GE(fs::file_size(dir + "/big.pcd"), uint64_t{kPoints} * 16);  // x y z rgb: 16 bytes a point
  EXPECT_LT(fs::file_size(dir + "/big.pcd"), uint64_t{kPoints} * 16 + 1000);
  EXPECT_LT(big_mb - small_mb, 32.0) << "the converter held " << big_mb << " MB for a " << bytes / (1 << 20)
                                     << " MB file, " << small_mb << " MB for a small one";
  io::CloudReader r(dir + "/big.pcd");
  EXPECT_EQ(r.points(), kPoints);
}

TEST(CloudLod, LevelsFitTheirBudgetsAndAPickFromTheTilesIsTheTrueNearestPoint) {
  const std::string dir = test::makeTempDir("cloud_lod");
  const std::vector<io::CloudPoint> pts = room(300'000);
  writeCloud(dir + "/room.ply", pts);
  io::LodOptions o;
  o.level_points = {2'000, 20'000};
  o.tile_points = 20'000;
  double last = -1;
  io::CloudLod lod = io::CloudLod::openOrBuild(dir + "/room.ply", o, [&](double f) { last = f; });
  EXPECT_TRUE(lod.builtNow());
  EXPECT_NEAR(last, 1.0, 1e-9);
  EXPECT_EQ(lod.points(), pts.size());
  ASSERT_EQ(lod.levels(), 2u);
  for (size_t k = 0; k < 2; ++k) {
    EXPECT_LE(lod.levelPoints(k), o.level_points[k]);
    EXPECT_GT(lod.levelPoints(k), o.level_points[k] / 8) << "level " << k << " is too sparse";
  }
  EXPECT_GT(lod.levelVoxel(0), lod.levelVoxel(1));
  EXPECT_GE(lod.tiles(), 8u);
  // The preview covers the room: its points span the floor and both walls.
  const std::vector<io::CloudPoint> coarse = lod.readLevel(0);
  float max_x = 0, max_z = 0;
  for (const io::CloudPoint& p : coarse) max_x = std::max(max_x, p.x), max_z = std::max(max_z, p.z);
  EXPECT_GT(max_x, 5.5f);
  EXPECT_GT(max_z, 2.3f);

  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(-0.05f, 0.05f);
  for (int k = 0; k < 50; ++k) {
    const io::CloudPoint& near = pts[static_cast<size_t>(k) * 5'999];
    const std::array<float, 3> q{near.x + u(rng), near.y + u(rng), near.z + u(rng)};
    double best = 1e9;
    size_t best_i = 0;
    for (size_t i = 0; i < pts.size(); ++i) {
      const double d = std::hypot(pts[i].x - q[0], pts[i].y - q[1], pts[i].z - q[2]);
      if (d < best) best = d, best_i = i;
    }
    io::CloudPoint got;
    double d = 0;
    ASSERT_TRUE(lod.nearest(q, 0.2f, got, &d)) << k;
    EXPECT_NEAR(d, best, 1e-6) << k;
    EXPECT_TRUE(same(got, pts[best_i]) || std::abs(d - best) < 1e-9) << k;
  }
  io::CloudPoint none;
  EXPECT_FALSE(lod.nearest({3.f, 2.f, 1.2f}, 0.1f, none)) << "the middle of the room is empty";

  // Reused while the cloud is unchanged, rebuilt when it changes.
  EXPECT_FALSE(io::CloudLod::openOrBuild(dir + "/room.ply", o).builtNow());
  fs::last_write_time(dir + "/room.ply", fs::last_write_time(dir + "/room.ply") + std::chrono::seconds(5));
  EXPECT_TRUE(io::CloudLod::openOrBuild(dir + "/room.ply", o).builtNow());
  // A damaged cache is rebuilt, not trusted.
  test::writeText(io::CloudLod::cachePath(dir + "/room.ply", o), "GYLOD01 garbage");
  EXPECT_TRUE(io::CloudLod::openOrBuild(dir + "/room.ply", o).builtNow());
}

TEST(CloudStream, ASampleOfABinaryFileSpreadsOverAllOfIt) {
  const std::string dir = test::makeTempDir("cloud_sample");
  std::vector<io::CloudPoint> pts(100'000);
  for (size_t i = 0; i < pts.size(); ++i) pts[i].x = static_cast<float>(i);
  writeCloud(dir + "/line.pcd", pts);
  io::CloudReader r(dir + "/line.pcd");
  const std::vector<io::CloudPoint> s = r.sample(6'400);
  EXPECT_EQ(s.size(), 6'400u);
  float hi = 0;
  for (const io::CloudPoint& p : s) hi = std::max(hi, p.x);
  EXPECT_GT(hi, 98'000.f);
  EXPECT_EQ(s[0].x, 0.f);
  std::vector<io::CloudPoint> first;
  EXPECT_EQ(r.read(first, 10), 10u);
  EXPECT_EQ(first[9].x, 9.f) << "sampling moved the reader";
}
