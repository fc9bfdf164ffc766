// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_convert_cloud: PLY <-> PCD (binary), written atomically.
#include <cstdio>
#include <string>

#include "geoyolo_slam/dense/dense_mapper.h"

int main(int argc, char** argv) {
  if (argc == 2 && (std::string(argv[1]) == "-h" || std::string(argv[1]) == "--help")) {
    std::printf("usage: geoyolo_convert_cloud IN.ply|IN.pcd OUT.ply|OUT.pcd\n");
    return 0;
  }
  if (argc != 3) {
    std::fprintf(stderr, "usage: geoyolo_convert_cloud IN.ply|IN.pcd OUT.ply|OUT.pcd\n");
    return 2;
  }
  try {
    const auto cloud = geoyolo::dense::loadCloud(argv[1]);
    geoyolo::dense::saveCloud(*cloud, argv[2]);
    std::printf("%s -> %s: %zu points\n", argv[1], argv[2], cloud->size());
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_convert_cloud: error: %s\n", e.what());
    return 1;
  }
}
