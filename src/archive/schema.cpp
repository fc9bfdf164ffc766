// SPDX-License-Identifier: GPL-3.0-or-later
// Versioned schema of the operator archive (docs/archive.md).
#include "geoyolo_slam/archive/schema.h"

#include <ctime>
#include <functional>
#include <string>
#include <vector>

namespace geoyolo::archive {

namespace {

/// Version 1. Times are milliseconds since the Unix epoch (UTC) in BIGINT:
/// the same type in both back-ends, sortable, no time-zone conversions.
void createVersion1(Database& db) {
  const Dialect& d = db.dialect();
  const std::string id = "id " + d.auto_id;
  const std::string& key = d.key_text;
  auto table = [&](const std::string& name, const std::string& columns) {
    db.execute("CREATE TABLE " + name + " (" + columns + ")" + d.table_options);
  };
  table("accounts", id + ", name " + key + " NOT NULL UNIQUE, password_hash TEXT NOT NULL, role " + key +
                        " NOT NULL, disabled INTEGER NOT NULL DEFAULT 0, failed_logins INTEGER NOT NULL DEFAULT 0,"
                        " locked_until_ms BIGINT NOT NULL DEFAULT 0, created_ms BIGINT NOT NULL,"
                        " password_changed_ms BIGINT NOT NULL");
  table("sessions", id + ", token_hash " + key + " NOT NULL UNIQUE, account_id BIGINT NOT NULL,"
                         " created_ms BIGINT NOT NULL, expires_ms BIGINT NOT NULL, ended_ms BIGINT");
  table("runs", id + ", dataset TEXT NOT NULL, config TEXT NOT NULL, model TEXT NOT NULL, mode " + key +
                     " NOT NULL, started_ms BIGINT NOT NULL, ended_ms BIGINT, account_id BIGINT NOT NULL,"
                     " status " + key + " NOT NULL, ate_m DOUBLE, output_dir TEXT NOT NULL, comment TEXT NOT NULL,"
                     " trashed_ms BIGINT, trash_dir TEXT");
  table("run_outputs", id + ", run_id BIGINT NOT NULL, path TEXT NOT NULL, size_bytes BIGINT NOT NULL,"
                            " sha256 " + key + " NOT NULL");
  table("maps", id + ", run_id BIGINT, path TEXT NOT NULL, format " + key + " NOT NULL, size_bytes BIGINT NOT NULL,"
                     " sha256 " + key + " NOT NULL, created_ms BIGINT NOT NULL, account_id BIGINT NOT NULL,"
                     " comment TEXT NOT NULL, trashed_ms BIGINT, trash_dir TEXT");
  table("measurements", id + ", map_id BIGINT NOT NULL, account_id BIGINT NOT NULL, created_ms BIGINT NOT NULL,"
                             " kind " + key + " NOT NULL, value DOUBLE NOT NULL, points TEXT NOT NULL,"
                             " comment TEXT NOT NULL");
  table("audit_log", id + ", time_ms BIGINT NOT NULL, level " + key + " NOT NULL, component " + key +
                          " NOT NULL, thread " + key + " NOT NULL, action " + key + " NOT NULL, account " + key +
                          " NOT NULL, object TEXT NOT NULL, detail TEXT NOT NULL");
  db.execute("CREATE INDEX audit_log_time ON audit_log (time_ms)");
  db.execute("CREATE INDEX audit_log_account ON audit_log (account)");
  db.execute("CREATE INDEX run_outputs_run ON run_outputs (run_id)");
  for (const std::string& t : d.append_only_triggers) db.execute(t);
}

const std::vector<std::function<void(Database&)>> kMigrations = {createVersion1};

void ensureVersionTable(Database& db) {
  db.execute("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL, applied_ms BIGINT NOT NULL)" +
             db.dialect().table_options);
}

int currentVersion(Database& db) {
  const std::vector<Row> rows = db.query("SELECT MAX(version) FROM schema_version");
  return rows.empty() || rows[0].isNull(0) ? 0 : static_cast<int>(rows[0].integer(0));
}

/// MariaDB commits at every CREATE: a transaction cannot keep two processes
/// from creating the same tables, a named server lock can.
class MigrationLock {
 public:
  explicit MigrationLock(Database& db) : db_(db), server_(db.dialect().name == "mariadb") {
    if (!server_) return;
    const std::vector<Row> r = db_.query("SELECT GET_LOCK('geoyolo_archive_migration', 60)");
    if (r.empty() || r[0].integer(0) != 1) throw Error("archive: " + db_.describe() + ": another process holds the migration lock");
  }
  ~MigrationLock() {
    if (!server_) return;
    try {
      db_.query("SELECT RELEASE_LOCK('geoyolo_archive_migration')");
    } catch (...) {  // the server releases it with the connection anyway
    }
  }

 private:
  Database& db_;
  bool server_;
};

}  // namespace

int schemaVersion(Database& db) {
  ensureVersionTable(db);
  return currentVersion(db);
}

void migrate(Database& db) {
  static_assert(kSchemaVersion == 1, "one migration per schema version");
  MigrationLock lock(db);
  ensureVersionTable(db);
  for (int v = 1; v <= kSchemaVersion; ++v) {
    // The version check inside the write transaction: a second process that
    // opened the archive at the same moment waits, then sees it applied.
    Transaction tx(db);
    const int at = currentVersion(db);
    if (at > kSchemaVersion) {
      throw Error("archive: " + db.describe() + " has schema version " + std::to_string(at) + ", newer than this build's " +
                  std::to_string(kSchemaVersion) + ": update GeoYOLO-SLAM");
    }
    if (at >= v) continue;
    kMigrations.at(v - 1)(db);
    db.execute("INSERT INTO schema_version (version, applied_ms) VALUES (?, ?)",
               {int64_t{v}, static_cast<int64_t>(std::time(nullptr)) * 1000});
    tx.commit();
  }
}

}  // namespace geoyolo::archive
