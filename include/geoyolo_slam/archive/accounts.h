// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "geoyolo_slam/archive/audit_log.h"
#include "geoyolo_slam/archive/database.h"

namespace geoyolo::archive {

/// Viewers open maps and runs and measure; operators also start runs and
/// save, import, export and convert maps; administrators also delete and
/// manage accounts (docs/archive.md).
enum class Role { Viewer = 0, Operator = 1, Administrator = 2 };
std::string roleName(Role role);
/// "viewer" | "operator" | "administrator" (or "admin"); throws otherwise.
Role parseRole(const std::string& name);

enum class Permission {
  OpenMap, Measure, ViewRuns,                          // viewer
  StartRun, SaveMap, ImportMap, ExportMap, ConvertMap,  // operator
  DeleteRun, DeleteMap, EmptyTrash, ManageAccounts, ViewAudit  // administrator
};
Role requiredRole(Permission p);
std::string permissionName(Permission p);

/// Refused: wrong password, disabled or locked account, expired session, a
/// role that does not allow the action, a name or password out of bounds.
/// The message says which, for the panel and the command line; the attempt
/// is in the audit log.
class AccessDenied : public Error {
 public:
  explicit AccessDenied(const std::string& what) : Error(what) {}
};

struct AccountPolicy {
  bool open_registration = true;      ///< anyone may register (as a viewer); the first account is the administrator
  int failures_before_lock = 5;       ///< wrong passwords in a row before the account locks
  int64_t first_lock_ms = 30'000;     ///< the first lock; each further failure doubles it
  int64_t max_lock_ms = 3'600'000;
  int64_t session_ms = 8 * 3'600'000; ///< a session token's lifetime
  size_t max_name_chars = 64;
  size_t min_password_chars = 8;
  size_t max_password_chars = 1024;
  /// Argon2id cost (libsodium crypto_pwhash_str, one lane). The default is
  /// OWASP's recommended minimum, 2 passes over 19 MiB: about 40 ms a login
  /// here (libsodium's INTERACTIVE, 2 passes over 64 MiB, takes 122 ms).
  /// Tests use libsodium's minimum to stay fast.
  unsigned long long hash_ops = 2;
  size_t hash_memory_bytes = size_t{19} << 20;
};

/// A logged-in account. The token is shown once (login's answer); the
/// database keeps only its BLAKE2b hash.
struct Session {
  int64_t account_id = 0;
  std::string account;
  Role role = Role::Viewer;
  std::string token;
  int64_t expires_ms = 0;
};

struct AccountInfo {
  int64_t id = 0;
  std::string name;
  Role role = Role::Viewer;
  bool disabled = false;
  int failed_logins = 0;
  int64_t locked_until_ms = 0;
  int64_t created_ms = 0;
};

/// Accounts and sessions of the archive. Passwords are hashed with Argon2id
/// and never stored, logged or returned in clear.
class Accounts {
 public:
  Accounts(Database& db, AuditLog& audit, AccountPolicy policy, Clock clock);

  /// A new account: the first becomes administrator, later ones viewers
  /// (only with open_registration). Logs it in.
  Session registerAccount(const std::string& name, const std::string& password);
  Session login(const std::string& name, const std::string& password);
  void logout(const std::string& token);
  /// The session of `token`; throws AccessDenied when unknown, ended,
  /// expired, or its account is disabled.
  Session authenticate(const std::string& token);
  /// Throws AccessDenied (and records the refusal) unless `s` may do `p`.
  void require(const Session& s, Permission p, const std::string& object);
  void changePassword(const Session& s, const std::string& old_password, const std::string& new_password);

  // Administrator only (ManageAccounts).
  void createAccount(const Session& admin, const std::string& name, const std::string& password, Role role);
  void setDisabled(const Session& admin, const std::string& name, bool disabled);
  /// A new password; also unlocks the account and ends its sessions.
  void resetPassword(const Session& admin, const std::string& name, const std::string& password);
  void setRole(const Session& admin, const std::string& name, Role role);
  std::vector<AccountInfo> list(const Session& admin);

  size_t accountCount() const;

 private:
  void checkName(const std::string& name, const std::string& action);
  void checkPassword(const std::string& password, const std::string& account, const std::string& action);
  std::string hash(const std::string& password) const;
  int64_t insertAccount(const std::string& name, const std::string& password, Role role);
  Session openSession(int64_t account_id, const std::string& name, Role role);
  AccountInfo find(const std::string& name) const;  ///< id 0 when absent
  void endSessions(int64_t account_id);
  [[noreturn]] void refuse(const std::string& action, const std::string& account, const std::string& object,
                           const std::string& message);

  Database& db_;
  AuditLog& audit_;
  AccountPolicy policy_;
  Clock clock_;
  std::string dummy_hash_;  ///< verified against for unknown names, so that they take as long as known ones
};

}  // namespace geoyolo::archive
