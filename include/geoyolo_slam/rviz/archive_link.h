// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "geoyolo_slam/archive/archive.h"
#include "geoyolo_slam/rviz/run_request.h"

namespace geoyolo::rviz_panel {

/// The run panel's tie to the operator archive (docs/archive.md), free of Qt
/// and ROS so that it is tested alone. Without an archive folder the panel
/// works as a single-user tool: nothing is asked, nothing catalogued. With
/// one, every action needs a login and a role that allows it; runs, saved
/// maps, opened maps and measurements are recorded under the account.
class ArchiveLink {
 public:
  ArchiveLink() = default;
  /// "" : no archive. Opens (creating) the archive; throws geoyolo::Error
  /// with a message when it cannot. Ends any login.
  void setFolder(const std::string& folder);
  const std::string& folder() const { return folder_; }
  bool enabled() const { return archive_ != nullptr; }
  bool loggedIn() const { return session_.has_value(); }
  const archive::Session* session() const { return session_ ? &*session_ : nullptr; }
  /// "ada (administrator)", "not logged in", or "no archive".
  std::string who() const;

  /// These throw archive::AccessDenied / geoyolo::Error with the message to show.
  void login(const std::string& name, const std::string& password);
  void registerAccount(const std::string& name, const std::string& password);
  void logout();

  /// "" when the action is allowed (always without an archive); otherwise
  /// the message to show, and the refusal is in the audit log.
  std::string refusal(archive::Permission p, const std::string& object);

  /// A run the panel started (after refusal(StartRun) was ""), and its end:
  /// completed | stopped | failed, with the outputs hashed then.
  void runStarted(const RunRequest& request, const std::string& config_used, const std::string& output_dir);
  void runEnded(const std::string& status);
  /// The clouds of `dir` written by a save, catalogued under the current run.
  std::vector<int64_t> mapSaved(const std::string& dir);
  /// A map shown for picking; measurements then refer to it.
  void mapOpened(const std::string& dir);
  /// A distance measured between two picks ("x y z; x y z").
  void measured(double distance_m, const std::string& points);

  std::vector<archive::RunRecord> runs(bool include_trashed);
  void deleteRun(int64_t id);
  /// Administrators: removes what the trash holds; the number of items.
  int emptyTrash();
  /// Administrators: the accounts, and what may be done to them.
  std::vector<archive::AccountInfo> accounts();
  void createAccount(const std::string& name, const std::string& password, archive::Role role);
  void setDisabled(const std::string& name, bool disabled);
  void resetPassword(const std::string& name, const std::string& password);
  void setRole(const std::string& name, archive::Role role);
  std::vector<archive::AuditEntry> audit(const archive::AuditFilter& filter);

 private:
  /// The current session, checked again (throws AccessDenied when there is none or it ended).
  const archive::Session& current();

  std::string folder_;
  std::unique_ptr<archive::Archive> archive_;
  std::optional<archive::Session> session_;
  archive::Session run_session_;
  int64_t run_id_ = 0;
  int64_t map_id_ = 0;
  std::string map_path_;
};

}  // namespace geoyolo::rviz_panel
