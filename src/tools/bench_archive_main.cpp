// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_bench_archive: what an operator waits for in the archive -- login
// (Argon2id verification included; the thesis: 43 ms), a session check, an
// audit line, a catalogued run -- on a scratch archive (SQLite by default, or
// the back-end of --archive DIR's archive.yaml). Prints a table.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <unistd.h>

#include <sys/resource.h>
#include <sys/wait.h>

#include <cstring>
#include <fstream>
#include <random>
#include <sstream>

#include "geoyolo_slam/archive/archive.h"
#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/io/cloud_lod.h"
#include "geoyolo_slam/io/cloud_stream.h"

namespace ga = geoyolo::archive;
namespace fs = std::filesystem;

namespace {

struct Stat {
  double median = 0, p90 = 0;
};

Stat timeIt(int n, const std::function<void(int)>& f) {
  std::vector<double> ms;
  for (int i = 0; i < n; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    f(i);
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  return {ms[ms.size() / 2], ms[std::min(ms.size() - 1, ms.size() * 9 / 10)]};
}

double secondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// A floor of 10 x 10 rooms (60 x 40 m): floors and walls, `points` of them,
/// written as a binary PLY in blocks.
void generateSite(const std::string& path, uint64_t points) {
  geoyolo::io::CloudWriter w(path, points);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<geoyolo::io::CloudPoint> block(1 << 18);
  for (uint64_t done = 0; done < points;) {
    const size_t n = static_cast<size_t>(std::min<uint64_t>(block.size(), points - done));
    for (size_t i = 0; i < n; ++i) {
      geoyolo::io::CloudPoint& p = block[i];
      const float rx = std::floor(10 * u(rng)) * 6, ry = std::floor(10 * u(rng)) * 4;
      const float a = u(rng), b = u(rng), h = 2.5f * u(rng);
      switch ((done + i) % 3) {
        case 0: p.x = rx + 6 * a, p.y = ry + 4 * b, p.z = 0; break;
        case 1: p.x = rx + 6 * a, p.y = ry, p.z = h; break;
        default: p.x = rx, p.y = ry + 4 * b, p.z = h;
      }
      p.r = static_cast<uint8_t>(4 * p.x), p.g = static_cast<uint8_t>(6 * p.y), p.b = static_cast<uint8_t>(100 * p.z);
    }
    w.write(block.data(), n);
    done += n;
  }
  w.finish();
}

/// Empties the page cache (root only): a first opening reads from the disk.
bool dropCaches() {
  ::sync();
  std::ofstream f("/proc/sys/vm/drop_caches");
  if (!f) return false;
  f << "3\n";
  return static_cast<bool>(f);
}

/// Runs `f` in a child process; its peak RSS in MB (-1 when it failed).
double inChild(const std::function<void()>& f) {
  std::fflush(stdout);
  const pid_t pid = ::fork();
  if (pid == 0) {
    try {
      f();
    } catch (const std::exception& e) {
      std::fprintf(stderr, "geoyolo_bench_archive: %s\n", e.what());
      std::fflush(stdout);
      ::_exit(1);
    }
    std::fflush(stdout);
    ::_exit(0);
  }
  int status = 0;
  rusage use{};
  ::wait4(pid, &status, 0, &use);
  return WIFEXITED(status) && WEXITSTATUS(status) == 0 ? use.ru_maxrss / 1024.0 : -1;
}

struct CloudRow {
  double gb = 0;
  uint64_t points = 0;
  double preview_s = 0, lod_s = 0, finest_s = 0, reopen_s = 0, pick_cold_ms = 0, pick_warm_ms = 0;
  double view_mb = 0, convert_mb_s = 0, convert_mb = 0;
  bool cold = false;
};

/// Opening a generated cloud of `gb` GB as the map viewer does: the preview,
/// the cache, the levels, a pick; then a second opening and a conversion.
CloudRow benchCloud(double gb, const std::string& dir, bool keep) {
  CloudRow row;
  row.gb = gb;
  const std::string ply = dir + "/site_" + std::to_string(static_cast<int>(gb * 10)) + ".ply";
  const std::string pcd = dir + "/site_" + std::to_string(static_cast<int>(gb * 10)) + ".pcd";
  row.points = static_cast<uint64_t>(gb * 1e9 / 15);
  std::fprintf(stderr, "generating %s (%.1f GB)...\n", ply.c_str(), gb);
  generateSite(ply, row.points);
  std::remove(geoyolo::io::CloudLod::cachePath(ply).c_str());
  row.cold = dropCaches();
  // The timings travel from the child through a small file.
  const std::string out = dir + "/timings.txt";
  row.view_mb = inChild([&] {
    const auto t0 = std::chrono::steady_clock::now();
    geoyolo::io::CloudReader r(ply);
    const std::vector<geoyolo::io::CloudPoint> preview = r.sample(200'000);
    const double preview_s = secondsSince(t0);
    double lod_s = 0, finest_s = 0;
    geoyolo::io::CloudLod lod = geoyolo::io::CloudLod::openOrBuild(ply);
    lod_s = secondsSince(t0);
    for (size_t k = 0; k < lod.levels(); ++k) (void)lod.readLevel(k).size();
    finest_s = secondsSince(t0);
    std::mt19937 rng(5);
    std::uniform_int_distribution<size_t> pick(0, preview.size() - 1);
    geoyolo::io::CloudPoint hit;
    const auto t1 = std::chrono::steady_clock::now();
    lod.nearest({preview[pick(rng)].x, preview[pick(rng)].y, preview[pick(rng)].z}, 0.05f, hit);
    const double cold_ms = secondsSince(t1) * 1e3;
    std::vector<double> warm;
    for (int i = 0; i < 20; ++i) {
      const geoyolo::io::CloudPoint& q = preview[pick(rng)];
      const auto t2 = std::chrono::steady_clock::now();
      lod.nearest({q.x + 0.01f, q.y, q.z}, 0.05f, hit);
      warm.push_back(secondsSince(t2) * 1e3);
    }
    std::sort(warm.begin(), warm.end());
    std::ofstream(out) << preview_s << " " << lod_s << " " << finest_s << " " << cold_ms << " " << warm[warm.size() / 2];
  });
  {
    std::ifstream in(out);
    in >> row.preview_s >> row.lod_s >> row.finest_s >> row.pick_cold_ms >> row.pick_warm_ms;
  }
  dropCaches();
  inChild([&] {
    const auto t0 = std::chrono::steady_clock::now();
    geoyolo::io::CloudLod lod = geoyolo::io::CloudLod::openOrBuild(ply);
    (void)lod.readLevel(lod.levels() - 1).size();
    std::ofstream(out) << secondsSince(t0);
  });
  {
    std::ifstream in(out);
    in >> row.reopen_s;
  }
  dropCaches();
  row.convert_mb = inChild([&] {
    const geoyolo::io::ConversionStats s = geoyolo::io::convertCloudFile(ply, pcd);
    std::ofstream(out) << s.bytes_in / 1e6 / s.seconds;
  });
  {
    std::ifstream in(out);
    in >> row.convert_mb_s;
  }
  for (const std::string& f : {pcd, out}) std::remove(f.c_str());
  if (!keep) {
    for (const std::string& f : {ply, geoyolo::io::CloudLod::cachePath(ply)}) std::remove(f.c_str());
  }
  return row;
}

}  // namespace

int main(int argc, char** argv) {
  std::string dir, cloud_dir = "/tmp", clouds;
  bool keep = false;
  int n = 30;
  try {
    for (geoyolo::cli::Args args(argc, argv); args.next();) {
      const std::string& a = args.current();
      if (args.help()) {
        std::printf("usage: geoyolo_bench_archive [--archive DIR] [--repeat N] [--clouds \"1 5 10\" [--cloud-dir DIR]]\n"
                    "  DIR: an archive folder whose archive.yaml picks the back-end (default: a scratch SQLite one)\n"
                    "  --clouds: also open generated clouds of these sizes in GB as the map viewer does (the disk\n"
                    "  under --cloud-dir, default /tmp, needs about 4x the largest; root empties the page cache first;\n"
                    "  --keep leaves the generated site_<10 x GB>.ply and its .lod there)\n");
        return 0;
      } else if (a == "--archive") {
        dir = args.value();
      } else if (a == "--clouds") {
        clouds = args.value();
      } else if (a == "--keep") {
        keep = true;
      } else if (a == "--cloud-dir") {
        cloud_dir = args.value();
      } else if (a == "--repeat") {
        n = std::max(3, std::stoi(args.value()));
      } else {
        throw geoyolo::Error("unknown option " + a);
      }
    }
    const bool scratch = dir.empty();
    if (scratch) dir = (fs::temp_directory_path() / ("geoyolo_bench_archive_" + std::to_string(::getpid()))).string();
    ga::ArchiveConfig config = ga::loadArchiveConfig(dir);
    ga::Archive archive(config);
    const std::string user = "bench-" + std::to_string(::getpid()), password = "bench password 1234";
    ga::Session admin = archive.accounts().accountCount() == 0 ? archive.accounts().registerAccount(user, password)
                                                              : ga::Session{};
    if (admin.token.empty()) throw geoyolo::Error(dir + " already has accounts: bench a new archive folder");
    const Stat login = timeIt(n, [&](int) { archive.accounts().login(user, password); });
    const Stat wrong = timeIt(n, [&](int) {
      try {
        archive.accounts().login("nobody", password);
      } catch (const ga::AccessDenied&) {
      }
    });
    const Stat check = timeIt(n * 10, [&](int) { archive.accounts().authenticate(admin.token); });
    const Stat audit = timeIt(n * 10, [&](int i) { archive.audit().info("bench", "bench", user, std::to_string(i)); });
    const std::string out = dir + "/bench_run";
    fs::create_directories(out);
    { std::FILE* f = std::fopen((out + "/trajectory.txt").c_str(), "w"); if (f) { std::fputs("0 0 0 0 0 0 0 1\n", f); std::fclose(f); } }
    const Stat run = timeIt(n, [&](int) {
      const int64_t id = archive.catalogue().startRun(admin, {"bench", "bench.yaml", "", "lockstep", out, ""});
      archive.catalogue().finishRun(admin, id, "completed", 0.01);
    });
    const Stat list = timeIt(n, [&](int) { archive.catalogue().listRuns(admin, true); });
    std::printf("archive: %s (Argon2id: %llu passes over %zu MiB)\n\n", archive.database().describe().c_str(),
                config.policy.hash_ops, config.policy.hash_memory_bytes >> 20);
    std::printf("| operation | ms median | ms p90 | thesis |\n|---|---|---|---|\n");
    std::printf("| login (hash verified, session opened, audited) | %.1f | %.1f | 43 |\n", login.median, login.p90);
    std::printf("| login of an unknown name (same hash work) | %.1f | %.1f | |\n", wrong.median, wrong.p90);
    std::printf("| session check | %.3f | %.3f | |\n", check.median, check.p90);
    std::printf("| audit line | %.3f | %.3f | |\n", audit.median, audit.p90);
    std::printf("| catalogued run (start + end, 1 output hashed) | %.2f | %.2f | |\n", run.median, run.p90);
    std::printf("| run list (%d runs) | %.2f | %.2f | |\n", n, list.median, list.p90);
    if (scratch) fs::remove_all(dir);
    if (!clouds.empty()) {
      std::vector<CloudRow> rows;
      std::istringstream sizes(clouds);
      for (double gb; sizes >> gb;) rows.push_back(benchCloud(gb, cloud_dir, keep));
      std::printf("\n| cloud | points | preview shown s | LOD built s (first opening) | finest level s | reopened s | "
                  "pick ms (cold / warm) | peak MB (opening) | PLY->PCD MB/s | peak MB (conversion) |\n"
                  "|---|---|---|---|---|---|---|---|---|---|\n");
      for (const CloudRow& r : rows) {
        std::printf("| %.1f GB%s | %.0fM | %.2f | %.1f | %.1f | %.2f | %.1f / %.2f | %.0f | %.0f | %.0f |\n", r.gb,
                    r.cold ? "" : " (warm cache)", r.points / 1e6, r.preview_s, r.lod_s, r.finest_s, r.reopen_s,
                    r.pick_cold_ms, r.pick_warm_ms, r.view_mb, r.convert_mb_s, r.convert_mb);
      }
      std::printf("\nthesis: a 5 GB cloud opened in 6 s, 10 GB in 10 s; a point's coordinates in 172 ms\n");
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_bench_archive: error: %s\n", e.what());
    return 1;
  }
}
