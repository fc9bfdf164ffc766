// SPDX-License-Identifier: GPL-3.0-or-later
// The layer order of the sources, and a test that every include follows it.
//
// A module is a folder of src/ and of include/geoyolo_slam/. A file may
// include its own module and the modules of lower layers, never a module of
// its own layer or of a higher one. This table is the one place the order is
// written down (docs/architecture.md explains it).
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <regex>
#include <set>
#include <string>
#include <vector>

#include <unistd.h>

namespace {

namespace fs = std::filesystem;

const std::vector<std::vector<std::string>> kLayers = {
    {"common"},                                  // errors, timing, YAML reading, CLI and JSON helpers
    {"camera"},                                  // calibration types, the pinhole model
    {"io"},                                      // datasets, depth decoding, trajectories, atomic files
    {"features", "detection", "synth", "eval", "archive"},  // ORB and feature sets; YOLO masks; synthetic data;
                                                            // metrics; the operator archive (accounts, audit, catalogue)
    {"map"},                                     // map points, keyframes, the map, tracked objects
    {"matching", "optimization", "place"},       // descriptor search; pose optimization and local BA; place recognition
    {"dynamics", "mapping"},                     // motion check and moving belief; local mapping, replicas
    {"tracking", "dense"},                       // the tracker; the dense static map
    {"system"},                                  // SLAM system, configuration, the per-frame pipeline
    {"ros", "rviz"},                             // ROS nodes, messages, the rviz panel
    {"tools"},                                   // command-line programs
};

/// Below this layer no file includes a ROS header: the core builds and runs without ROS.
const std::string kFirstRosModule = "ros";
const std::regex kRosHeader(
    R"(^\s*#\s*include\s*<(ros|rosbag|sensor_msgs|std_msgs|geometry_msgs|nav_msgs|visualization_msgs|diagnostic_msgs|tf2|tf2_ros|tf2_eigen|nodelet|pluginlib|cv_bridge|image_transport|message_filters|pcl_conversions|pcl_ros|rviz|geoyolo_slam)/)");
const std::regex kProjectInclude(R"re(^\s*#\s*include\s*"geoyolo_slam/([A-Za-z0-9_]+)/([^"]+)")re");

struct Violation {
  std::string file;
  int line = 0;
  std::string what;
};

std::map<std::string, int> layerOf() {
  std::map<std::string, int> rank;
  for (size_t i = 0; i < kLayers.size(); ++i) {
    for (const std::string& m : kLayers[i]) rank[m] = static_cast<int>(i);
  }
  return rank;
}

struct SourceFile {
  fs::path path;
  std::string module;
  std::string header_key;  ///< "module/name.h" for a header under include/, "" otherwise
};

/// Every .h / .cpp / .inc under root/src/<module>/ and root/include/geoyolo_slam/<module>/.
std::vector<SourceFile> sourceFiles(const fs::path& root) {
  std::vector<SourceFile> files;
  for (const fs::path& base : {root / "src", root / "include" / "geoyolo_slam"}) {
    if (!fs::is_directory(base)) continue;
    for (const auto& e : fs::recursive_directory_iterator(base)) {
      const std::string ext = e.path().extension().string();
      if (!e.is_regular_file() || (ext != ".h" && ext != ".cpp" && ext != ".inc")) continue;
      const fs::path rel = fs::relative(e.path(), base);
      if (rel.begin() == rel.end() || std::next(rel.begin()) == rel.end()) continue;  // not in a module folder
      SourceFile f{e.path(), rel.begin()->string(), ""};
      if (base.filename() == "geoyolo_slam") f.header_key = rel.generic_string();
      files.push_back(f);
    }
  }
  std::sort(files.begin(), files.end(), [](const SourceFile& a, const SourceFile& b) { return a.path < b.path; });
  return files;
}

/// The include lines of every source file that break the layer order, and
/// the cycles among the project's headers.
std::vector<Violation> layerViolations(const fs::path& root) {
  const std::map<std::string, int> rank = layerOf();
  const int ros_rank = rank.at(kFirstRosModule);
  std::vector<Violation> out;
  std::map<std::string, std::vector<std::string>> header_graph;  // header -> project headers it includes
  for (const SourceFile& f : sourceFiles(root)) {
    const std::string name = fs::relative(f.path, root).generic_string();
    const auto own = rank.find(f.module);
    if (own == rank.end()) {
      out.push_back({name, 0, "module '" + f.module + "' is not in the layer table of test_layers.cpp"});
      continue;
    }
    std::ifstream in(f.path);
    std::string line;
    int n = 0;
    while (std::getline(in, line)) {
      ++n;
      std::smatch m;
      if (std::regex_search(line, m, kProjectInclude)) {
        const std::string target = m[1].str();
        if (!f.header_key.empty()) header_graph[f.header_key].push_back(target + "/" + m[2].str());
        if (target == f.module) continue;
        const auto t = rank.find(target);
        if (t == rank.end()) {
          out.push_back({name, n, "includes unknown module '" + target + "'"});
        } else if (t->second >= own->second) {
          out.push_back({name, n,
                         f.module + " (layer " + std::to_string(own->second) + ") includes " + target + " (layer " +
                             std::to_string(t->second) + "): only lower layers may be included"});
        }
      } else if (own->second < ros_rank && std::regex_search(line, kRosHeader)) {
        out.push_back({name, n, f.module + " is below the ROS layer and includes a ROS header: " + line});
      }
    }
  }
  // Header cycles (also inside one module: two headers that include each other).
  std::map<std::string, int> state;  // 0 new, 1 on the stack, 2 done
  std::vector<std::string> stack;
  std::function<void(const std::string&)> visit = [&](const std::string& h) {
    state[h] = 1;
    stack.push_back(h);
    for (const std::string& next : header_graph[h]) {
      if (state[next] == 1) {
        std::string cycle;
        for (auto it = std::find(stack.begin(), stack.end(), next); it != stack.end(); ++it) cycle += *it + " -> ";
        out.push_back({"include/geoyolo_slam/" + h, 0, "include cycle: " + cycle + next});
      } else if (state[next] == 0) {
        visit(next);
      }
    }
    stack.pop_back();
    state[h] = 2;
  };
  for (const auto& [h, edges] : header_graph) {
    (void)edges;
    if (state[h] == 0) visit(h);
  }
  return out;
}

std::string describe(const std::vector<Violation>& v) {
  std::string s;
  for (const Violation& x : v) s += "  " + x.file + ":" + std::to_string(x.line) + ": " + x.what + "\n";
  return s;
}

/// A scratch source tree for the checker's own tests.
class ScratchTree {
 public:
  ScratchTree() : root_(fs::temp_directory_path() / ("geoyolo_layers_" + std::to_string(::getpid()))) {
    fs::remove_all(root_);
  }
  ~ScratchTree() { fs::remove_all(root_); }
  void write(const std::string& rel, const std::string& text) const {
    fs::create_directories((root_ / rel).parent_path());
    std::ofstream(root_ / rel) << text;
  }
  const fs::path& root() const { return root_; }

 private:
  fs::path root_;
};

TEST(Layers, EveryIncludeOfTheSourcesFollowsTheLayerOrder) {
  const fs::path root = GEOYOLO_SOURCE_DIR;
  ASSERT_TRUE(fs::is_directory(root / "src")) << root;
  const std::vector<SourceFile> files = sourceFiles(root);
  EXPECT_GT(files.size(), 100u) << "the sources were not found under " << root;
  const std::vector<Violation> v = layerViolations(root);
  EXPECT_TRUE(v.empty()) << v.size() << " include(s) break the layer order:\n" << describe(v);
}

TEST(Layers, TheCheckFindsAnIncludeUpwardsAcrossALayerAndACycle) {
  ScratchTree t;
  t.write("include/geoyolo_slam/map/map_point.h", "#pragma once\n#include \"geoyolo_slam/features/feature_set.h\"\n");
  t.write("include/geoyolo_slam/features/feature_set.h", "#pragma once\n#include <vector>\n");
  t.write("src/map/map_point.cpp", "#include \"geoyolo_slam/map/map_point.h\"\n");
  EXPECT_TRUE(layerViolations(t.root()).empty()) << describe(layerViolations(t.root()));

  // The moving-probability rule called from inside MapPoint (the knot this test was written for).
  t.write("src/map/map_point.cpp",
          "#include \"geoyolo_slam/map/map_point.h\"\n#include \"geoyolo_slam/dynamics/motion_check.h\"\n");
  std::vector<Violation> v = layerViolations(t.root());
  ASSERT_EQ(v.size(), 1u) << describe(v);
  EXPECT_EQ(v[0].file, "src/map/map_point.cpp");
  EXPECT_EQ(v[0].line, 2);
  EXPECT_NE(v[0].what.find("map (layer 4) includes dynamics (layer 6)"), std::string::npos) << v[0].what;

  // A peer in the same layer, a ROS header in the core, an unknown module.
  t.write("src/map/map_point.cpp", "#include \"geoyolo_slam/map/map_point.h\"\n");
  t.write("src/features/orb.cpp", "#include \"geoyolo_slam/detection/segmentation.h\"\n#include <ros/ros.h>\n");
  t.write("src/gui/window.cpp", "#include <vector>\n");
  v = layerViolations(t.root());
  ASSERT_EQ(v.size(), 3u) << describe(v);
  EXPECT_NE(v[0].what.find("features (layer 3) includes detection (layer 3)"), std::string::npos) << describe(v);
  EXPECT_NE(v[1].what.find("ROS header"), std::string::npos) << describe(v);
  EXPECT_NE(v[2].what.find("'gui' is not in the layer table"), std::string::npos) << describe(v);

  // Two headers of one module that include each other.
  t.write("src/features/orb.cpp", "\n");
  fs::remove_all(t.root() / "src" / "gui");
  t.write("include/geoyolo_slam/mapping/map_sync.h", "#include \"geoyolo_slam/mapping/local_mapper.h\"\n");
  t.write("include/geoyolo_slam/mapping/local_mapper.h", "#include \"geoyolo_slam/mapping/map_sync.h\"\n");
  v = layerViolations(t.root());
  ASSERT_EQ(v.size(), 1u) << describe(v);
  EXPECT_NE(v[0].what.find("include cycle"), std::string::npos) << describe(v);
}

TEST(Layers, EveryModuleIsInExactlyOneLayer) {
  std::set<std::string> seen;
  for (const auto& layer : kLayers) {
    for (const std::string& m : layer) EXPECT_TRUE(seen.insert(m).second) << m << " is in two layers";
  }
  const fs::path root = GEOYOLO_SOURCE_DIR;
  for (const fs::path& base : {root / "src", root / "include" / "geoyolo_slam"}) {
    for (const auto& e : fs::directory_iterator(base)) {
      if (e.is_directory()) EXPECT_EQ(seen.count(e.path().filename().string()), 1u) << e.path();
    }
  }
}

// The runner reads bags through rosbag's storage library and the sensor_msgs
// conversions (geoyolo_bag), not through the ROS node libraries: it builds
// and runs where no ROS master or node library is wanted.
TEST(Layers, TheRunnerLinksNeitherRoscppNorTheProjectsRosLibrary) {
  const std::string bin = std::string(GEOYOLO_BIN_DIR) + "/geoyolo_run";
  ASSERT_TRUE(fs::exists(bin)) << bin;
  FILE* p = ::popen(("ldd '" + bin + "' 2>&1").c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string libs;
  std::array<char, 512> buf{};
  while (std::fgets(buf.data(), buf.size(), p)) libs += buf.data();
  ASSERT_EQ(::pclose(p), 0) << libs;
  EXPECT_NE(libs.find("libgeoyolo_bag.so"), std::string::npos) << libs;
  EXPECT_NE(libs.find("librosbag_storage.so"), std::string::npos) << libs;
  EXPECT_EQ(libs.find("libroscpp.so"), std::string::npos) << libs;
  EXPECT_EQ(libs.find("libgeoyolo_ros.so"), std::string::npos) << libs;
}

}  // namespace
