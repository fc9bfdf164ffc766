// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_bench_pick: the operator tools' response times (docs/architecture.md 9 reports
// a point's coordinates in 172 ms and a 5 GB cloud opened in 6 s): loading a
// cloud file, building the picking index, and one pick, for saved maps and
// for generated clouds of a chosen size (written as binary PCD first).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/dense/dense_mapper.h"
#include "geoyolo_slam/dense/point_picker.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

/// `n` points on the six faces of a 6 x 5 x 3 m room, 1 cm noise.
geoyolo::dense::Cloud roomCloud(size_t n, std::mt19937& rng) {
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::normal_distribution<float> noise(0.f, 0.01f);
  geoyolo::dense::Cloud c;
  c.reserve(n);
  const float size[3] = {6.f, 5.f, 3.f};
  for (size_t i = 0; i < n; ++i) {
    pcl::PointXYZRGB p;
    const int face = static_cast<int>(i % 6), axis = face / 2;
    float xyz[3] = {u(rng) * size[0], u(rng) * size[1], u(rng) * size[2]};
    xyz[axis] = (face % 2 ? size[axis] : 0.f) + noise(rng);
    p.x = xyz[0], p.y = xyz[1], p.z = xyz[2];
    p.r = p.g = p.b = static_cast<uint8_t>(i % 256);
    c.push_back(p);
  }
  return c;
}

void benchOne(const std::string& name, const std::string& path, int picks, std::mt19937& rng) {
  const double mb = static_cast<double>(fs::file_size(path)) / (1024.0 * 1024.0);
  auto t0 = Clock::now();
  const geoyolo::dense::Cloud::Ptr cloud = geoyolo::dense::loadCloud(path);
  const double load_ms = msSince(t0);
  geoyolo::dense::PointPicker picker(0.05);
  t0 = Clock::now();
  picker.setCloud(*cloud);
  picker.pick(Eigen::Vector3d(cloud->front().x, cloud->front().y, cloud->front().z));  // builds the index
  const double index_ms = msSince(t0);
  picker.reset();
  std::vector<double> us;
  std::uniform_int_distribution<size_t> any(0, cloud->size() - 1);
  std::normal_distribution<double> off(0.0, 0.02);
  size_t snapped = 0;
  for (int k = 0; k < picks; ++k) {
    const auto& q = (*cloud)[any(rng)];
    const Eigen::Vector3d click(q.x + off(rng), q.y + off(rng), q.z + off(rng));
    t0 = Clock::now();
    snapped += picker.pick(click).snapped;
    us.push_back(1000.0 * msSince(t0));
    if (picker.picks().size() > 100) picker.reset();
  }
  std::sort(us.begin(), us.end());
  std::printf("| %s | %zu | %.1f | %.0f | %.0f | %.1f / %.1f | %.0f %% |\n", name.c_str(), cloud->size(), mb, load_ms,
              index_ms, us[us.size() / 2], us[us.size() * 9 / 10], 100.0 * snapped / picks);
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> files;
  std::vector<size_t> sizes;
  int picks = 1000;
  try {
    for (geoyolo::cli::Args args(argc, argv); args.next();) {
      const std::string& a = args.current();
      if (args.help()) {
        std::printf(
            "usage: geoyolo_bench_pick [cloud.ply|cloud.pcd ...] [--points N ...] [--picks N]\n"
            "  per cloud: file size, load, picking index (octree) and one pick (click 2 cm off a point);\n"
            "  --points N generates an N-point room cloud, saves it as binary PCD and benchmarks that\n");
        return 0;
      } else if (a == "--points") {
        sizes.push_back(static_cast<size_t>(std::stod(args.value())));
      } else if (a == "--picks") {
        picks = std::max(10, std::stoi(args.value()));
      } else if (!a.empty() && a[0] == '-') {
        throw geoyolo::Error("unknown option " + a);
      } else {
        files.push_back(a);
      }
    }
    if (files.empty() && sizes.empty()) throw geoyolo::Error("no cloud file and no --points given (--help)");
    std::mt19937 rng(7);
    std::printf("| cloud | points | file (MiB) | load (ms) | picking index (ms) | one pick (us, median / p90) "
                "| snapped |\n");
    std::printf("|---|---|---|---|---|---|---|\n");
    for (const std::string& f : files) benchOne(fs::path(f).filename().string(), f, picks, rng);
    const fs::path tmp = fs::temp_directory_path() / ("geoyolo_bench_pick_" + std::to_string(::getpid()));
    fs::create_directories(tmp);
    for (size_t n : sizes) {
      const std::string path = (tmp / ("room_" + std::to_string(n) + ".pcd")).string();
      geoyolo::dense::saveCloud(roomCloud(n, rng), path);
      benchOne("generated room", path, picks, rng);
      fs::remove(path);
    }
    fs::remove_all(tmp);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_bench_pick: %s\n", e.what());
    return 1;
  }
  return 0;
}
