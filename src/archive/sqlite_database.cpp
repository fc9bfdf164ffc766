// SPDX-License-Identifier: GPL-3.0-or-later
// The embedded back-end: one SQLite file beside the archive's folders.
#include <sqlite3.h>

#include <string>

#include "geoyolo_slam/archive/database.h"

namespace geoyolo::archive {

namespace {

class SqliteDatabase final : public Database {
 public:
  explicit SqliteDatabase(const std::string& path) : path_(path) {
    const int rc = sqlite3_open_v2(path.c_str(), &db_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
                                   nullptr);
    if (rc != SQLITE_OK) {
      const std::string why = db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
      sqlite3_close(db_);
      throw Error("archive: cannot open SQLite database " + path + ": " + why);
    }
    // Another process holding the write lock makes this one wait, not fail.
    sqlite3_busy_timeout(db_, 30000);
    dialect_.name = "sqlite";
    dialect_.auto_id = "INTEGER PRIMARY KEY AUTOINCREMENT";
    dialect_.key_text = "TEXT";
    dialect_.append_only_triggers = {
        "CREATE TRIGGER IF NOT EXISTS audit_log_no_update BEFORE UPDATE ON audit_log "
        "BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END",
        "CREATE TRIGGER IF NOT EXISTS audit_log_no_delete BEFORE DELETE ON audit_log "
        "BEGIN SELECT RAISE(ABORT, 'the audit log is append-only'); END"};
    try {
      // WAL: readers never block the writer, and two writers queue on the lock.
      query("PRAGMA journal_mode=WAL", {});
      execute("PRAGMA foreign_keys=ON", {});
      execute("PRAGMA synchronous=NORMAL", {});
    } catch (...) {
      sqlite3_close(db_);
      throw;
    }
  }
  ~SqliteDatabase() override { sqlite3_close(db_); }

  int64_t execute(const std::string& sql, const std::vector<Value>& params) override {
    run(sql, params, nullptr);
    return sqlite3_changes(db_);
  }
  int64_t insert(const std::string& sql, const std::vector<Value>& params) override {
    run(sql, params, nullptr);
    return sqlite3_last_insert_rowid(db_);
  }
  std::vector<Row> query(const std::string& sql, const std::vector<Value>& params) override {
    std::vector<Row> rows;
    run(sql, params, &rows);
    return rows;
  }
  void begin() override { execute("BEGIN IMMEDIATE", {}); }
  void commit() override { execute("COMMIT", {}); }
  void rollback() override { execute("ROLLBACK", {}); }
  const Dialect& dialect() const override { return dialect_; }
  std::string describe() const override { return "sqlite:" + path_; }

 private:
  [[noreturn]] void fail(const std::string& sql) const {
    throw Error("archive: " + describe() + ": " + sqlite3_errmsg(db_) + " (in: " + sql.substr(0, 80) + ")");
  }

  void run(const std::string& sql, const std::vector<Value>& params, std::vector<Row>* rows) {
    sqlite3_stmt* st = nullptr;
    if (sqlite3_prepare_v2(db_, sql.c_str(), static_cast<int>(sql.size()), &st, nullptr) != SQLITE_OK) fail(sql);
    struct Finalize {
      sqlite3_stmt* s;
      ~Finalize() { sqlite3_finalize(s); }
    } finalize{st};
    if (static_cast<int>(params.size()) != sqlite3_bind_parameter_count(st)) {
      throw Error("archive: " + std::to_string(params.size()) + " values for " +
                  std::to_string(sqlite3_bind_parameter_count(st)) + " placeholders (in: " + sql.substr(0, 80) + ")");
    }
    for (size_t i = 0; i < params.size(); ++i) {
      const int k = static_cast<int>(i) + 1;
      const Value& v = params[i];
      int rc = SQLITE_OK;
      if (const auto* n = std::get_if<int64_t>(&v)) {
        rc = sqlite3_bind_int64(st, k, *n);
      } else if (const auto* d = std::get_if<double>(&v)) {
        rc = sqlite3_bind_double(st, k, *d);
      } else if (const auto* s = std::get_if<std::string>(&v)) {
        rc = sqlite3_bind_text64(st, k, s->data(), s->size(), SQLITE_TRANSIENT, SQLITE_UTF8);
      } else {
        rc = sqlite3_bind_null(st, k);
      }
      if (rc != SQLITE_OK) fail(sql);
    }
    for (;;) {
      const int rc = sqlite3_step(st);
      if (rc == SQLITE_DONE) break;
      if (rc != SQLITE_ROW) fail(sql);
      if (!rows) continue;
      const int n = sqlite3_column_count(st);
      std::vector<Value> values;
      values.reserve(n);
      for (int c = 0; c < n; ++c) {
        switch (sqlite3_column_type(st, c)) {
          case SQLITE_INTEGER:
            values.emplace_back(static_cast<int64_t>(sqlite3_column_int64(st, c)));
            break;
          case SQLITE_FLOAT:
            values.emplace_back(sqlite3_column_double(st, c));
            break;
          case SQLITE_NULL:
            values.emplace_back(nullptr);
            break;
          default: {
            const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(st, c));
            values.emplace_back(std::string(p ? p : "", static_cast<size_t>(sqlite3_column_bytes(st, c))));
          }
        }
      }
      rows->emplace_back(std::move(values));
    }
  }

  std::string path_;
  sqlite3* db_ = nullptr;
  Dialect dialect_;
};

}  // namespace

std::unique_ptr<Database> openSqlite(const std::string& path) { return std::make_unique<SqliteDatabase>(path); }

}  // namespace geoyolo::archive
