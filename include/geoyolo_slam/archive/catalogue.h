// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "geoyolo_slam/archive/accounts.h"
#include "geoyolo_slam/archive/audit_log.h"
#include "geoyolo_slam/archive/database.h"

namespace geoyolo::archive {

/// A file a run produced, as it was when the run ended.
struct OutputFile {
  std::string path;  ///< relative to the run's output folder
  int64_t size_bytes = 0;
  std::string sha256;
};

struct RunStart {
  std::string dataset;     ///< folder or bag
  std::string config;      ///< the YAML used
  std::string model;       ///< the ONNX model ("" for none)
  std::string mode;        ///< lockstep | realtime | live
  std::string output_dir;
  std::string comment;
};

struct RunRecord {
  int64_t id = 0;
  RunStart start;
  int64_t started_ms = 0;
  int64_t ended_ms = 0;    ///< 0 while running
  std::string account;     ///< who started it
  std::string status;      ///< running | completed | failed | stopped
  std::optional<double> ate_m;
  bool trashed = false;
  std::string trash_dir;
  std::vector<OutputFile> outputs;
};

struct MapRecord {
  int64_t id = 0;
  int64_t run_id = 0;      ///< 0: not from a catalogued run (an import)
  std::string path;
  std::string format;      ///< ply | pcd | map
  int64_t size_bytes = 0;
  std::string sha256;
  int64_t created_ms = 0;
  std::string account;
  std::string comment;
  bool trashed = false;
};

/// The run catalogue and the maps of the archive: which run produced which
/// files, who started it, and the maps and measurements taken from them.
/// Deletion moves files into the archive's trash; an administrator empties it.
class Catalogue {
 public:
  Catalogue(Database& db, AuditLog& audit, Accounts& accounts, std::string trash_dir, Clock clock);

  /// Operators and administrators.
  int64_t startRun(const Session& s, const RunStart& run);
  /// Records the outputs (every file under the output folder, with sizes
  /// and SHA-256) and the end. `status`: completed | failed | stopped.
  void finishRun(const Session& s, int64_t run_id, const std::string& status, std::optional<double> ate_m);
  std::vector<RunRecord> listRuns(const Session& s, bool include_trashed);
  RunRecord run(const Session& s, int64_t run_id);
  /// The run as JSON, outputs included (audited as an export).
  std::string exportRun(const Session& s, int64_t run_id);
  /// Administrators: moves the output folder into the trash.
  void deleteRun(const Session& s, int64_t run_id);

  /// Operators: a saved or imported map file (its size and SHA-256 now).
  int64_t registerMap(const Session& s, const std::string& path, int64_t run_id, const std::string& action,
                      const std::string& comment);
  std::vector<MapRecord> listMaps(const Session& s, bool include_trashed);
  /// Administrators: moves the map file into the trash.
  void deleteMap(const Session& s, int64_t map_id);
  /// Anyone logged in: a map (a file or a run folder) opened for viewing,
  /// audited; the id of the newest catalogued map at that path, or 0.
  int64_t openMap(const Session& s, const std::string& path);
  /// Anyone logged in: a measurement on a map, attributed to its taker.
  /// map_id 0: a map not in the catalogue (`comment` names its file).
  int64_t recordMeasurement(const Session& s, int64_t map_id, const std::string& kind, double value,
                            const std::string& points, const std::string& comment);

  /// Administrators: removes what the trash holds; returns the items removed.
  int emptyTrash(const Session& s);

 private:
  std::string moveToTrash(const std::string& path, const std::string& name);

  Database& db_;
  AuditLog& audit_;
  Accounts& accounts_;
  std::string trash_dir_;
  Clock clock_;
};

/// SHA-256 of a file, read in 1 MiB blocks (a file of any size), hex.
std::string sha256OfFile(const std::string& path);

}  // namespace geoyolo::archive
