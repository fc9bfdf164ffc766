// SPDX-License-Identifier: GPL-3.0-or-later
#include "run_panel.h"

#include <ros/package.h>
#include <std_srvs/Trigger.h>

#include <QCheckBox>
#include <QComboBox>
#include <QDir>
#include <QDoubleSpinBox>
#include <QFileDialog>
#include <QFormLayout>
#include <QHBoxLayout>
#include <QLabel>
#include <QLineEdit>
#include <QProgressBar>
#include <QPushButton>
#include <QVBoxLayout>
#include <algorithm>
#include <csignal>
#include <cmath>
#include <cstdio>
#include <pluginlib/class_list_macros.hpp>

#include "archive_dialogs.h"
#include "geoyolo_slam/rviz/run_request.h"

namespace geoyolo::rviz_panel {

namespace {

QString configDir() { return QString::fromStdString(ros::package::getPath("geoyolo_slam") + "/config"); }

}  // namespace

RunPanel::RunPanel(QWidget* parent) : rviz::Panel(parent) {
  auto* form = new QFormLayout;
  dataset_ = new QLineEdit;
  dataset_->setPlaceholderText("TUM/Bonn folder or .bag");
  auto* browse = new QPushButton("...");
  browse->setToolTip("choose a dataset folder (Cancel: choose a .bag file)");
  auto* row = new QHBoxLayout;
  row->addWidget(dataset_);
  row->addWidget(browse);
  form->addRow("Dataset", row);
  config_ = new QComboBox;
  config_->addItem("auto (from the dataset's name)", QString());
  for (const QString& f : QDir(configDir()).entryList({"*.yaml"}, QDir::Files, QDir::Name))
    if (f != "classes.yaml") config_->addItem(f, configDir() + "/" + f);
  form->addRow("Config", config_);
  model_ = new QLineEdit;
  model_->setPlaceholderText("YOLOv8-seg .onnx (empty: no dynamic-object masks)");
  model_->setText(QString::fromLocal8Bit(qgetenv("GEOYOLO_MODEL")));
  form->addRow("Model", model_);
  output_ = new QLineEdit;
  output_->setPlaceholderText("~/.ros/geoyolo/<dataset>");
  form->addRow("Output", output_);
  lockstep_ = new QCheckBox("every frame (lockstep, deterministic)");
  rate_ = new QDoubleSpinBox;
  rate_->setRange(0.05, 10.0);
  rate_->setSingleStep(0.1);
  rate_->setValue(1.0);
  rate_->setSuffix(" x");
  auto* mode = new QHBoxLayout;
  mode->addWidget(lockstep_);
  mode->addWidget(new QLabel("rate"));
  mode->addWidget(rate_);
  form->addRow("Mode", mode);
  archive_dir_ = new QLineEdit;
  archive_dir_->setPlaceholderText("none: single user, nothing catalogued ($GEOYOLO_ARCHIVE)");
  archive_dir_->setToolTip("an operator archive folder (docs/archive.md): logins, roles, run catalogue, audit log");
  login_ = new QPushButton("Log in...");
  auto* archive_row = new QHBoxLayout;
  archive_row->addWidget(archive_dir_);
  archive_row->addWidget(login_);
  form->addRow("Archive", archive_row);
  who_ = new QLabel;
  runs_ = new QPushButton("Runs...");
  audit_ = new QPushButton("Audit log...");
  accounts_ = new QPushButton("Accounts...");
  auto* who_row = new QHBoxLayout;
  who_row->addWidget(who_, 1);
  who_row->addWidget(runs_);
  who_row->addWidget(audit_);
  who_row->addWidget(accounts_);
  form->addRow("Account", who_row);

  start_ = new QPushButton("Start");
  stop_ = new QPushButton("Stop");
  stop_->setEnabled(false);
  auto* buttons = new QHBoxLayout;
  buttons->addWidget(start_);
  buttons->addWidget(stop_);
  progress_ = new QProgressBar;
  progress_->setRange(0, 1);
  progress_->setValue(0);
  progress_->setFormat("no run");
  status_ = new QLabel("idle");
  status_->setWordWrap(true);
  tracking_ = new QLabel("tracking: -");
  pick_ = new QLabel("pick: click the cloud with Publish Point");
  pick_->setWordWrap(true);
  auto* reset = new QPushButton("Reset measurement");
  auto* open = new QPushButton("Open a finished run...");
  open->setToolTip("show a run's output folder (static cloud, OctoMap, trajectory) to pick and measure on it");
  auto* save = new QPushButton("Save map now");
  save->setToolTip("the dense mapping node writes static_cloud.ply / .pcd and static_map.bt to its output folder");
  save_ = new QLabel;
  save_->setWordWrap(true);

  auto* layout = new QVBoxLayout;
  layout->addLayout(form);
  layout->addLayout(buttons);
  layout->addWidget(progress_);
  layout->addWidget(status_);
  layout->addWidget(tracking_);
  layout->addWidget(pick_);
  layout->addWidget(open);
  auto* tools = new QHBoxLayout;
  tools->addWidget(reset);
  tools->addWidget(save);
  layout->addLayout(tools);
  layout->addWidget(save_);
  layout->addStretch();
  setLayout(layout);

  connect(browse, &QPushButton::clicked, this, &RunPanel::browseDataset);
  connect(start_, &QPushButton::clicked, this, &RunPanel::start);
  connect(stop_, &QPushButton::clicked, this, &RunPanel::stop);
  connect(reset, &QPushButton::clicked, this, &RunPanel::resetMeasurement);
  connect(save, &QPushButton::clicked, this, &RunPanel::saveMap);
  connect(open, &QPushButton::clicked, this, &RunPanel::browseRun);
  connect(lockstep_, &QCheckBox::toggled, rate_, &QWidget::setDisabled);
  for (QLineEdit* e : {dataset_, model_, output_, archive_dir_})
    connect(e, &QLineEdit::textChanged, this, [this] { Q_EMIT configChanged(); });
  connect(archive_dir_, &QLineEdit::editingFinished, this, [this] { setArchive(archive_dir_->text().trimmed()); });
  connect(login_, &QPushButton::clicked, this, [this] {
    if (archive_.loggedIn()) {
      archive_.logout();
      updateArchiveWidgets();
    } else {
      showLogin();
    }
  });
  connect(runs_, &QPushButton::clicked, this, &RunPanel::showRuns);
  connect(audit_, &QPushButton::clicked, this, &RunPanel::showAudit);
  connect(accounts_, &QPushButton::clicked, this, &RunPanel::showAccounts);
  setArchive(QString::fromLocal8Bit(qgetenv("GEOYOLO_ARCHIVE")));

  run_state_sub_ = nh_.subscribe("geoyolo/run_state", 10, &RunPanel::onRunState, this);
  tracking_sub_ = nh_.subscribe("geoyolo/tracking_state", 10, &RunPanel::onTracking, this);
  picked_sub_ = nh_.subscribe("geoyolo/measurement/picked", 10, &RunPanel::onPicked, this);
}

RunPanel::~RunPanel() {
  stopViewer();
  if (running()) {
    ::kill(static_cast<pid_t>(process_->processId()), SIGINT);
    if (!process_->waitForFinished(20000)) process_->kill();
  }
}

void RunPanel::setDataset(const QString& path) { dataset_->setText(path); }
void RunPanel::setModel(const QString& path) { model_->setText(path); }
void RunPanel::setLockstep(bool lockstep) { lockstep_->setChecked(lockstep); }
void RunPanel::setOutputDir(const QString& dir) { output_->setText(dir); }
int RunPanel::progressValue() const { return progress_->value(); }
int RunPanel::progressMaximum() const { return progress_->maximum(); }
QString RunPanel::statusText() const { return status_->text(); }
QString RunPanel::trackingText() const { return tracking_->text(); }
QString RunPanel::pickText() const { return pick_->text(); }
QString RunPanel::saveText() const { return save_->text(); }
QString RunPanel::archiveText() const { return who_->text(); }

void RunPanel::setArchive(const QString& dir) {
  if (archive_dir_->text().trimmed() != dir) archive_dir_->setText(dir);
  try {
    archive_.setFolder(dir.toStdString());
  } catch (const std::exception& e) {
    setStatus(QString("cannot open the archive: ") + e.what(), "#d04040");
  }
  updateArchiveWidgets();
}

void RunPanel::updateArchiveWidgets() {
  who_->setText(QString::fromStdString(archive_.who()));
  login_->setEnabled(archive_.enabled());
  login_->setText(archive_.loggedIn() ? "Log out" : "Log in...");
  const archive::Session* s = archive_.session();
  runs_->setEnabled(s != nullptr);
  audit_->setEnabled(s && s->role == archive::Role::Administrator);
  accounts_->setEnabled(s && s->role == archive::Role::Administrator);
}

QString RunPanel::loginArchive(const QString& name, const QString& password) {
  try {
    archive_.login(name.toStdString(), password.toStdString());
    updateArchiveWidgets();
    return "";
  } catch (const std::exception& e) {
    updateArchiveWidgets();
    return e.what();
  }
}

void RunPanel::showLogin() {
  if (!archive_.enabled()) {
    setStatus("no archive: set the Archive folder first", "#e0a030");
    return;
  }
  LoginDialog dialog(archive_, this);
  dialog.exec();
  updateArchiveWidgets();
}

void RunPanel::showRuns() {
  RunsDialog dialog(archive_, this);
  dialog.exec();
}

void RunPanel::showAudit() {
  AuditDialog dialog(archive_, this);
  dialog.exec();
}

void RunPanel::showAccounts() {
  AccountsDialog dialog(archive_, this);
  dialog.exec();
  updateArchiveWidgets();
}

bool RunPanel::allowed(archive::Permission p, const std::string& object) {
  const std::string why = archive_.refusal(p, object);
  updateArchiveWidgets();
  if (why.empty()) return true;
  setStatus("refused: " + QString::fromStdString(why), "#d04040");
  return false;
}

void RunPanel::setStatus(const QString& text, const char* colour) {
  status_->setText(text);
  status_->setStyleSheet(QString("color: %1").arg(colour));
}

void RunPanel::browseDataset() {
  QString path = QFileDialog::getExistingDirectory(this, "TUM/Bonn dataset folder", dataset_->text());
  if (path.isEmpty())
    path = QFileDialog::getOpenFileName(this, "TUM-layout rosbag", dataset_->text(), "rosbag (*.bag)");
  if (!path.isEmpty()) dataset_->setText(path);
}

void RunPanel::browseRun() {
  const QString dir = QFileDialog::getExistingDirectory(this, "a run's output folder", output_dir_);
  if (!dir.isEmpty()) openRun(dir);
}

void RunPanel::stopViewer() {
  if (!showingRun()) return;
  ::kill(static_cast<pid_t>(viewer_->processId()), SIGINT);
  if (!viewer_->waitForFinished(5000)) viewer_->kill();
}

void RunPanel::openRun(const QString& dir) {
  if (running()) {
    setStatus("stop the run first: it publishes the map that is shown", "#e0a030");
    return;
  }
  const QDir d(dir);
  if (!d.exists() || (!d.exists("static_cloud.ply") && !d.exists("static_cloud.pcd"))) {
    setStatus("cannot open " + dir + ": no static_cloud.ply or static_cloud.pcd in it", "#d04040");
    return;
  }
  if (!allowed(archive::Permission::OpenMap, d.absolutePath().toStdString())) return;
  try {
    archive_.mapOpened(d.absolutePath().toStdString());
  } catch (const std::exception& e) {
    setStatus(QString("archive: ") + e.what(), "#d04040");
    return;
  }
  stopViewer();
  viewer_ = std::make_unique<QProcess>();
  viewer_->setProcessChannelMode(QProcess::ForwardedChannels);
  viewer_->start("rosrun",
                 {"geoyolo_slam", "map_viewer_node", "__name:=geoyolo_map_viewer", "_dir:=" + d.absolutePath()});
  if (!viewer_->waitForStarted(5000)) {
    setStatus("cannot start map_viewer_node: " + viewer_->errorString(), "#d04040");
    viewer_.reset();
    return;
  }
  connect(viewer_.get(), qOverload<int, QProcess::ExitStatus>(&QProcess::finished), this,
          [this, dir](int code, QProcess::ExitStatus) {
            if (code != 0)
              setStatus(QString("map viewer for %1 ended with exit code %2 (see the terminal)").arg(dir).arg(code),
                        "#d04040");
          });
  setStatus("showing " + d.absolutePath() + " (static cloud, OctoMap, trajectory)", "#40c040");
}

void RunPanel::start() {
  if (running()) return;
  if (external_run_ && (ros::WallTime::now() - last_run_state_).toSec() < 5.0) {
    setStatus("a run from another launch is playing: wait for it to end", "#e0a030");
    return;
  }
  // A launch that is still waiting for its subscribers sends no run state yet;
  // its player node is there already (slam.launch names it).
  ros::V_string nodes;
  if (ros::master::getNodes(nodes) && std::find(nodes.begin(), nodes.end(), "/geoyolo_player") != nodes.end()) {
    setStatus("a run is already active (node /geoyolo_player): stop it first, or run rosnode cleanup if it died",
              "#e0a030");
    return;
  }
  RunRequest r;
  r.dataset = dataset_->text().trimmed().toStdString();
  r.config = config_->currentData().toString().toStdString();
  r.model = model_->text().trimmed().toStdString();
  r.output_dir = output_->text().trimmed().toStdString();
  r.lockstep = lockstep_->isChecked();
  r.rate = rate_->value();
  std::vector<std::string> args;
  try {
    args = roslaunchArguments(r, configDir().toStdString(), QDir::homePath().toStdString());
  } catch (const std::exception& e) {
    setStatus(QString("cannot start: ") + e.what(), "#d04040");
    return;
  }
  if (!allowed(archive::Permission::StartRun, r.dataset)) return;
  stopViewer();  // the run publishes its own map
  QStringList qargs;
  for (const auto& a : args) qargs << QString::fromStdString(a);
  output_dir_ = QString::fromStdString(outputDirOf(r, QDir::homePath().toStdString()));
  process_ = std::make_unique<QProcess>();
  process_->setProcessChannelMode(QProcess::ForwardedChannels);  // the nodes' log goes to rviz's terminal
  connect(process_.get(), qOverload<int, QProcess::ExitStatus>(&QProcess::finished), this,
          &RunPanel::onProcessFinished);
  completed_ = false;
  progress_->setRange(0, 1);
  progress_->setValue(0);
  process_->start("roslaunch", qargs);
  if (!process_->waitForStarted(5000)) {
    setStatus("cannot start roslaunch: " + process_->errorString(), "#d04040");
    process_.reset();
    return;
  }
  start_->setEnabled(false);
  stop_->setEnabled(true);
  setStatus("starting: roslaunch " + qargs.join(' '), "#c0c0c0");
  try {
    archive_.runStarted(r, r.config.empty() ? guessConfig(r.dataset, configDir().toStdString()) : r.config,
                        output_dir_.toStdString());
  } catch (const std::exception& e) {
    setStatus(QString("the run started, but the archive did not record it: ") + e.what(), "#e0a030");
  }
}

void RunPanel::stop() {
  if (!running()) return;
  ::kill(static_cast<pid_t>(process_->processId()), SIGINT);  // roslaunch stops its nodes; they write outputs
  setStatus("stopping: the nodes write their outputs to " + output_dir_, "#e0a030");
}

void RunPanel::onProcessFinished(int exit_code, QProcess::ExitStatus status) {
  start_->setEnabled(true);
  stop_->setEnabled(false);
  const QStringList files = QDir(output_dir_).entryList(QDir::Files, QDir::Name);
  const QString where = output_dir_ + (files.isEmpty() ? QString(" (nothing written)") : ": " + files.join(", "));
  try {
    archive_.runEnded(completed_                                              ? "completed"
                      : status == QProcess::NormalExit && exit_code == 0 ? "stopped"
                                                                         : "failed");
  } catch (const std::exception& e) {
    setStatus(QString("archive: ") + e.what(), "#d04040");
  }
  if (completed_)
    setStatus("completed. Outputs in " + where, "#40c040");
  else if (status == QProcess::NormalExit && exit_code == 0)
    setStatus("stopped. Outputs in " + where, "#e0a030");
  else
    setStatus(QString("the run ended with exit code %1 (see the terminal). Outputs in ").arg(exit_code) + where,
              "#d04040");
}

void RunPanel::onRunState(const geoyolo_slam::RunStateConstPtr& msg) {
  progress_->setFormat("%v / %m frames");
  progress_->setRange(0, std::max<int>(1, static_cast<int>(msg->frames_total)));
  progress_->setValue(static_cast<int>(msg->frames_done));
  const std::string line =
      describeRunState(msg->state, msg->frames_done, msg->frames_total, msg->message, msg->output_paths);
  const char* colour = msg->state == geoyolo_slam::RunState::FAILED      ? "#d04040"
                       : msg->state == geoyolo_slam::RunState::COMPLETED ? "#40c040"
                                                                         : "#c0c0c0";
  completed_ |= msg->state == geoyolo_slam::RunState::COMPLETED;
  last_run_state_ = ros::WallTime::now();
  external_run_ = !running() && (msg->state == geoyolo_slam::RunState::STARTED ||
                                 msg->state == geoyolo_slam::RunState::PROGRESS);
  setStatus(QString::fromStdString(line), colour);
}

void RunPanel::onTracking(const std_msgs::StringConstPtr& msg) {
  tracking_->setText(QString::fromStdString("tracking: " + msg->data));
}

void RunPanel::onPicked(const geometry_msgs::PointStampedConstPtr& msg) {
  const double p[3] = {msg->point.x, msg->point.y, msg->point.z};
  QString text = QString("P%1 = (%2, %3, %4) m")
                     .arg(++picks_)
                     .arg(p[0], 0, 'f', 3)
                     .arg(p[1], 0, 'f', 3)
                     .arg(p[2], 0, 'f', 3);
  if (picks_ > 1) {
    const double d = std::hypot(p[0] - last_pick_[0], p[1] - last_pick_[1], p[2] - last_pick_[2]);
    text += QString(", %1 m from P%2").arg(d, 0, 'f', 3).arg(picks_ - 1);
    if (archive_.loggedIn()) {
      char points[160];
      std::snprintf(points, sizeof points, "%.4f %.4f %.4f; %.4f %.4f %.4f", last_pick_[0], last_pick_[1],
                    last_pick_[2], p[0], p[1], p[2]);
      try {
        archive_.measured(d, points);
        text += " (recorded)";
      } catch (const std::exception& e) {
        text += QString(" (not recorded: ") + e.what() + ")";
      }
    }
  }
  std::copy(p, p + 3, last_pick_);
  pick_->setText(text);
}

void RunPanel::resetMeasurement() {
  std_srvs::Trigger t;
  if (ros::service::call("geoyolo/measurement/reset", t)) {
    picks_ = 0;
    pick_->setText(QString::fromStdString(t.response.message));
  } else {
    pick_->setText("no measure node (geoyolo/measurement/reset) is running");
  }
}

void RunPanel::saveMap() {
  const std::string why = archive_.refusal(archive::Permission::SaveMap, output_dir_.toStdString());
  if (!why.empty()) {
    save_->setText("refused: " + QString::fromStdString(why));
    updateArchiveWidgets();
    return;
  }
  std_srvs::Trigger t;
  if (!ros::service::call("geoyolo/dense_mapping/save", t)) {
    save_->setText("no dense mapping node (geoyolo/dense_mapping/save) is running");
    return;
  }
  save_->setText(QString::fromStdString((t.response.success ? "" : "not saved: ") + t.response.message));
  if (t.response.success && !output_dir_.isEmpty()) {
    try {
      archive_.mapSaved(output_dir_.toStdString());
    } catch (const std::exception& e) {
      save_->setText(save_->text() + QString(" (not catalogued: ") + e.what() + ")");
    }
  }
}

void RunPanel::load(const rviz::Config& config) {
  rviz::Panel::load(config);
  QString s;
  if (config.mapGetString("Dataset", &s)) dataset_->setText(s);
  if (config.mapGetString("Model", &s) && !s.isEmpty()) model_->setText(s);
  if (config.mapGetString("Output", &s)) output_->setText(s);
  if (config.mapGetString("Config", &s)) {
    const int i = config_->findText(s);
    if (i >= 0) config_->setCurrentIndex(i);
  }
  bool b = false;
  if (config.mapGetBool("Lockstep", &b)) lockstep_->setChecked(b);
  if (config.mapGetString("Archive", &s) && !s.isEmpty()) setArchive(s);
}

void RunPanel::save(rviz::Config config) const {
  rviz::Panel::save(config);
  config.mapSetValue("Dataset", dataset_->text());
  config.mapSetValue("Model", model_->text());
  config.mapSetValue("Output", output_->text());
  config.mapSetValue("Config", config_->currentText());
  config.mapSetValue("Lockstep", lockstep_->isChecked());
  config.mapSetValue("Archive", archive_dir_->text());
}

}  // namespace geoyolo::rviz_panel

PLUGINLIB_EXPORT_CLASS(geoyolo::rviz_panel::RunPanel, rviz::Panel)
