// SPDX-License-Identifier: GPL-3.0-or-later
#include "test_support.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

namespace fs = std::filesystem;

namespace geoyolo::test {

namespace {
struct TempDirs {
  std::vector<std::string> dirs;
  ~TempDirs() {
    std::error_code ec;
    for (const auto& d : dirs) fs::remove_all(d, ec);
  }
};
TempDirs& tempDirs() {
  static TempDirs t;
  return t;
}
}  // namespace

std::string makeTempDir(const std::string& tag) {
  static int counter = 0;
  const fs::path p = fs::temp_directory_path() /
                     ("geoyolo_" + tag + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
  fs::remove_all(p);
  fs::create_directories(p);
  tempDirs().dirs.push_back(p.string());
  return p.string();
}

std::string sharedDir() {
  if (const char* env = std::getenv("GEOYOLO_SHARED_DIR")) return env;
  return GEOYOLO_SHARED_DIR;
}

std::string configPath(const std::string& name) { return std::string(GEOYOLO_CONFIG_DIR) + "/" + name; }

bool haveShared(const std::string& relative) { return fs::exists(fs::path(sharedDir()) / relative); }

void writeText(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

std::string readText(const std::string& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

}  // namespace geoyolo::test
