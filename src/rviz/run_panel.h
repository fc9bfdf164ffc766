// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#ifndef Q_MOC_RUN
#include <geometry_msgs/PointStamped.h>
#include <geoyolo_slam/RunState.h>
#include <ros/ros.h>
#include <rviz/panel.h>
#include <std_msgs/String.h>
#endif

#include <QProcess>
#include <memory>

#include "geoyolo_slam/rviz/archive_link.h"

class QCheckBox;
class QComboBox;
class QDoubleSpinBox;
class QLabel;
class QLineEdit;
class QProgressBar;
class QPushButton;

namespace geoyolo::rviz_panel {

/// rviz panel "GeoYOLO run" (docs/architecture.md 9, run control): choose a dataset
/// folder or bag, a camera config and optionally the YOLO model, start a run
/// (roslaunch slam.launch as a child process, rviz stays open when it ends),
/// see its progress (geoyolo/run_state, geoyolo/tracking_state), stop it
/// (SIGINT: the nodes write their outputs), and see where the outputs went.
/// It also shows the last pick of the measure node and resets the
/// measurement. With an archive folder (the Archive field, or
/// $GEOYOLO_ARCHIVE) every action asks for a login and a role that allows
/// it, and runs, saved maps and measurements are catalogued under the
/// account (docs/archive.md). All callbacks run in rviz's GUI thread (rviz spins the global
/// callback queue there), so no locks.
class RunPanel : public rviz::Panel {
  Q_OBJECT

 public:
  explicit RunPanel(QWidget* parent = nullptr);
  ~RunPanel() override;
  void load(const rviz::Config& config) override;
  void save(rviz::Config config) const override;

  // For the test: the widgets' state.
  int progressValue() const;
  int progressMaximum() const;
  QString statusText() const;
  QString trackingText() const;
  QString pickText() const;
  QString saveText() const;
  bool running() const { return process_ && process_->state() != QProcess::NotRunning; }
  bool showingRun() const { return viewer_ && viewer_->state() != QProcess::NotRunning; }
  QString archiveText() const;
  ArchiveLink& archiveLink() { return archive_; }

 public Q_SLOTS:
  void setDataset(const QString& path);
  void setModel(const QString& path);
  void setLockstep(bool lockstep);
  void setOutputDir(const QString& dir);
  /// Starts the run; a bad request is shown in the status line instead.
  void start();
  /// Stops the running launch with SIGINT (outputs are written).
  void stop();
  /// Asks the dense mapping node to write the map now (mid-run).
  void saveMap();
  /// Shows a finished run's folder (map_viewer_node as a child process:
  /// static cloud, OctoMap, trajectory), for picking and measuring on it.
  void openRun(const QString& dir);
  /// The archive folder ("" : none); the status line says why one cannot be opened.
  void setArchive(const QString& dir);
  /// Logs in without the dialog (tests); "" or the refusal.
  QString loginArchive(const QString& name, const QString& password);
  void showLogin();
  void showRuns();
  void showAudit();
  void showAccounts();

 private Q_SLOTS:
  void browseDataset();
  void browseRun();
  void resetMeasurement();
  void onProcessFinished(int exit_code, QProcess::ExitStatus status);

 private:
  void onRunState(const geoyolo_slam::RunStateConstPtr& msg);
  void onTracking(const std_msgs::StringConstPtr& msg);
  void onPicked(const geometry_msgs::PointStampedConstPtr& msg);
  void setStatus(const QString& text, const char* colour);
  /// True when the archive allows `p`; otherwise the refusal is shown.
  bool allowed(archive::Permission p, const std::string& object);
  void updateArchiveWidgets();

  ros::NodeHandle nh_;
  ros::Subscriber run_state_sub_, tracking_sub_, picked_sub_;
  QLineEdit *dataset_ = nullptr, *model_ = nullptr, *output_ = nullptr, *archive_dir_ = nullptr;
  QComboBox* config_ = nullptr;
  QCheckBox* lockstep_ = nullptr;
  QDoubleSpinBox* rate_ = nullptr;
  QPushButton *start_ = nullptr, *stop_ = nullptr;
  QProgressBar* progress_ = nullptr;
  QLabel *status_ = nullptr, *tracking_ = nullptr, *pick_ = nullptr, *save_ = nullptr, *who_ = nullptr;
  QPushButton *login_ = nullptr, *runs_ = nullptr, *audit_ = nullptr, *accounts_ = nullptr;
  ArchiveLink archive_;
  std::unique_ptr<QProcess> process_, viewer_;
  void stopViewer();
  QString output_dir_;
  bool completed_ = false;
  bool external_run_ = false;  ///< run states arrive from a launch this panel did not start
  ros::WallTime last_run_state_;
  int picks_ = 0;
  double last_pick_[3] = {0, 0, 0};
};

}  // namespace geoyolo::rviz_panel
