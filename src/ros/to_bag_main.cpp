// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_to_bag: TUM/Bonn folder -> ROS 1 bag in the official TUM layout.
#include <cstdio>
#include <string>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/ros/tum_bag_writer.h"

int main(int argc, char** argv) {
  std::string folder, bag, config;
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "-h" || a == "--help") {
        std::printf(
            "usage: geoyolo_to_bag <dataset-folder> <out.bag> --config camera.yaml\n\n"
            "Writes /camera/rgb/image_color (rgb8), /camera/depth/image (32FC1 metres),\n"
            "both camera_info topics and /tf groundtruth (world -> kinect) when the folder\n"
            "has groundtruth.txt; bag time = dataset timestamps.\n");
        return 0;
      } else if (a == "--config") {
        if (i + 1 >= argc) throw geoyolo::Error("--config needs a value");
        config = argv[++i];
      } else if (folder.empty()) {
        folder = a;
      } else if (bag.empty()) {
        bag = a;
      } else {
        throw geoyolo::Error("unexpected argument " + a);
      }
    }
    if (folder.empty() || bag.empty() || config.empty()) {
      std::fprintf(stderr, "usage: geoyolo_to_bag <dataset-folder> <out.bag> --config camera.yaml\n");
      return 2;
    }
    const geoyolo::camera::CameraConfig cam = geoyolo::io::loadCameraConfig(config);
    geoyolo::io::TumDatasetReader::Options opt;
    opt.max_association_dt_s = cam.max_association_dt_s;
    opt.depth = cam.depth;
    const geoyolo::io::TumDatasetReader reader(folder, opt);
    const auto s = geoyolo::ros_io::writeTumBag(reader, cam, bag);
    std::printf("wrote %s: %zu rgb/depth frames, %zu groundtruth poses\n", bag.c_str(), s.frames,
                s.groundtruth_poses);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_to_bag: error: %s\n", e.what());
    return 1;
  }
}
