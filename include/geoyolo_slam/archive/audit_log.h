// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "geoyolo_slam/archive/database.h"

namespace geoyolo::archive {

/// Milliseconds since the Unix epoch; injectable so that tests can move time.
using Clock = std::function<int64_t()>;
Clock systemClock();

/// One line of the audit log (DESIGN.md 9: time, level, function, thread,
/// action, account), plus the object acted on and a free detail.
struct AuditEntry {
  int64_t id = 0;
  int64_t time_ms = 0;
  std::string level = "info";  ///< info | warning | error
  std::string component;       ///< accounts, catalogue, maps, ...
  std::string thread;          ///< "pid:tid" of the writer
  std::string action;          ///< login, login_failed, run_start, map_delete, ...
  std::string account;         ///< who (as typed, for a failed login)
  std::string object;          ///< what: a run id, a path, an account name
  std::string detail;          ///< why refused, sizes, ...
};

struct AuditFilter {
  int64_t since_ms = 0;     ///< inclusive; 0: from the start
  int64_t until_ms = 0;     ///< exclusive; 0: to the end
  std::string account;      ///< "" any
  std::string action;       ///< "" any
  std::string level;        ///< "" any
  int64_t limit = 0;        ///< 0: all
};

/// The append-only record of who did what. The application only inserts;
/// the schema's triggers refuse UPDATE and DELETE of its rows.
class AuditLog {
 public:
  AuditLog(Database& db, Clock clock);
  /// Appends `e` (time and thread filled in here). Texts longer than
  /// kMaxFieldChars are cut (with their size), so that a 1 MB user name is recorded, not stored.
  void record(AuditEntry e);
  void info(const std::string& component, const std::string& action, const std::string& account,
            const std::string& object, const std::string& detail = "");
  void warning(const std::string& component, const std::string& action, const std::string& account,
               const std::string& object, const std::string& detail = "");
  /// Oldest first.
  std::vector<AuditEntry> query(const AuditFilter& filter) const;
  /// RFC 4180 CSV with a header line.
  static std::string toCsv(const std::vector<AuditEntry>& entries);

  static constexpr size_t kMaxFieldChars = 200;  // plus "...(N bytes)": within VARCHAR(255)

 private:
  Database& db_;
  Clock clock_;
};

/// A time for messages and CSV: "2026-12-21T04:35:10.123Z".
std::string formatUtc(int64_t ms);
/// Parses "2026-12-21", "2026-12-21T04:35", "2026-12-21T04:35:10" (UTC) or
/// a number of milliseconds; throws geoyolo::Error otherwise.
int64_t parseUtc(const std::string& text);

}  // namespace geoyolo::archive
