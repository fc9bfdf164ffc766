// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <memory>
#include <string>

#include "geoyolo_slam/archive/accounts.h"
#include "geoyolo_slam/archive/audit_log.h"
#include "geoyolo_slam/archive/catalogue.h"
#include "geoyolo_slam/archive/database.h"

namespace geoyolo::archive {

/// Where the archive keeps its data and how accounts behave, from
/// `<archive folder>/archive.yaml` (all keys optional):
///
///   archive:  { backend: sqlite, sqlite_file: archive.sqlite, trash_dir: trash }
///   server:   { host: 127.0.0.1, port: 3306, database: geoyolo_archive, user: geoyolo,
///               password_file: /etc/geoyolo/archive.password, password_env: GEOYOLO_ARCHIVE_DB_PASSWORD }
///   accounts: { open_registration: true, failures_before_lock: 5, first_lock_s: 30, max_lock_s: 3600,
///               session_hours: 8, password_hash_passes: 2, password_hash_mib: 19 }
///
/// The server password comes from a file or the environment, never from the
/// YAML itself or a command line.
struct ArchiveConfig {
  std::string folder;            ///< the archive folder (runs, trash, the SQLite file)
  std::string backend = "sqlite";  ///< sqlite | mariadb
  std::string sqlite_file;       ///< absolute
  std::string trash_dir;         ///< absolute
  ServerAddress server;
  AccountPolicy policy;
};

/// Reads `folder`/archive.yaml when there is one; defaults otherwise.
/// Throws geoyolo::Error naming the file and key for a bad value, an
/// unreadable password file or an unset password variable.
ArchiveConfig loadArchiveConfig(const std::string& folder);

/// The archive: one database connection, migrated on open, and the services
/// over it. One object per thread (each holds its own connection).
class Archive {
 public:
  explicit Archive(const ArchiveConfig& config, Clock clock = systemClock());
  Accounts& accounts() { return *accounts_; }
  AuditLog& audit() { return *audit_; }
  Catalogue& catalogue() { return *catalogue_; }
  Database& database() { return *db_; }
  const ArchiveConfig& config() const { return config_; }

  /// The audit log for an administrator (ViewAudit), filtered.
  std::vector<AuditEntry> auditFor(const Session& s, const AuditFilter& filter);

 private:
  ArchiveConfig config_;
  std::unique_ptr<Database> db_;
  std::unique_ptr<AuditLog> audit_;
  std::unique_ptr<Accounts> accounts_;
  std::unique_ptr<Catalogue> catalogue_;
};

}  // namespace geoyolo::archive
