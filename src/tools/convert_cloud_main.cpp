// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_convert_cloud: PLY <-> PCD (binary), written atomically. Streams a
// block of points at a time, so a file larger than memory converts; a
// binary_compressed PCD (which cannot be read in blocks) goes through PCL.
#include <algorithm>
#include <cstdio>
#include <string>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/dense/dense_mapper.h"
#include "geoyolo_slam/io/cloud_stream.h"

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
    geoyolo::io::ConversionStats s;
    try {
      s = geoyolo::io::convertCloudFile(argv[1], argv[2]);
    } catch (const geoyolo::Error& e) {
      if (std::string(e.what()).find("a block at a time") == std::string::npos) throw;
      const auto cloud = geoyolo::dense::loadCloud(argv[1]);  // compressed PCD: whole, in memory
      geoyolo::dense::saveCloud(*cloud, argv[2]);
      std::printf("%s -> %s: %zu points (compressed PCD, read whole)\n", argv[1], argv[2], cloud->size());
      return 0;
    }
    std::printf("%s -> %s: %llu points, %.1f MB in %.2f s (%.0f MB/s)\n", argv[1], argv[2],
                static_cast<unsigned long long>(s.points), s.bytes_in / 1e6, s.seconds,
                s.bytes_in / 1e6 / std::max(s.seconds, 1e-9));
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_convert_cloud: error: %s\n", e.what());
    return 1;
  }
}
