// SPDX-License-Identifier: GPL-3.0-or-later
// The run panel's request logic: config guessing, roslaunch arguments and
// the refusals a user sees, the status line from RunState.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <string>
#include <vector>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/rviz/archive_link.h"
#include "geoyolo_slam/rviz/run_request.h"
#include "test_support.h"

using namespace geoyolo;
using rviz_panel::RunRequest;

namespace {

bool has(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

std::string errorOf(const RunRequest& r, const std::string& config_dir) {
  try {
    rviz_panel::roslaunchArguments(r, config_dir, "/home/u");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(RunRequest, GuessesTheConfigLikeTheRunCommand) {
  const std::string dir = test::makeTempDir("guess");
  const std::string cfg = GEOYOLO_CONFIG_DIR;
  EXPECT_EQ(rviz_panel::guessConfig("/data/rgbd_bonn_crowd", cfg), cfg + "/bonn.yaml");
  EXPECT_EQ(rviz_panel::guessConfig("/data/rgbd_dataset_freiburg1_xyz", cfg), cfg + "/tum_fr1.yaml");
  EXPECT_EQ(rviz_panel::guessConfig("/data/fr2_desk.bag", cfg), cfg + "/tum_fr2.yaml");
  EXPECT_EQ(rviz_panel::guessConfig("/data/rgbd_dataset_freiburg3_walking_xyz", cfg), cfg + "/tum_fr3.yaml");
  test::writeText(dir + "/info.json", "{\"generator\": \"geoyolo_synth\"}");
  EXPECT_EQ(rviz_panel::guessConfig(dir, cfg), cfg + "/synthetic.yaml");
  // A folder whose name says nothing, of links into a Bonn recording (as
  // make_crowd_500.sh makes), is Bonn; the same folder of plain files is not.
  const std::string bonn = dir + "/rgbd_bonn_crowd_300", joined = dir + "/crowd500";
  std::filesystem::create_directories(bonn + "/rgb");
  std::filesystem::create_directories(joined + "/rgb");
  test::writeText(bonn + "/rgb/1.5.png", "x");
  test::writeText(joined + "/rgb.txt", "# color images\n# timestamp filename\n1.5 rgb/1.5.png\n");
  test::writeText(joined + "/rgb/1.5.png", "x");
  EXPECT_EQ(rviz_panel::guessConfig(joined, cfg), cfg + "/tum_fr3.yaml");
  std::filesystem::remove(joined + "/rgb/1.5.png");
  std::filesystem::create_symlink(bonn + "/rgb/1.5.png", joined + "/rgb/1.5.png");
  EXPECT_EQ(rviz_panel::guessConfig(joined, cfg), cfg + "/bonn.yaml");
}

TEST(RunRequest, BuildsRoslaunchArgumentsAndRefusesBadRequests) {
  const std::string cfg = GEOYOLO_CONFIG_DIR;
  const std::string dir = test::makeTempDir("request");
  const std::string folder = dir + "/rgbd_bonn_x";
  std::filesystem::create_directories(folder);
  test::writeText(folder + "/rgb.txt", "");
  test::writeText(folder + "/depth.txt", "");
  RunRequest r;
  r.dataset = folder;
  r.rate = 0.5;
  const std::vector<std::string> a = rviz_panel::roslaunchArguments(r, cfg, "/home/u");
  ASSERT_GE(a.size(), 2u);
  EXPECT_EQ(a[0], "geoyolo_slam");
  EXPECT_EQ(a[1], "slam.launch");
  EXPECT_TRUE(has(a, "source:=" + folder));
  EXPECT_TRUE(has(a, "config:=" + cfg + "/bonn.yaml"));
  EXPECT_TRUE(has(a, "output_dir:=/home/u/.ros/geoyolo/rgbd_bonn_x"));
  EXPECT_TRUE(has(a, "lockstep:=false"));
  EXPECT_TRUE(has(a, "rviz:=false")) << "the panel lives in the rviz that is already open";
  EXPECT_TRUE(has(a, "measure:=false"));
  EXPECT_TRUE(has(a, "rate:=0.500000"));
  EXPECT_FALSE(has(a, "detection:=true"));

  test::writeText(dir + "/m.onnx", "x");
  r.model = dir + "/m.onnx";
  r.output_dir = dir + "/out";
  r.lockstep = true;
  const std::vector<std::string> b = rviz_panel::roslaunchArguments(r, cfg, "/home/u");
  EXPECT_TRUE(has(b, "detection:=true"));
  EXPECT_TRUE(has(b, "model:=" + dir + "/m.onnx"));
  EXPECT_TRUE(has(b, "lockstep:=true"));
  EXPECT_TRUE(has(b, "output_dir:=" + dir + "/out"));
  EXPECT_FALSE(has(b, "keyframe_masks:=true")) << "lockstep waits for every frame's masks";
  EXPECT_EQ(std::count_if(b.begin(), b.end(), [](const std::string& s) { return s.rfind("rate:=", 0) == 0; }), 0);

  test::writeText(dir + "/walk.bag", "");
  RunRequest bag;
  bag.dataset = dir + "/walk.bag";
  EXPECT_EQ(rviz_panel::outputDirOf(bag, "/home/u"), "/home/u/.ros/geoyolo/walk");
  EXPECT_EQ(errorOf(bag, cfg), "");

  RunRequest bad;
  EXPECT_NE(errorOf(bad, cfg).find("choose a dataset"), std::string::npos);
  bad.dataset = dir + "/nothing";
  EXPECT_NE(errorOf(bad, cfg).find("no such dataset"), std::string::npos);
  bad.dataset = dir;  // a folder without rgb.txt / depth.txt
  EXPECT_NE(errorOf(bad, cfg).find("not a TUM/Bonn dataset folder"), std::string::npos);
  bad.dataset = dir + "/m.onnx";
  EXPECT_NE(errorOf(bad, cfg).find("neither a folder nor a .bag"), std::string::npos);
  bad.dataset = folder;
  bad.config = dir + "/no.yaml";
  EXPECT_NE(errorOf(bad, cfg).find("no such config"), std::string::npos);
  bad.config.clear();
  bad.model = dir + "/no.onnx";
  EXPECT_NE(errorOf(bad, cfg).find("no such model"), std::string::npos);
  bad.model.clear();
  bad.rate = 0;
  EXPECT_NE(errorOf(bad, cfg).find("rate must be positive"), std::string::npos);
}

TEST(RunRequest, DescribesRunStates) {
  EXPECT_EQ(rviz_panel::describeRunState(0, 0, 300, "", {}), "started: 300 frames");
  EXPECT_EQ(rviz_panel::describeRunState(1, 120, 300, "", {}), "running: 120 / 300 frames");
  EXPECT_EQ(rviz_panel::describeRunState(2, 300, 300, "", {"/o/trajectory.txt"}),
            "completed: 300 / 300 frames; outputs in /o");
  EXPECT_EQ(rviz_panel::describeRunState(3, 10, 300, "corrupt bag", {}), "failed: corrupt bag");
  // What the graph's health reports said (a local mapping node that died).
  EXPECT_EQ(rviz_panel::describeRunState(1, 120, 300, "/geoyolo_tracking: local mapping: not answering", {}),
            "running: 120 / 300 frames; /geoyolo_tracking: local mapping: not answering");
  EXPECT_EQ(rviz_panel::describeRunState(2, 300, 300, "/geoyolo_tracking: local mapping: lost 1 time", {"/o/t.txt"}),
            "completed: 300 / 300 frames; outputs in /o; /geoyolo_tracking: local mapping: lost 1 time");
  EXPECT_EQ(rviz_panel::describeRunState(9, 0, 0, "", {}), "unknown run state 9");
}

// ---------------------------------------------------------------------------
// The panel's tie to the operator archive (docs/archive.md).

TEST(ArchiveLink, WithoutAnArchiveNothingIsAskedAndWithOneEachActionNeedsALoginAndItsRole) {
  rviz_panel::ArchiveLink none;
  EXPECT_EQ(none.who(), "no archive");
  EXPECT_EQ(none.refusal(archive::Permission::DeleteRun, "run 1"), "");
  none.measured(1.0, "0 0 0; 1 0 0");  // nothing to record, no error

  const std::string dir = test::makeTempDir("archive_link");
  {
    archive::Archive a(archive::loadArchiveConfig(dir));
    const archive::Session admin = a.accounts().registerAccount("ada", "ada's password");
    a.accounts().createAccount(admin, "otto", "otto's password", archive::Role::Operator);
    a.accounts().createAccount(admin, "vera", "vera's password", archive::Role::Viewer);
  }
  rviz_panel::ArchiveLink link;
  link.setFolder(dir);
  EXPECT_EQ(link.who(), "not logged in");
  EXPECT_NE(link.refusal(archive::Permission::OpenMap, "map").find("log in to the archive first"), std::string::npos);
  EXPECT_THROW(link.login("vera", "wrong password"), archive::AccessDenied);
  link.login("vera", "vera's password");
  EXPECT_EQ(link.who(), "vera (viewer)");
  EXPECT_EQ(link.refusal(archive::Permission::OpenMap, "map"), "");
  EXPECT_NE(link.refusal(archive::Permission::StartRun, "crowd").find("only operators and administrators may start a run"),
            std::string::npos);
  EXPECT_NE(link.refusal(archive::Permission::SaveMap, "out").find("may save a map"), std::string::npos);
  EXPECT_THROW(link.audit({}), archive::AccessDenied);

  // An operator's run: started, its cloud saved, ended; the viewer measures on it.
  link.login("otto", "otto's password");
  ASSERT_EQ(link.refusal(archive::Permission::StartRun, "crowd"), "");
  const std::string out = dir + "/runs/a";
  std::filesystem::create_directories(out);
  RunRequest r;
  r.dataset = "/data/crowd";
  link.runStarted(r, "bonn.yaml", out);
  test::writeText(out + "/static_cloud.ply", "ply");
  test::writeText(out + "/trajectory.txt", "abc");
  EXPECT_EQ(link.mapSaved(out).size(), 1u);
  link.logout();  // the run still ends under otto
  link.runEnded("completed");
  link.login("vera", "vera's password");
  link.mapOpened(out);
  link.measured(0.721, "0.02 0 1; 0.62 0.4 1");
  const std::vector<archive::RunRecord> runs = link.runs(false);
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0].status, "completed");
  EXPECT_EQ(runs[0].account, "otto");
  EXPECT_EQ(runs[0].start.mode, "live");
  EXPECT_EQ(runs[0].outputs.size(), 2u);
  EXPECT_THROW(link.deleteRun(runs[0].id), archive::AccessDenied);

  link.login("ada", "ada's password");
  archive::AuditFilter f;
  f.action = "measurement";
  const std::vector<archive::AuditEntry> m = link.audit(f);
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].account, "vera");
  EXPECT_EQ(m[0].object, "map 1");  // the saved cloud, found from the run folder
  f.action = "permission_denied";
  EXPECT_EQ(link.audit(f).size(), 4u);  // start, save, audit (vera), delete (vera)
  link.deleteRun(runs[0].id);
  EXPECT_TRUE(link.runs(false).empty());
  link.setFolder("");
  EXPECT_EQ(link.who(), "no archive");
}

