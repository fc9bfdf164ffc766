// SPDX-License-Identifier: GPL-3.0-or-later
// The shared-server back-end: MariaDB / MySQL through the C client library,
// every statement prepared and its values bound (no text is ever spliced
// into SQL).
#include <mysql.h>

#include <cstring>
#include <string>
#include <vector>

#include "geoyolo_slam/archive/database.h"

namespace geoyolo::archive {

namespace {

class MariaDatabase final : public Database {
 public:
  explicit MariaDatabase(const ServerAddress& a) : address_(a) {
    db_ = mysql_init(nullptr);
    if (!db_) throw Error("archive: mysql_init failed (out of memory)");
    const unsigned int timeout_s = 10;
    mysql_options(db_, MYSQL_OPT_CONNECT_TIMEOUT, &timeout_s);
    mysql_options(db_, MYSQL_SET_CHARSET_NAME, "utf8mb4");
    const char* socket = a.unix_socket.empty() ? nullptr : a.unix_socket.c_str();
    if (!mysql_real_connect(db_, a.host.c_str(), a.user.c_str(), a.password.c_str(), a.database.c_str(),
                            static_cast<unsigned int>(a.port), socket, 0)) {
      const std::string why = mysql_error(db_);
      mysql_close(db_);
      throw Error("archive: cannot connect to " + describe() + ": " + why);
    }
    dialect_.name = "mariadb";
    dialect_.auto_id = "BIGINT PRIMARY KEY AUTO_INCREMENT";
    dialect_.key_text = "VARCHAR(255)";
    dialect_.table_options = " ENGINE=InnoDB DEFAULT CHARSET=utf8mb4";
    dialect_.for_update = " FOR UPDATE";  // SQLite's BEGIN IMMEDIATE locks the whole file instead
    dialect_.append_only_triggers = {
        "CREATE TRIGGER IF NOT EXISTS audit_log_no_update BEFORE UPDATE ON audit_log FOR EACH ROW "
        "SIGNAL SQLSTATE '45000' SET MESSAGE_TEXT = 'the audit log is append-only'",
        "CREATE TRIGGER IF NOT EXISTS audit_log_no_delete BEFORE DELETE ON audit_log FOR EACH ROW "
        "SIGNAL SQLSTATE '45000' SET MESSAGE_TEXT = 'the audit log is append-only'"};
  }
  ~MariaDatabase() override { mysql_close(db_); }

  int64_t execute(const std::string& sql, const std::vector<Value>& params) override {
    if (params.empty()) {  // DDL with nothing to bind: not every server version prepares CREATE TRIGGER
      if (mysql_real_query(db_, sql.data(), sql.size()) != 0) {
        throw Error("archive: " + describe() + ": " + mysql_error(db_) + " (in: " + sql.substr(0, 80) + ")");
      }
      return static_cast<int64_t>(mysql_affected_rows(db_));
    }
    Statement st(*this, sql, params);
    return static_cast<int64_t>(mysql_stmt_affected_rows(st.get()));
  }
  int64_t insert(const std::string& sql, const std::vector<Value>& params) override {
    Statement st(*this, sql, params);
    return static_cast<int64_t>(mysql_stmt_insert_id(st.get()));
  }
  std::vector<Row> query(const std::string& sql, const std::vector<Value>& params) override {
    Statement st(*this, sql, params);
    return st.rows();
  }
  void begin() override { plain("START TRANSACTION"); }
  void commit() override { plain("COMMIT"); }
  void rollback() override { plain("ROLLBACK"); }
  const Dialect& dialect() const override { return dialect_; }
  std::string describe() const override {
    const std::string where = address_.unix_socket.empty() ? address_.host + ":" + std::to_string(address_.port)
                                                           : address_.unix_socket;
    return "mariadb:" + address_.user + "@" + where + "/" + address_.database;
  }

 private:
  void plain(const char* sql) {
    if (mysql_query(db_, sql) != 0) throw Error("archive: " + describe() + ": " + mysql_error(db_) + " (in: " + sql + ")");
  }

  /// One prepared statement: binds the values, runs it, reads its rows.
  class Statement {
   public:
    Statement(MariaDatabase& owner, const std::string& sql, const std::vector<Value>& params)
        : owner_(owner), sql_(sql) {
      st_ = mysql_stmt_init(owner.db_);
      if (!st_) throw Error("archive: mysql_stmt_init failed (out of memory)");
      try {
        run(params);
      } catch (...) {
        mysql_stmt_close(st_);
        throw;
      }
    }
    ~Statement() { mysql_stmt_close(st_); }
    Statement(const Statement&) = delete;
    Statement& operator=(const Statement&) = delete;
    MYSQL_STMT* get() const { return st_; }

    void run(const std::vector<Value>& params) {
      const std::string& sql = sql_;
      if (mysql_stmt_prepare(st_, sql.c_str(), sql.size()) != 0) fail();
      if (mysql_stmt_param_count(st_) != params.size()) {
        const std::string n = std::to_string(mysql_stmt_param_count(st_));
        throw Error("archive: " + std::to_string(params.size()) + " values for " + n +
                    " placeholders (in: " + sql.substr(0, 80) + ")");
      }
      std::vector<MYSQL_BIND> bind(params.size());
      std::memset(bind.data(), 0, bind.size() * sizeof(MYSQL_BIND));
      std::vector<unsigned long> lengths(params.size());
      for (size_t i = 0; i < params.size(); ++i) {
        MYSQL_BIND& b = bind[i];
        const Value& v = params[i];
        if (const auto* n = std::get_if<int64_t>(&v)) {
          b.buffer_type = MYSQL_TYPE_LONGLONG;
          b.buffer = const_cast<int64_t*>(n);
        } else if (const auto* d = std::get_if<double>(&v)) {
          b.buffer_type = MYSQL_TYPE_DOUBLE;
          b.buffer = const_cast<double*>(d);
        } else if (const auto* s = std::get_if<std::string>(&v)) {
          b.buffer_type = MYSQL_TYPE_STRING;
          b.buffer = const_cast<char*>(s->data());
          lengths[i] = s->size();
          b.buffer_length = s->size();
          b.length = &lengths[i];
        } else {
          b.buffer_type = MYSQL_TYPE_NULL;
        }
      }
      if (!bind.empty() && mysql_stmt_bind_param(st_, bind.data())) fail();
      if (mysql_stmt_execute(st_) != 0) fail();
    }

    std::vector<Row> rows() {
      std::vector<Row> out;
      MYSQL_RES* meta = mysql_stmt_result_metadata(st_);
      if (!meta) return out;
      struct FreeResult {
        MYSQL_RES* r;
        ~FreeResult() { mysql_free_result(r); }
      } free_meta{meta};
      const unsigned n = mysql_num_fields(meta);
      MYSQL_FIELD* fields = mysql_fetch_fields(meta);
      // Integers and reals land in their own slots; text first in a small
      // buffer, fetched again whole when longer (MYSQL_DATA_TRUNCATED).
      std::vector<MYSQL_BIND> bind(n);
      std::memset(bind.data(), 0, n * sizeof(MYSQL_BIND));
      std::vector<long long> ints(n);
      std::vector<double> reals(n);
      std::vector<std::vector<char>> texts(n, std::vector<char>(256));
      std::vector<unsigned long> lengths(n);
      std::vector<my_bool> nulls(n), errors(n);
      std::vector<int> kind(n);  // 0 integer, 1 real, 2 text
      for (unsigned c = 0; c < n; ++c) {
        MYSQL_BIND& b = bind[c];
        switch (fields[c].type) {
          case MYSQL_TYPE_TINY:
          case MYSQL_TYPE_SHORT:
          case MYSQL_TYPE_INT24:
          case MYSQL_TYPE_LONG:
          case MYSQL_TYPE_LONGLONG:
            kind[c] = 0;
            b.buffer_type = MYSQL_TYPE_LONGLONG;
            b.buffer = &ints[c];
            break;
          case MYSQL_TYPE_FLOAT:
          case MYSQL_TYPE_DOUBLE:
          case MYSQL_TYPE_DECIMAL:
          case MYSQL_TYPE_NEWDECIMAL:
            kind[c] = 1;
            b.buffer_type = MYSQL_TYPE_DOUBLE;
            b.buffer = &reals[c];
            break;
          default:
            kind[c] = 2;
            b.buffer_type = MYSQL_TYPE_STRING;
            b.buffer = texts[c].data();
            b.buffer_length = texts[c].size();
        }
        b.length = &lengths[c];
        b.is_null = &nulls[c];
        b.error = &errors[c];
      }
      if (mysql_stmt_bind_result(st_, bind.data())) fail();
      if (mysql_stmt_store_result(st_)) fail();
      for (;;) {
        const int rc = mysql_stmt_fetch(st_);
        if (rc == MYSQL_NO_DATA) break;
        if (rc == 1) fail();
        std::vector<Value> values;
        values.reserve(n);
        for (unsigned c = 0; c < n; ++c) {
          if (nulls[c]) {
            values.emplace_back(nullptr);
          } else if (kind[c] == 0) {
            values.emplace_back(static_cast<int64_t>(ints[c]));
          } else if (kind[c] == 1) {
            values.emplace_back(reals[c]);
          } else if (lengths[c] <= texts[c].size()) {
            values.emplace_back(std::string(texts[c].data(), lengths[c]));
          } else {
            std::string whole(lengths[c], '\0');
            MYSQL_BIND b;
            std::memset(&b, 0, sizeof b);
            b.buffer_type = MYSQL_TYPE_STRING;
            b.buffer = whole.data();
            b.buffer_length = whole.size();
            if (mysql_stmt_fetch_column(st_, &b, c, 0)) fail();
            values.emplace_back(std::move(whole));
          }
        }
        out.emplace_back(std::move(values));
      }
      return out;
    }

   private:
    [[noreturn]] void fail() {
      const std::string why = mysql_stmt_error(st_);
      throw Error("archive: " + owner_.describe() + ": " + why + " (in: " + sql_.substr(0, 80) + ")");
    }
    MariaDatabase& owner_;
    std::string sql_;
    MYSQL_STMT* st_ = nullptr;
  };

  ServerAddress address_;
  MYSQL* db_ = nullptr;
  Dialect dialect_;
};

}  // namespace

std::unique_ptr<Database> openMariaDb(const ServerAddress& address) {
  return std::make_unique<MariaDatabase>(address);
}

}  // namespace geoyolo::archive
