// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/archive/catalogue.h"

#include <sodium.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "geoyolo_slam/common/json.h"

namespace geoyolo::archive {

namespace fs = std::filesystem;

std::string sha256OfFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error("archive: cannot read " + path);
  crypto_hash_sha256_state st;
  crypto_hash_sha256_init(&st);
  std::vector<char> buf(1 << 20);
  while (in) {
    in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    const std::streamsize n = in.gcount();
    if (n > 0) crypto_hash_sha256_update(&st, reinterpret_cast<const unsigned char*>(buf.data()), static_cast<size_t>(n));
  }
  if (in.bad()) throw Error("archive: read error in " + path);
  unsigned char h[crypto_hash_sha256_BYTES];
  crypto_hash_sha256_final(&st, h);
  char hex[2 * crypto_hash_sha256_BYTES + 1];
  sodium_bin2hex(hex, sizeof hex, h, sizeof h);
  return hex;
}

namespace {

const char* kRunColumns =
    "r.id, r.dataset, r.config, r.model, r.mode, r.output_dir, r.comment, r.started_ms, r.ended_ms, a.name, r.status, "
    "r.ate_m, r.trashed_ms, r.trash_dir";

RunRecord runOf(const Row& r) {
  RunRecord x;
  x.id = r.integer(0);
  x.start = {r.text(1), r.text(2), r.text(3), r.text(4), r.text(5), r.text(6)};
  x.started_ms = r.integer(7);
  x.ended_ms = r.integer(8);
  x.account = r.text(9);
  x.status = r.text(10);
  if (!r.isNull(11)) x.ate_m = r.real(11);
  x.trashed = !r.isNull(12);
  x.trash_dir = r.text(13);
  return x;
}

}  // namespace

Catalogue::Catalogue(Database& db, AuditLog& audit, Accounts& accounts, std::string trash_dir, Clock clock)
    : db_(db), audit_(audit), accounts_(accounts), trash_dir_(std::move(trash_dir)), clock_(std::move(clock)) {}

int64_t Catalogue::startRun(const Session& s, const RunStart& run) {
  accounts_.require(s, Permission::StartRun, run.dataset);
  const int64_t id = db_.insert(
      "INSERT INTO runs (dataset, config, model, mode, started_ms, account_id, status, output_dir, comment) "
      "VALUES (?, ?, ?, ?, ?, ?, 'running', ?, ?)",
      {run.dataset, run.config, run.model, run.mode, clock_(), s.account_id, run.output_dir, run.comment});
  audit_.info("catalogue", "run_start", s.account, "run " + std::to_string(id),
              run.mode + " " + run.dataset + " -> " + run.output_dir);
  return id;
}

void Catalogue::finishRun(const Session& s, int64_t run_id, const std::string& status, std::optional<double> ate_m) {
  accounts_.require(s, Permission::StartRun, "run " + std::to_string(run_id));
  if (status != "completed" && status != "failed" && status != "stopped") {
    throw Error("archive: a run ends completed, failed or stopped, not '" + status.substr(0, 40) + "'");
  }
  const RunRecord r = run(s, run_id);
  if (r.status != "running") throw Error("archive: run " + std::to_string(run_id) + " has already ended (" + r.status + ")");
  std::vector<OutputFile> files;
  if (fs::is_directory(r.start.output_dir)) {
    for (const auto& e : fs::recursive_directory_iterator(r.start.output_dir)) {
      if (!e.is_regular_file()) continue;
      files.push_back({fs::relative(e.path(), r.start.output_dir).generic_string(),
                       static_cast<int64_t>(e.file_size()), sha256OfFile(e.path().string())});
    }
  }
  std::sort(files.begin(), files.end(), [](const OutputFile& a, const OutputFile& b) { return a.path < b.path; });
  Transaction tx(db_);
  for (const OutputFile& f : files) {
    db_.insert("INSERT INTO run_outputs (run_id, path, size_bytes, sha256) VALUES (?, ?, ?, ?)",
               {run_id, f.path, f.size_bytes, f.sha256});
  }
  db_.execute("UPDATE runs SET ended_ms = ?, status = ?, ate_m = ? WHERE id = ?",
              {clock_(), status, ate_m ? Value{*ate_m} : Value{nullptr}, run_id});
  tx.commit();
  int64_t bytes = 0;
  for (const OutputFile& f : files) bytes += f.size_bytes;
  char ate[32] = "no groundtruth";
  if (ate_m) std::snprintf(ate, sizeof ate, "ATE %.4f m", *ate_m);
  audit_.info("catalogue", "run_" + status, s.account, "run " + std::to_string(run_id),
              std::to_string(files.size()) + " files, " + std::to_string(bytes) + " bytes, " + ate);
}

std::vector<RunRecord> Catalogue::listRuns(const Session& s, bool include_trashed) {
  accounts_.require(s, Permission::ViewRuns, "runs");
  std::string sql = std::string("SELECT ") + kRunColumns + " FROM runs r JOIN accounts a ON a.id = r.account_id";
  if (!include_trashed) sql += " WHERE r.trashed_ms IS NULL";
  std::vector<RunRecord> out;
  std::map<int64_t, size_t> index;
  for (const Row& r : db_.query(sql + " ORDER BY r.id")) {
    index[r.integer(0)] = out.size();
    out.push_back(runOf(r));
  }
  for (const Row& o : db_.query("SELECT run_id, path, size_bytes, sha256 FROM run_outputs ORDER BY run_id, path")) {
    const auto it = index.find(o.integer(0));
    if (it != index.end()) out[it->second].outputs.push_back({o.text(1), o.integer(2), o.text(3)});
  }
  return out;
}

RunRecord Catalogue::run(const Session& s, int64_t run_id) {
  accounts_.require(s, Permission::ViewRuns, "run " + std::to_string(run_id));
  const std::vector<Row> rows = db_.query(
      std::string("SELECT ") + kRunColumns + " FROM runs r JOIN accounts a ON a.id = r.account_id WHERE r.id = ?",
      {run_id});
  if (rows.empty()) throw Error("archive: no run " + std::to_string(run_id));
  RunRecord r = runOf(rows[0]);
  for (const Row& o : db_.query("SELECT path, size_bytes, sha256 FROM run_outputs WHERE run_id = ? ORDER BY path", {run_id})) {
    r.outputs.push_back({o.text(0), o.integer(1), o.text(2)});
  }
  return r;
}

std::string Catalogue::exportRun(const Session& s, int64_t run_id) {
  const RunRecord r = run(s, run_id);
  std::ostringstream j;
  auto str = [](const std::string& v) { return "\"" + jsonEscape(v) + "\""; };
  j << "{\"id\": " << r.id << ", \"dataset\": " << str(r.start.dataset) << ", \"config\": " << str(r.start.config)
    << ", \"model\": " << str(r.start.model) << ", \"mode\": " << str(r.start.mode)
    << ", \"output_dir\": " << str(r.start.output_dir) << ", \"comment\": " << str(r.start.comment)
    << ", \"started\": " << str(formatUtc(r.started_ms))
    << ", \"ended\": " << (r.ended_ms ? str(formatUtc(r.ended_ms)) : "null") << ", \"account\": " << str(r.account)
    << ", \"status\": " << str(r.status) << ", \"ate_m\": ";
  if (r.ate_m) {
    j << *r.ate_m;
  } else {
    j << "null";
  }
  j << ", \"trashed\": " << (r.trashed ? "true" : "false") << ", \"outputs\": [";
  for (size_t i = 0; i < r.outputs.size(); ++i) {
    j << (i ? ", " : "") << "{\"path\": " << str(r.outputs[i].path) << ", \"size_bytes\": " << r.outputs[i].size_bytes
      << ", \"sha256\": " << str(r.outputs[i].sha256) << "}";
  }
  j << "]}\n";
  audit_.info("catalogue", "run_export", s.account, "run " + std::to_string(run_id));
  return j.str();
}

std::string Catalogue::moveToTrash(const std::string& path, const std::string& name) {
  fs::create_directories(trash_dir_);
  const fs::path target = fs::path(trash_dir_) / (name + "-" + std::to_string(clock_()));
  std::error_code ec;
  fs::rename(path, target, ec);
  if (ec) {  // another file system: copy, then remove
    fs::copy(path, target, fs::copy_options::recursive, ec);
    if (ec) throw Error("archive: cannot move " + path + " to the trash " + target.string() + ": " + ec.message());
    fs::remove_all(path);
  }
  return target.string();
}

void Catalogue::deleteRun(const Session& s, int64_t run_id) {
  accounts_.require(s, Permission::DeleteRun, "run " + std::to_string(run_id));
  const RunRecord r = run(s, run_id);
  if (r.trashed) throw Error("archive: run " + std::to_string(run_id) + " is already in the trash");
  std::string trash;
  if (!r.start.output_dir.empty() && fs::exists(r.start.output_dir)) {
    trash = moveToTrash(r.start.output_dir, "run-" + std::to_string(run_id));
  }
  db_.execute("UPDATE runs SET trashed_ms = ?, trash_dir = ? WHERE id = ?", {clock_(), trash, run_id});
  audit_.info("catalogue", "run_delete", s.account, "run " + std::to_string(run_id),
              trash.empty() ? "no output folder" : "moved to " + trash);
}

int64_t Catalogue::registerMap(const Session& s, const std::string& path, int64_t run_id, const std::string& action,
                               const std::string& comment) {
  const Permission p = action == "import" ? Permission::ImportMap
                       : action == "export" ? Permission::ExportMap
                       : action == "convert" ? Permission::ConvertMap
                                             : Permission::SaveMap;
  accounts_.require(s, p, path);
  if (!fs::is_regular_file(path)) throw Error("archive: no map file " + path);
  std::string ext = fs::path(path).extension().string();
  if (!ext.empty()) ext = ext.substr(1);
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  const int64_t size = static_cast<int64_t>(fs::file_size(path));
  const std::string sha = sha256OfFile(path);
  const int64_t id = db_.insert(
      "INSERT INTO maps (run_id, path, format, size_bytes, sha256, created_ms, account_id, comment) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
      {run_id > 0 ? Value{run_id} : Value{nullptr}, fs::absolute(path).lexically_normal().string(), ext, size, sha, clock_(), s.account_id,
       comment});
  audit_.info("maps", "map_" + (action.empty() ? std::string("save") : action), s.account, "map " + std::to_string(id),
              path + ", " + std::to_string(size) + " bytes, sha256 " + sha.substr(0, 16));
  return id;
}

std::vector<MapRecord> Catalogue::listMaps(const Session& s, bool include_trashed) {
  accounts_.require(s, Permission::OpenMap, "maps");
  std::string sql =
      "SELECT m.id, m.run_id, m.path, m.format, m.size_bytes, m.sha256, m.created_ms, a.name, m.comment, m.trashed_ms "
      "FROM maps m JOIN accounts a ON a.id = m.account_id";
  if (!include_trashed) sql += " WHERE m.trashed_ms IS NULL";
  std::vector<MapRecord> out;
  for (const Row& r : db_.query(sql + " ORDER BY m.id")) {
    out.push_back({r.integer(0), r.integer(1), r.text(2), r.text(3), r.integer(4), r.text(5), r.integer(6), r.text(7),
                   r.text(8), !r.isNull(9)});
  }
  return out;
}

void Catalogue::deleteMap(const Session& s, int64_t map_id) {
  accounts_.require(s, Permission::DeleteMap, "map " + std::to_string(map_id));
  const std::vector<Row> r = db_.query("SELECT path, trashed_ms FROM maps WHERE id = ?", {map_id});
  if (r.empty()) throw Error("archive: no map " + std::to_string(map_id));
  if (!r[0].isNull(1)) throw Error("archive: map " + std::to_string(map_id) + " is already in the trash");
  const std::string path = r[0].text(0);
  const std::string trash = fs::exists(path) ? moveToTrash(path, "map-" + std::to_string(map_id)) : "";
  db_.execute("UPDATE maps SET trashed_ms = ?, trash_dir = ? WHERE id = ?", {clock_(), trash, map_id});
  audit_.info("maps", "map_delete", s.account, "map " + std::to_string(map_id),
              trash.empty() ? "the file was already gone" : "moved to " + trash);
}

int64_t Catalogue::openMap(const Session& s, const std::string& path) {
  accounts_.require(s, Permission::OpenMap, path);
  std::string where = fs::absolute(path).lexically_normal().string();
  while (where.size() > 1 && where.back() == '/') where.pop_back();
  // A run folder stands for the clouds in it.
  const std::vector<Row> r = db_.query(
      "SELECT id FROM maps WHERE trashed_ms IS NULL AND (path = ? OR path = ? OR path = ?) ORDER BY id DESC LIMIT 1",
      {where, where + "/static_cloud.ply", where + "/static_cloud.pcd"});
  const int64_t id = r.empty() ? 0 : r[0].integer(0);
  audit_.info("maps", "map_open", s.account, id ? "map " + std::to_string(id) : where, id ? where : "not catalogued");
  return id;
}

int64_t Catalogue::recordMeasurement(const Session& s, int64_t map_id, const std::string& kind, double value,
                                     const std::string& points, const std::string& comment) {
  accounts_.require(s, Permission::Measure, "map " + std::to_string(map_id));
  if (map_id != 0 && db_.query("SELECT id FROM maps WHERE id = ?", {map_id}).empty()) {
    throw Error("archive: no map " + std::to_string(map_id));
  }
  const int64_t id = db_.insert(
      "INSERT INTO measurements (map_id, account_id, created_ms, kind, value, points, comment) VALUES (?, ?, ?, ?, ?, ?, ?)",
      {map_id, s.account_id, clock_(), kind, value, points, comment});
  char v[32];
  std::snprintf(v, sizeof v, "%.4f", value);
  audit_.info("maps", "measurement", s.account, map_id ? "map " + std::to_string(map_id) : comment,
              kind + " " + v + " at " + points);
  return id;
}

int Catalogue::emptyTrash(const Session& s) {
  accounts_.require(s, Permission::EmptyTrash, trash_dir_);
  int removed = 0;
  for (const char* table : {"runs", "maps"}) {
    for (const Row& r : db_.query(std::string("SELECT id, trash_dir FROM ") + table +
                                  " WHERE trashed_ms IS NOT NULL AND trash_dir IS NOT NULL AND trash_dir <> ''")) {
      std::error_code ec;
      fs::remove_all(r.text(1), ec);
      if (ec) throw Error("archive: cannot remove " + r.text(1) + ": " + ec.message());
      db_.execute(std::string("UPDATE ") + table + " SET trash_dir = '' WHERE id = ?", {r.integer(0)});
      ++removed;
    }
  }
  audit_.info("catalogue", "trash_empty", s.account, trash_dir_, std::to_string(removed) + " items removed");
  return removed;
}

}  // namespace geoyolo::archive
