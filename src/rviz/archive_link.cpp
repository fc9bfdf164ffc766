// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/rviz/archive_link.h"

#include <filesystem>

namespace geoyolo::rviz_panel {

namespace fs = std::filesystem;

void ArchiveLink::setFolder(const std::string& folder) {
  if (folder == folder_ && (folder.empty() || archive_)) return;
  session_.reset();
  archive_.reset();
  run_id_ = map_id_ = 0;
  folder_.clear();
  if (folder.empty()) return;
  archive_ = std::make_unique<archive::Archive>(archive::loadArchiveConfig(folder));
  folder_ = folder;
}

std::string ArchiveLink::who() const {
  if (!archive_) return "no archive";
  if (!session_) return "not logged in";
  return session_->account + " (" + archive::roleName(session_->role) + ")";
}

void ArchiveLink::login(const std::string& name, const std::string& password) {
  if (!archive_) throw Error("no archive folder is set");
  logout();
  session_ = archive_->accounts().login(name, password);
}

void ArchiveLink::registerAccount(const std::string& name, const std::string& password) {
  if (!archive_) throw Error("no archive folder is set");
  logout();
  session_ = archive_->accounts().registerAccount(name, password);
}

void ArchiveLink::logout() {
  if (archive_ && session_) {
    try {
      archive_->accounts().logout(session_->token);
    } catch (const archive::AccessDenied&) {  // expired already: the session is gone either way
    }
  }
  session_.reset();
}

std::string ArchiveLink::refusal(archive::Permission p, const std::string& object) {
  if (!archive_) return "";
  if (!session_) return "log in to the archive first (" + folder_ + ")";
  try {
    *session_ = archive_->accounts().authenticate(session_->token);  // expired or disabled since the login?
  } catch (const archive::AccessDenied& e) {
    session_.reset();
    return e.what();
  }
  try {
    archive_->accounts().require(*session_, p, object);
    return "";
  } catch (const archive::AccessDenied& e) {
    return e.what();
  }
}

void ArchiveLink::runStarted(const RunRequest& r, const std::string& config_used, const std::string& output_dir) {
  if (!archive_ || !session_) return;
  run_session_ = *session_;  // the run ends under the account that started it, whoever is logged in then
  run_id_ = archive_->catalogue().startRun(
      *session_, {r.dataset, config_used, r.model, r.lockstep ? "lockstep" : "live", output_dir, ""});
}

void ArchiveLink::runEnded(const std::string& status) {
  if (!archive_ || run_id_ == 0) return;
  archive_->catalogue().finishRun(run_session_, run_id_, status, std::nullopt);
  run_id_ = 0;
}

std::vector<int64_t> ArchiveLink::mapSaved(const std::string& dir) {
  std::vector<int64_t> ids;
  if (!archive_ || !session_) return ids;
  for (const char* name : {"static_cloud.ply", "static_cloud.pcd"}) {
    const fs::path p = fs::path(dir) / name;
    if (fs::is_regular_file(p)) ids.push_back(archive_->catalogue().registerMap(*session_, p.string(), run_id_, "save", ""));
  }
  return ids;
}

void ArchiveLink::mapOpened(const std::string& dir) {
  map_path_ = dir;
  map_id_ = archive_ && session_ ? archive_->catalogue().openMap(*session_, dir) : 0;
}

void ArchiveLink::measured(double distance_m, const std::string& points) {
  if (!archive_ || !session_) return;
  archive_->catalogue().recordMeasurement(*session_, map_id_, "distance", distance_m, points,
                                          map_id_ ? "" : (map_path_.empty() ? "live map" : map_path_));
}

const archive::Session& ArchiveLink::current() {
  if (!archive_ || !session_) throw archive::AccessDenied("log in to the archive first");
  try {
    *session_ = archive_->accounts().authenticate(session_->token);
  } catch (const archive::AccessDenied&) {
    session_.reset();
    throw;
  }
  return *session_;
}

std::vector<archive::RunRecord> ArchiveLink::runs(bool include_trashed) {
  const archive::Session& s = current();
  return archive_->catalogue().listRuns(s, include_trashed);
}

void ArchiveLink::deleteRun(int64_t id) {
  const archive::Session& s = current();
  archive_->catalogue().deleteRun(s, id);
}

int ArchiveLink::emptyTrash() {
  const archive::Session& s = current();
  return archive_->catalogue().emptyTrash(s);
}

std::vector<archive::AuditEntry> ArchiveLink::audit(const archive::AuditFilter& filter) {
  const archive::Session& s = current();
  return archive_->auditFor(s, filter);
}

std::vector<archive::AccountInfo> ArchiveLink::accounts() {
  const archive::Session& s = current();
  return archive_->accounts().list(s);
}

void ArchiveLink::createAccount(const std::string& name, const std::string& password, archive::Role role) {
  const archive::Session& s = current();
  archive_->accounts().createAccount(s, name, password, role);
}

void ArchiveLink::setDisabled(const std::string& name, bool disabled) {
  const archive::Session& s = current();
  archive_->accounts().setDisabled(s, name, disabled);
}

void ArchiveLink::resetPassword(const std::string& name, const std::string& password) {
  const archive::Session& s = current();
  archive_->accounts().resetPassword(s, name, password);
}

void ArchiveLink::setRole(const std::string& name, archive::Role role) {
  const archive::Session& s = current();
  archive_->accounts().setRole(s, name, role);
}

}  // namespace geoyolo::rviz_panel
