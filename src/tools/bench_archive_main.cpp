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

#include "geoyolo_slam/archive/archive.h"
#include "geoyolo_slam/common/cli.h"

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

}  // namespace

int main(int argc, char** argv) {
  std::string dir;
  int n = 30;
  try {
    for (geoyolo::cli::Args args(argc, argv); args.next();) {
      const std::string& a = args.current();
      if (args.help()) {
        std::printf("usage: geoyolo_bench_archive [--archive DIR] [--repeat N]\n"
                    "  DIR: an archive folder whose archive.yaml picks the back-end (default: a scratch SQLite one)\n");
        return 0;
      } else if (a == "--archive") {
        dir = args.value();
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
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_bench_archive: error: %s\n", e.what());
    return 1;
  }
}
