// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/io/image_folder.h"

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "geoyolo_slam/common/error.h"

namespace fs = std::filesystem;

namespace geoyolo::io {

std::vector<std::string> colourImagesOf(const std::string& dir) {
  std::vector<std::string> out;
  fs::path root(dir);
  if (!fs::is_directory(root)) throw Error(dir + ": not a folder");
  if (fs::exists(root / "rgb")) root /= "rgb";
  for (const auto& e : fs::directory_iterator(root)) {
    if (!e.is_regular_file() && !e.is_symlink()) continue;
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (ext == ".png" || ext == ".jpg" || ext == ".jpeg") out.push_back(e.path().string());
  }
  std::sort(out.begin(), out.end());
  if (out.empty()) throw Error(dir + ": no .png or .jpg images (nor in its rgb/ folder)");
  return out;
}

size_t residentBytes() {
  std::ifstream statm("/proc/self/statm");
  size_t pages_total = 0, pages_resident = 0;
  if (!(statm >> pages_total >> pages_resident)) return 0;
  return pages_resident * static_cast<size_t>(sysconf(_SC_PAGESIZE));
}

}  // namespace geoyolo::io
