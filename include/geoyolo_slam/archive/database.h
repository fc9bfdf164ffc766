// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <variant>
#include <vector>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::archive {

/// A value bound to a statement or read from a row. Every text that comes
/// from a user (names, paths, comments) travels as a bound parameter, never
/// inside the SQL text: quotes and semicolons in it are data.
using Value = std::variant<std::nullptr_t, int64_t, double, std::string>;

/// One result row; columns in the order of the SELECT.
class Row {
 public:
  explicit Row(std::vector<Value> values) : values_(std::move(values)) {}
  size_t size() const { return values_.size(); }
  bool isNull(size_t i) const { return std::holds_alternative<std::nullptr_t>(values_.at(i)); }
  /// The column as an integer (0 for NULL); throws geoyolo::Error for text.
  int64_t integer(size_t i) const;
  /// The column as a real number (0 for NULL).
  double real(size_t i) const;
  /// The column as text ("" for NULL; numbers in decimal).
  std::string text(size_t i) const;

 private:
  std::vector<Value> values_;
};

/// What differs between the SQL of the two back-ends, for the schema.
struct Dialect {
  std::string name;                  ///< "sqlite" or "mariadb"
  std::string auto_id;               ///< an auto-increment integer primary key column type
  std::string key_text;              ///< a text column that may be UNIQUE or indexed
  std::string table_options;         ///< after CREATE TABLE (...), e.g. the engine and charset
  std::vector<std::string> append_only_triggers;  ///< refuse UPDATE / DELETE of the audit log
  std::string for_update;            ///< after a SELECT inside a write transaction that must lock what it read
};

/// A connection to the archive's database: SQLite (embedded, a file) or
/// MariaDB / MySQL (a shared server). Statements use `?` placeholders in both.
/// One connection is used by one thread at a time; each process opens its own.
/// Errors throw geoyolo::Error naming the back-end and the statement.
class Database {
 public:
  virtual ~Database() = default;
  /// Runs a statement; returns the number of rows it changed.
  virtual int64_t execute(const std::string& sql, const std::vector<Value>& params = {}) = 0;
  /// Runs an INSERT; returns the new row's auto-increment id.
  virtual int64_t insert(const std::string& sql, const std::vector<Value>& params = {}) = 0;
  /// Runs a SELECT.
  virtual std::vector<Row> query(const std::string& sql, const std::vector<Value>& params = {}) = 0;
  /// A write transaction (SQLite: BEGIN IMMEDIATE, so two writers queue
  /// instead of failing on a lock upgrade).
  virtual void begin() = 0;
  virtual void commit() = 0;
  virtual void rollback() = 0;
  virtual const Dialect& dialect() const = 0;
  /// Where the data lives, for messages (a file or user@host:port/db).
  virtual std::string describe() const = 0;
};

/// Commits at commit(), rolls back when left any other way (an exception).
class Transaction {
 public:
  explicit Transaction(Database& db) : db_(db) { db_.begin(); }
  ~Transaction() {
    if (!done_) {
      try {
        db_.rollback();
      } catch (...) {  // a destructor must not throw; the connection reports the next error
      }
    }
  }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit() {
    db_.commit();
    done_ = true;
  }

 private:
  Database& db_;
  bool done_ = false;
};

/// Opens (creating if absent) an SQLite file in WAL mode with a busy timeout,
/// so that several processes can append to it at once.
std::unique_ptr<Database> openSqlite(const std::string& path);

/// Where a MariaDB / MySQL server is and who connects.
struct ServerAddress {
  std::string host = "127.0.0.1";
  int port = 3306;
  std::string database = "geoyolo_archive";
  std::string user = "geoyolo";
  std::string password;  ///< read from a file or the environment (ArchiveConfig), never a command line
  std::string unix_socket;  ///< used instead of host:port when set
};

/// Connects to a MariaDB / MySQL server (utf8mb4, transactions on InnoDB).
std::unique_ptr<Database> openMariaDb(const ServerAddress& address);

}  // namespace geoyolo::archive
