// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/archive/audit_log.h"

#include <sys/syscall.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <ctime>

namespace geoyolo::archive {

Clock systemClock() {
  return [] {
    return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::system_clock::now().time_since_epoch())
        .count();
  };
}

namespace {

std::string cut(const std::string& s) {
  if (s.size() <= AuditLog::kMaxFieldChars) return s;
  return s.substr(0, AuditLog::kMaxFieldChars) + "...(" + std::to_string(s.size()) + " bytes)";
}

std::string threadName() {
  return std::to_string(::getpid()) + ":" + std::to_string(static_cast<long>(::syscall(SYS_gettid)));
}

std::string csvField(const std::string& s) {
  if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) {
    if (c == '"') q += '"';
    q += c;
  }
  return q + "\"";
}

}  // namespace

AuditLog::AuditLog(Database& db, Clock clock) : db_(db), clock_(std::move(clock)) {}

void AuditLog::record(AuditEntry e) {
  db_.insert(
      "INSERT INTO audit_log (time_ms, level, component, thread, action, account, object, detail) "
      "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
      {clock_(), cut(e.level), cut(e.component), threadName(), cut(e.action), cut(e.account), cut(e.object),
       cut(e.detail)});
}

void AuditLog::info(const std::string& component, const std::string& action, const std::string& account,
                    const std::string& object, const std::string& detail) {
  record({0, 0, "info", component, "", action, account, object, detail});
}

void AuditLog::warning(const std::string& component, const std::string& action, const std::string& account,
                       const std::string& object, const std::string& detail) {
  record({0, 0, "warning", component, "", action, account, object, detail});
}

std::vector<AuditEntry> AuditLog::query(const AuditFilter& f) const {
  std::string sql =
      "SELECT id, time_ms, level, component, thread, action, account, object, detail FROM audit_log WHERE 1=1";
  std::vector<Value> params;
  if (f.since_ms > 0) {
    sql += " AND time_ms >= ?";
    params.emplace_back(f.since_ms);
  }
  if (f.until_ms > 0) {
    sql += " AND time_ms < ?";
    params.emplace_back(f.until_ms);
  }
  for (const auto& [column, value] : {std::pair<const char*, const std::string&>{"account", f.account},
                                      {"action", f.action}, {"level", f.level}}) {
    if (value.empty()) continue;
    sql += std::string(" AND ") + column + " = ?";
    params.emplace_back(value);
  }
  sql += " ORDER BY id";
  if (f.limit > 0) sql += " LIMIT " + std::to_string(f.limit);
  std::vector<AuditEntry> out;
  for (const Row& r : db_.query(sql, params)) {
    out.push_back({r.integer(0), r.integer(1), r.text(2), r.text(3), r.text(4), r.text(5), r.text(6), r.text(7),
                   r.text(8)});
  }
  return out;
}

std::string AuditLog::toCsv(const std::vector<AuditEntry>& entries) {
  std::string csv = "id,time_utc,level,component,thread,action,account,object,detail\n";
  for (const AuditEntry& e : entries) {
    csv += std::to_string(e.id) + "," + formatUtc(e.time_ms) + "," + csvField(e.level) + "," + csvField(e.component) +
           "," + csvField(e.thread) + "," + csvField(e.action) + "," + csvField(e.account) + "," +
           csvField(e.object) + "," + csvField(e.detail) + "\n";
  }
  return csv;
}

std::string formatUtc(int64_t ms) {
  const std::time_t s = static_cast<std::time_t>(ms / 1000);
  std::tm t{};
  gmtime_r(&s, &t);
  char buf[96];
  std::snprintf(buf, sizeof buf, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", t.tm_year + 1900, t.tm_mon + 1, t.tm_mday,
                t.tm_hour, t.tm_min, t.tm_sec, static_cast<int>(ms % 1000));
  return buf;
}

int64_t parseUtc(const std::string& text) {
  if (!text.empty() && text.find_first_not_of("0123456789") == std::string::npos) return std::stoll(text);
  std::tm t{};
  int consumed = 0;
  const int n = std::sscanf(text.c_str(), "%4d-%2d-%2d%n", &t.tm_year, &t.tm_mon, &t.tm_mday, &consumed);
  if (n != 3) throw Error("not a UTC time (YYYY-MM-DD[THH:MM[:SS]]): '" + text + "'");
  if (static_cast<size_t>(consumed) < text.size()) {
    int used = 0;
    const int m = std::sscanf(text.c_str() + consumed, "T%2d:%2d%n", &t.tm_hour, &t.tm_min, &used);
    if (m != 2) throw Error("not a UTC time (YYYY-MM-DD[THH:MM[:SS]]): '" + text + "'");
    consumed += used;
    if (static_cast<size_t>(consumed) < text.size() &&
        std::sscanf(text.c_str() + consumed, ":%2d%n", &t.tm_sec, &used) == 1) {
      consumed += used;
    }
    if (static_cast<size_t>(consumed) < text.size() && text.substr(consumed) != "Z") {
      throw Error("not a UTC time (YYYY-MM-DD[THH:MM[:SS]]): '" + text + "'");
    }
  }
  t.tm_year -= 1900;
  t.tm_mon -= 1;
  return static_cast<int64_t>(timegm(&t)) * 1000;
}

}  // namespace geoyolo::archive
