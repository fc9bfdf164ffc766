// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/archive/archive.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "geoyolo_slam/archive/schema.h"
#include "geoyolo_slam/common/yaml_read.h"

namespace geoyolo::archive {

namespace fs = std::filesystem;

namespace {

std::string under(const std::string& folder, const std::string& path) {
  return fs::path(path).is_absolute() ? path : (fs::path(folder) / path).lexically_normal().string();
}

std::string readPassword(const std::string& where, const std::string& file, const std::string& env) {
  if (!file.empty()) {
    std::ifstream in(file);
    if (!in) throw Error(where + ": cannot read the server password file " + file);
    std::string password;
    std::getline(in, password);
    return password;
  }
  if (!env.empty()) {
    const char* v = std::getenv(env.c_str());
    if (!v) throw Error(where + ": the server password variable " + env + " is not set");
    return v;
  }
  return "";
}

}  // namespace

ArchiveConfig loadArchiveConfig(const std::string& folder) {
  ArchiveConfig c;
  c.folder = fs::absolute(folder).lexically_normal().string();
  std::string sqlite_file = "archive.sqlite", trash_dir = "trash";
  const std::string yaml_path = (fs::path(c.folder) / "archive.yaml").string();
  if (fs::exists(yaml_path)) {
    const yaml::ConfigFile file = yaml::loadConfigFile(yaml_path);
    yaml::Section a(file, "archive");
    a.read("backend", c.backend);
    a.read("sqlite_file", sqlite_file);
    a.read("trash_dir", trash_dir);
    a.finish();
    if (c.backend != "sqlite" && c.backend != "mariadb") {
      throw Error(yaml_path + " archive: 'backend' is '" + c.backend + "': sqlite or mariadb");
    }
    yaml::Section s(file, "server");
    std::string password_file, password_env;
    s.read("host", c.server.host);
    s.read("port", c.server.port, 1, 65535);
    s.read("database", c.server.database);
    s.read("user", c.server.user);
    s.read("unix_socket", c.server.unix_socket);
    s.read("password_file", password_file);
    s.read("password_env", password_env);
    s.finish();
    if (c.backend == "mariadb") {
      c.server.password = readPassword(yaml_path + " server", password_file.empty() ? "" : under(c.folder, password_file),
                                       password_env);
    }
    yaml::Section p(file, "accounts");
    double first_lock_s = c.policy.first_lock_ms / 1000.0, max_lock_s = c.policy.max_lock_ms / 1000.0;
    double session_hours = c.policy.session_ms / 3.6e6;
    p.read("open_registration", c.policy.open_registration);
    p.read("failures_before_lock", c.policy.failures_before_lock, 1, 1000);
    p.read("first_lock_s", first_lock_s, 0.0, 86400.0);
    p.read("max_lock_s", max_lock_s, 0.0, 30 * 86400.0);
    p.read("session_hours", session_hours, 0.01, 24.0 * 365);
    int passes = static_cast<int>(c.policy.hash_ops), mib = static_cast<int>(c.policy.hash_memory_bytes >> 20);
    p.read("password_hash_passes", passes, 1, 100);
    p.read("password_hash_mib", mib, 1, 4096);
    c.policy.hash_ops = static_cast<unsigned long long>(passes);
    c.policy.hash_memory_bytes = static_cast<size_t>(mib) << 20;
    p.finish();
    c.policy.first_lock_ms = static_cast<int64_t>(first_lock_s * 1000);
    c.policy.max_lock_ms = static_cast<int64_t>(max_lock_s * 1000);
    c.policy.session_ms = static_cast<int64_t>(session_hours * 3.6e6);
  }
  c.sqlite_file = under(c.folder, sqlite_file);
  c.trash_dir = under(c.folder, trash_dir);
  return c;
}

Archive::Archive(const ArchiveConfig& config, Clock clock) : config_(config) {
  if (config_.backend == "mariadb") {
    db_ = openMariaDb(config_.server);
  } else {
    std::error_code ec;
    fs::create_directories(fs::path(config_.sqlite_file).parent_path(), ec);
    db_ = openSqlite(config_.sqlite_file);
  }
  migrate(*db_);
  audit_ = std::make_unique<AuditLog>(*db_, clock);
  accounts_ = std::make_unique<Accounts>(*db_, *audit_, config_.policy, clock);
  catalogue_ = std::make_unique<Catalogue>(*db_, *audit_, *accounts_, config_.trash_dir, clock);
}

std::vector<AuditEntry> Archive::auditFor(const Session& s, const AuditFilter& filter) {
  accounts_->require(s, Permission::ViewAudit, "audit log");
  return audit_->query(filter);
}

}  // namespace geoyolo::archive
