// SPDX-License-Identifier: GPL-3.0-or-later
// rostest of the rviz run panel (docs/architecture.md 9, run control), offscreen: it
// follows a run's progress and the measure node's picks, refuses bad
// requests with a message, and starts, follows and ends a real run.
#include <geometry_msgs/PointStamped.h>
#include <geoyolo_slam/RunState.h>
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <sensor_msgs/PointCloud2.h>
#include <std_msgs/String.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <QApplication>
#include <QPixmap>
#include <algorithm>
#include <filesystem>
#include <functional>

#include "archive_dialogs.h"
#include "geoyolo_slam/archive/archive.h"
#include "geoyolo_slam/synth/sequence.h"
#include "run_panel.h"
#include "ros_test_support.h"
#include "test_support.h"

using namespace geoyolo;
using rviz_panel::RunPanel;

namespace {

/// Spins ROS and Qt (rviz does both in its GUI thread) until `done` or timeout.
void pump(const std::function<bool()>& done, double seconds) {
  test::waitFor(
      [&] {
        QApplication::processEvents();
        return done();
      },
      seconds);
}

geoyolo_slam::RunState state(uint8_t s, uint32_t done, uint32_t total) {
  geoyolo_slam::RunState m;
  m.state = s, m.frames_done = done, m.frames_total = total;
  return m;
}

}  // namespace

TEST(RunPanel, FollowsARunAndTheMeasureNode) {
  ros::NodeHandle nh;
  RunPanel panel;
  auto run_pub = nh.advertise<geoyolo_slam::RunState>("geoyolo/run_state", 10);
  auto tracking_pub = nh.advertise<std_msgs::String>("geoyolo/tracking_state", 10);
  auto picked_pub = nh.advertise<geometry_msgs::PointStamped>("geoyolo/measurement/picked", 10);
  pump([&] { return run_pub.getNumSubscribers() && tracking_pub.getNumSubscribers() &&
                    picked_pub.getNumSubscribers(); }, 10.0);
  run_pub.publish(state(geoyolo_slam::RunState::STARTED, 0, 300));
  run_pub.publish(state(geoyolo_slam::RunState::PROGRESS, 120, 300));
  std_msgs::String ok;
  ok.data = "ok";
  tracking_pub.publish(ok);
  pump([&] { return panel.progressValue() == 120 && panel.trackingText() == "tracking: ok"; }, 5.0);
  EXPECT_EQ(panel.progressMaximum(), 300);
  EXPECT_EQ(panel.progressValue(), 120);
  EXPECT_EQ(panel.statusText().toStdString(), "running: 120 / 300 frames");
  EXPECT_EQ(panel.trackingText().toStdString(), "tracking: ok");

  // Another launch's run is playing: the panel does not start a second one.
  panel.start();
  EXPECT_FALSE(panel.running());
  EXPECT_NE(panel.statusText().indexOf("another launch"), -1) << panel.statusText().toStdString();

  geometry_msgs::PointStamped p;
  p.header.frame_id = "map";
  p.point.x = 0.02, p.point.y = 0.0, p.point.z = 1.0;
  picked_pub.publish(p);
  p.point.x = 0.62, p.point.y = 0.4;
  picked_pub.publish(p);
  pump([&] { return panel.pickText().startsWith("P2"); }, 5.0);
  EXPECT_EQ(panel.pickText().toStdString(), "P2 = (0.620, 0.400, 1.000) m, 0.721 m from P1");

  panel.saveMap();
  EXPECT_EQ(panel.saveText().toStdString(), "no dense mapping node (geoyolo/dense_mapping/save) is running");

  run_pub.publish(state(geoyolo_slam::RunState::COMPLETED, 300, 300));
  pump([&] { return panel.statusText().startsWith("completed"); }, 5.0);
  EXPECT_EQ(panel.statusText().toStdString(), "completed: 300 / 300 frames");
}

TEST(RunPanel, RefusesABadRequestWithAMessage) {
  RunPanel panel;
  {
    // Another launch's player, still waiting for subscribers (no run state yet).
    const std::string bin = std::string(GEOYOLO_BIN_DIR) + "/measure_node";
    const pid_t player = fork();
    if (player == 0) {
      execl(bin.c_str(), bin.c_str(), "__name:=geoyolo_player", static_cast<char*>(nullptr));
      _exit(127);
    }
    pump([] {
      ros::V_string nodes;
      return ros::master::getNodes(nodes) && std::count(nodes.begin(), nodes.end(), "/geoyolo_player") > 0;
    }, 10.0);
    const std::string dir = test::makeTempDir("panel_busy");
    panel.setDataset(QString::fromStdString(dir));
    panel.start();
    EXPECT_FALSE(panel.running());
    EXPECT_NE(panel.statusText().indexOf("already active"), -1) << panel.statusText().toStdString();
    kill(player, SIGINT);
    waitpid(player, nullptr, 0);
    panel.setDataset("");
  }
  panel.start();
  EXPECT_FALSE(panel.running());
  EXPECT_NE(panel.statusText().indexOf("cannot start: choose a dataset"), -1) << panel.statusText().toStdString();
  panel.setDataset("/no/such/folder");
  panel.start();
  EXPECT_FALSE(panel.running());
  EXPECT_NE(panel.statusText().indexOf("no such dataset"), -1) << panel.statusText().toStdString();
}

TEST(RunPanel, StartsARunFollowsItAndListsItsOutputs) {
  const std::string dir = test::makeTempDir("panel_run");
  synth::SequenceOptions o;
  o.scenario = "walking_xyz";
  // The save asked for at frame 20 must be answered while the run goes on,
  // though the dense node runs at nice 10 and may be keyframes behind (its
  // save service has a thread of its own).
  o.frames = 90;
  o.out_dir = dir + "/seq";
  synth::generateSequence(o);
  RunPanel panel;
  panel.setDataset(QString::fromStdString(o.out_dir));
  panel.setLockstep(true);
  panel.setOutputDir(QString::fromStdString(dir + "/out"));
  panel.start();
  ASSERT_TRUE(panel.running()) << panel.statusText().toStdString();
  int most = 0;
  bool saved = false;
  pump(
      [&] {
        most = std::max(most, panel.progressValue());
        if (!saved && most >= 20 && ros::service::exists("geoyolo/dense_mapping/save", false)) {
          panel.saveMap();  // mid-run
          saved = true;
          EXPECT_NE(panel.saveText().indexOf("saved to " + QString::fromStdString(dir + "/out")), -1)
              << panel.saveText().toStdString();
          EXPECT_TRUE(std::filesystem::is_regular_file(dir + "/out/static_cloud.ply"));
        }
        return !panel.running();
      },
      180.0);
  EXPECT_TRUE(saved) << "the dense mapping node's save service never appeared";
  ASSERT_FALSE(panel.running()) << "the run did not end in 180 s";
  EXPECT_EQ(most, o.frames) << "the progress bar followed the player";
  EXPECT_TRUE(panel.statusText().startsWith("completed. Outputs in " + QString::fromStdString(dir + "/out")))
      << panel.statusText().toStdString();
  EXPECT_NE(panel.statusText().indexOf("trajectory.txt"), -1) << panel.statusText().toStdString();
  EXPECT_NE(panel.statusText().indexOf("static_cloud.ply"), -1) << panel.statusText().toStdString();
  EXPECT_TRUE(std::filesystem::is_regular_file(dir + "/out/trajectory.txt"));

  // The finished run shown again: its cloud comes back on geoyolo/static_cloud.
  ros::NodeHandle nh;
  size_t points = 0;
  auto cloud_sub = nh.subscribe<sensor_msgs::PointCloud2>(
      "geoyolo/static_cloud", 1, [&](const sensor_msgs::PointCloud2ConstPtr& c) { points = c->width * c->height; });
  panel.openRun(QString::fromStdString(dir + "/nothing"));
  EXPECT_FALSE(panel.showingRun());
  EXPECT_NE(panel.statusText().indexOf("no static_cloud.ply"), -1) << panel.statusText().toStdString();
  panel.openRun(QString::fromStdString(dir + "/out"));
  EXPECT_TRUE(panel.showingRun()) << panel.statusText().toStdString();
  pump([&] { return points > 0; }, 20.0);
  EXPECT_GT(points, 1000u) << "the map viewer published the run's cloud";
  EXPECT_TRUE(panel.statusText().startsWith("showing ")) << panel.statusText().toStdString();
}

/// The dialogs drawn to PNG for docs/images when GEOYOLO_SCREENSHOT_DIR is set.
void screenshot(QWidget& w, const char* name) {
  const QByteArray dir = qgetenv("GEOYOLO_SCREENSHOT_DIR");
  if (dir.isEmpty()) return;
  w.show();
  QApplication::processEvents();
  EXPECT_TRUE(w.grab().save(QString(dir) + "/" + name)) << name;
}

TEST(RunPanel, AnArchiveAsksForALoginAndRefusesWhatTheRoleDoesNotAllow) {
  const std::string dir = test::makeTempDir("panel_archive");
  {
    archive::Archive a(archive::loadArchiveConfig(dir + "/archive"));
    const archive::Session admin = a.accounts().registerAccount("ada", "ada's password");
    a.accounts().createAccount(admin, "otto", "otto's password", archive::Role::Operator);
    a.accounts().createAccount(admin, "vera", "vera's password", archive::Role::Viewer);
    const archive::Session otto = a.accounts().login("otto", "otto's password");
    std::filesystem::create_directories(dir + "/run1");
    test::writeText(dir + "/run1/trajectory.txt", "abc");
    const int64_t id = a.catalogue().startRun(otto, {"rgbd_bonn_crowd_300", "bonn.yaml", "yolov8n-seg-320.onnx", "live",
                                                     dir + "/run1", ""});
    a.catalogue().finishRun(otto, id, "completed", 0.0152);
  }
  synth::SequenceOptions o;
  o.scenario = "walking_xyz";
  o.frames = 5;
  o.out_dir = dir + "/seq";
  synth::generateSequence(o);
  RunPanel panel;
  panel.setArchive(QString::fromStdString(dir + "/archive"));
  EXPECT_EQ(panel.archiveText().toStdString(), "not logged in");
  panel.setDataset(QString::fromStdString(o.out_dir));
  panel.start();
  EXPECT_FALSE(panel.running());
  EXPECT_NE(panel.statusText().indexOf("refused: log in to the archive first"), -1) << panel.statusText().toStdString();

  EXPECT_EQ(panel.loginArchive("vera", "vera's password").toStdString(), "");
  EXPECT_EQ(panel.archiveText().toStdString(), "vera (viewer)");
  panel.start();
  EXPECT_FALSE(panel.running());
  EXPECT_NE(panel.statusText().indexOf("only operators and administrators may start a run"), -1)
      << panel.statusText().toStdString();
  panel.saveMap();
  EXPECT_NE(panel.saveText().indexOf("may save a map"), -1) << panel.saveText().toStdString();

  // The login dialog: a refusal stays in it; the right password closes it.
  rviz_panel::LoginDialog login(panel.archiveLink());
  login.fill("otto", "a wrong password");
  login.logIn();
  EXPECT_NE(login.errorText().indexOf("wrong account name or password"), -1) << login.errorText().toStdString();
  screenshot(login, "archive_login.png");
  login.fill("ada", "ada's password");
  login.logIn();
  EXPECT_EQ(login.result(), QDialog::Accepted) << login.errorText().toStdString();
  EXPECT_EQ(panel.archiveLink().who(), "ada (administrator)");

  rviz_panel::RunsDialog runs(panel.archiveLink());
  EXPECT_EQ(runs.rows(), 1) << runs.errorText().toStdString();
  screenshot(runs, "archive_runs.png");
  rviz_panel::AuditDialog audit(panel.archiveLink());
  EXPECT_GT(audit.rows(), 8) << audit.errorText().toStdString();
  screenshot(audit, "archive_audit.png");
  audit.setFilter("", "vera", "permission_denied");
  EXPECT_EQ(audit.rows(), 2) << "vera's start and save";
  const std::string csv = dir + "/audit.csv";
  EXPECT_EQ(audit.exportCsv(QString::fromStdString(csv)).toStdString(), "");
  EXPECT_EQ(test::readText(csv).substr(0, 20), "id,time_utc,level,co");

  // Account management: a new operator, then disabled; a refusal stays in the dialog.
  rviz_panel::AccountsDialog accounts(panel.archiveLink());
  EXPECT_EQ(accounts.rows(), 3) << accounts.errorText().toStdString();
  accounts.fill("nina", "nina's password", "operator");
  accounts.create();
  EXPECT_EQ(accounts.rows(), 4) << accounts.errorText().toStdString();
  EXPECT_EQ(accounts.errorText().toStdString(), "");
  accounts.fill("nina", "", "operator");
  accounts.toggleDisabled();
  screenshot(accounts, "archive_accounts.png");
  accounts.fill("ada", "", "viewer");
  accounts.changeRole();
  EXPECT_NE(accounts.errorText().indexOf("cannot demote their own account"), -1) << accounts.errorText().toStdString();
  accounts.fill("x'); DROP TABLE accounts; --", "short", "viewer");
  accounts.create();
  EXPECT_NE(accounts.errorText().indexOf("8 to 1024 characters"), -1) << accounts.errorText().toStdString();
  EXPECT_EQ(accounts.rows(), 4);
  {
    rviz_panel::ArchiveLink other;
    other.setFolder(dir + "/archive");
    EXPECT_THROW(other.login("nina", "nina's password"), archive::AccessDenied) << "nina is disabled";
  }

  // A viewer has no audit view.
  ASSERT_EQ(panel.loginArchive("vera", "vera's password").toStdString(), "");
  rviz_panel::AuditDialog refused(panel.archiveLink());
  EXPECT_EQ(refused.rows(), 0);
  EXPECT_NE(refused.errorText().indexOf("only administrators may view the audit log"), -1)
      << refused.errorText().toStdString();
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "test_run_panel");
  qputenv("QT_QPA_PLATFORM", "offscreen");
  QApplication app(argc, argv);
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
