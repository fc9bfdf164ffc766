// SPDX-License-Identifier: GPL-3.0-or-later
// The operator archive (docs/archive.md): one suite, run on both back-ends --
// SQLite always, MariaDB on a throwaway server this test starts.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "archive_server.h"
#include "geoyolo_slam/archive/archive.h"
#include "geoyolo_slam/archive/schema.h"
#include "test_support.h"

namespace ga = geoyolo::archive;
namespace fs = std::filesystem;

namespace {

const std::string kPassword = "correct horse battery";

/// A clock the test moves by hand.
struct FakeClock {
  std::shared_ptr<std::atomic<int64_t>> now = std::make_shared<std::atomic<int64_t>>(1'766'000'000'000);
  ga::Clock clock() const {
    auto n = now;
    return [n] { return n->load(); };
  }
  void advance(int64_t ms) { *now += ms; }
};

class ArchiveTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    dir_ = geoyolo::test::makeTempDir("archive");
    config_ = ga::loadArchiveConfig(dir_);
    config_.policy.hash_ops = 1;  // libsodium's minimum Argon2id cost: the tests hash hundreds of times
    config_.policy.hash_memory_bytes = 8192;
    if (GetParam() == "mariadb") {
      std::string why;
      geoyolo::test::MariaDbServer* server = geoyolo::test::MariaDbServer::get(why);
      if (!server) {
        if (std::getenv("GEOYOLO_REQUIRE_SHARED")) FAIL() << "no MariaDB server for the tests: " << why;
        GTEST_SKIP() << "no MariaDB server: " << why;
      }
      config_.backend = "mariadb";
      config_.server = server->freshDatabase();
      server_dir_ = server->dataDir();
    }
    archive_ = std::make_unique<ga::Archive>(config_, clock_.clock());
  }

  ga::Archive& a() { return *archive_; }
  size_t count(const std::string& table) {
    return static_cast<size_t>(a().database().query("SELECT COUNT(*) FROM " + table)[0].integer(0));
  }
  std::vector<ga::AuditEntry> audit(const std::string& action) {
    ga::AuditFilter f;
    f.action = action;
    return a().audit().query(f);
  }
  /// An administrator, an operator and a viewer, logged in.
  void makeTeam() {
    admin_ = a().accounts().registerAccount("ada", kPassword);
    a().accounts().createAccount(admin_, "otto", kPassword, ga::Role::Operator);
    a().accounts().createAccount(admin_, "vera", kPassword, ga::Role::Viewer);
    op_ = a().accounts().login("otto", kPassword);
    viewer_ = a().accounts().login("vera", kPassword);
  }

  std::string dir_, server_dir_;
  ga::ArchiveConfig config_;
  FakeClock clock_;
  std::unique_ptr<ga::Archive> archive_;
  ga::Session admin_, op_, viewer_;
};

TEST_P(ArchiveTest, TheFirstAccountIsTheAdministratorAndLaterOnesAreViewers) {
  EXPECT_EQ(ga::schemaVersion(a().database()), ga::kSchemaVersion);
  const ga::Session first = a().accounts().registerAccount("ada", kPassword);
  EXPECT_EQ(first.role, ga::Role::Administrator);
  EXPECT_EQ(first.token.size(), 64u);
  const ga::Session second = a().accounts().registerAccount("bob", kPassword);
  EXPECT_EQ(second.role, ga::Role::Viewer);
  EXPECT_THROW(a().accounts().registerAccount("bob", kPassword), ga::AccessDenied);

  const ga::Session s = a().accounts().login("bob", kPassword);
  EXPECT_EQ(a().accounts().authenticate(s.token).account, "bob");
  a().accounts().logout(s.token);
  EXPECT_THROW(a().accounts().authenticate(s.token), ga::AccessDenied);
  EXPECT_EQ(a().accounts().authenticate(second.token).account, "bob");  // another session stays

  a().accounts().setRole(first, "bob", ga::Role::Operator);
  EXPECT_EQ(a().accounts().login("bob", kPassword).role, ga::Role::Operator);
  a().accounts().changePassword(second, kPassword, "a new long password");
  EXPECT_THROW(a().accounts().login("bob", kPassword), ga::AccessDenied);
  EXPECT_NO_THROW(a().accounts().login("bob", "a new long password"));
  EXPECT_EQ(audit("register").size(), 2u);
  EXPECT_EQ(audit("role_change").size(), 1u);
  EXPECT_EQ(audit("password_change").size(), 1u);
  // Migrations run once: a second opening leaves the version and the accounts.
  ga::Archive again(config_, clock_.clock());
  EXPECT_EQ(again.accounts().accountCount(), 2u);
  EXPECT_EQ(a().database().query("SELECT COUNT(*) FROM schema_version")[0].integer(0), 1);
}

TEST_P(ArchiveTest, AWrongPasswordADisabledAccountALockAndAnExpiredSessionAreRefusedAndLogged) {
  makeTeam();
  EXPECT_THROW(a().accounts().login("vera", "not the password"), ga::AccessDenied);
  EXPECT_THROW(a().accounts().login("nobody", kPassword), ga::AccessDenied);
  EXPECT_EQ(audit("login_failed").size(), 2u);
  EXPECT_EQ(audit("login_failed")[1].account, "nobody");
  EXPECT_EQ(audit("login_failed")[1].level, "warning");

  // Disabled: no login, and its open sessions end.
  a().accounts().setDisabled(admin_, "vera", true);
  EXPECT_THROW(a().accounts().authenticate(viewer_.token), ga::AccessDenied);
  try {
    a().accounts().login("vera", kPassword);
    ADD_FAILURE() << "a disabled account logged in";
  } catch (const ga::AccessDenied& e) {
    EXPECT_NE(std::string(e.what()).find("disabled"), std::string::npos) << e.what();
  }
  a().accounts().setDisabled(admin_, "vera", false);
  EXPECT_NO_THROW(a().accounts().login("vera", kPassword));

  // Five wrong passwords lock the account, even against the right one.
  for (int i = 0; i < 5; ++i) EXPECT_THROW(a().accounts().login("otto", "guess " + std::to_string(i)), ga::AccessDenied);
  try {
    a().accounts().login("otto", kPassword);
    ADD_FAILURE() << "a locked account logged in";
  } catch (const ga::AccessDenied& e) {
    EXPECT_NE(std::string(e.what()).find("locked for 30 s"), std::string::npos) << e.what();
  }
  clock_.advance(31'000);
  // One more wrong password after the lock: the wait doubles.
  EXPECT_THROW(a().accounts().login("otto", "guess 5"), ga::AccessDenied);
  clock_.advance(31'000);
  EXPECT_THROW(a().accounts().login("otto", kPassword), ga::AccessDenied);
  clock_.advance(30'000);
  EXPECT_NO_THROW(a().accounts().login("otto", kPassword));
  // The administrator's reset unlocks at once.
  for (int i = 0; i < 5; ++i) EXPECT_THROW(a().accounts().login("otto", "guess"), ga::AccessDenied);
  a().accounts().resetPassword(admin_, "otto", "reset password 1");
  EXPECT_NO_THROW(a().accounts().login("otto", "reset password 1"));

  // Sessions expire.
  const ga::Session s = a().accounts().login("vera", kPassword);
  clock_.advance(config_.policy.session_ms + 1);
  try {
    a().accounts().authenticate(s.token);
    ADD_FAILURE() << "an expired session was accepted";
  } catch (const ga::AccessDenied& e) {
    EXPECT_NE(std::string(e.what()).find("expired"), std::string::npos) << e.what();
  }
  EXPECT_THROW(a().accounts().authenticate("0123"), ga::AccessDenied);
  EXPECT_GE(audit("session_refused").size(), 3u);
}

TEST_P(ArchiveTest, EachRoleMayDoOnlyWhatItIsAllowedAndARefusalChangesNothing) {
  makeTeam();
  const std::string out = dir_ + "/runs/1";
  fs::create_directories(out);
  geoyolo::test::writeText(out + "/trajectory.txt", "abc");
  EXPECT_THROW(a().catalogue().startRun(viewer_, {"crowd", "bonn.yaml", "", "lockstep", out, ""}), ga::AccessDenied);
  EXPECT_EQ(count("runs"), 0u);
  const int64_t run = a().catalogue().startRun(op_, {"crowd", "bonn.yaml", "yolo.onnx", "lockstep", out, ""});
  a().catalogue().finishRun(op_, run, "completed", 0.0152);
  EXPECT_EQ(a().catalogue().listRuns(viewer_, false).size(), 1u);  // viewers see runs
  try {
    a().catalogue().deleteRun(viewer_, run);
    ADD_FAILURE() << "a viewer deleted a run";
  } catch (const ga::AccessDenied& e) {
    EXPECT_NE(std::string(e.what()).find("only administrators may delete a run"), std::string::npos) << e.what();
  }
  EXPECT_THROW(a().catalogue().deleteRun(op_, run), ga::AccessDenied);
  EXPECT_TRUE(fs::exists(out + "/trajectory.txt"));
  EXPECT_THROW(a().accounts().createAccount(op_, "mallory", kPassword, ga::Role::Administrator), ga::AccessDenied);
  EXPECT_THROW(a().accounts().setRole(viewer_, "vera", ga::Role::Administrator), ga::AccessDenied);
  EXPECT_THROW(a().auditFor(op_, {}), ga::AccessDenied);
  EXPECT_THROW(a().catalogue().registerMap(viewer_, out + "/trajectory.txt", run, "save", ""), ga::AccessDenied);
  EXPECT_EQ(count("accounts"), 3u);
  EXPECT_EQ(count("maps"), 0u);
  EXPECT_EQ(a().accounts().login("vera", kPassword).role, ga::Role::Viewer);
  const std::vector<ga::AuditEntry> denied = audit("permission_denied");
  ASSERT_EQ(denied.size(), 7u);
  EXPECT_EQ(denied[0].account, "vera");
  EXPECT_EQ(denied[1].object, "run " + std::to_string(run));

  // The administrator deletes: the files go to the trash, then away.
  a().catalogue().deleteRun(admin_, run);
  EXPECT_FALSE(fs::exists(out));
  const ga::RunRecord r = a().catalogue().run(admin_, run);
  EXPECT_TRUE(r.trashed);
  EXPECT_TRUE(fs::exists(r.trash_dir + "/trajectory.txt"));
  EXPECT_TRUE(a().catalogue().listRuns(admin_, false).empty());
  EXPECT_EQ(a().catalogue().listRuns(admin_, true).size(), 1u);
  EXPECT_THROW(a().catalogue().emptyTrash(op_), ga::AccessDenied);
  EXPECT_EQ(a().catalogue().emptyTrash(admin_), 1);
  EXPECT_FALSE(fs::exists(r.trash_dir));
}

TEST_P(ArchiveTest, TheCatalogueRecordsEachRunsOutputsWithSizesAndSha256) {
  makeTeam();
  const std::string out = dir_ + "/runs/7";
  fs::create_directories(out + "/dense");
  geoyolo::test::writeText(out + "/trajectory.txt", "abc");
  geoyolo::test::writeText(out + "/dense/static.ply", std::string(3 << 20, 'x'));  // over the 1 MiB read block
  const int64_t run = a().catalogue().startRun(op_, {"../shared/data/rgbd_bonn_crowd_300", "config/bonn.yaml",
                                                      "yolov8n-seg-320.onnx", "live", out, "first try"});
  EXPECT_EQ(a().catalogue().run(viewer_, run).status, "running");
  a().catalogue().finishRun(op_, run, "completed", 0.0152);
  EXPECT_THROW(a().catalogue().finishRun(op_, run, "completed", 0.0152), geoyolo::Error);
  const ga::RunRecord r = a().catalogue().run(viewer_, run);
  EXPECT_EQ(r.status, "completed");
  EXPECT_EQ(r.account, "otto");
  ASSERT_TRUE(r.ate_m.has_value());
  EXPECT_NEAR(*r.ate_m, 0.0152, 1e-9);
  ASSERT_EQ(r.outputs.size(), 2u);
  EXPECT_EQ(r.outputs[0].path, "dense/static.ply");
  EXPECT_EQ(r.outputs[0].size_bytes, 3 << 20);
  EXPECT_EQ(r.outputs[1].path, "trajectory.txt");
  EXPECT_EQ(r.outputs[1].sha256, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");  // FIPS 180-2 "abc"
  const std::string json = a().catalogue().exportRun(viewer_, run);
  EXPECT_NE(json.find("\"ate_m\": 0.0152"), std::string::npos) << json;
  EXPECT_NE(json.find("\"account\": \"otto\""), std::string::npos) << json;
  EXPECT_EQ(audit("run_start").size(), 1u);
  EXPECT_EQ(audit("run_completed").size(), 1u);
  EXPECT_EQ(audit("run_export").size(), 1u);

  // Maps and the measurements taken on them, attributed.
  const int64_t map = a().catalogue().registerMap(op_, out + "/dense/static.ply", run, "save", "");
  const int64_t m = a().catalogue().recordMeasurement(viewer_, map, "distance", 1.234, "0 0 1; 1 0 1", "door");
  EXPECT_GT(m, 0);
  EXPECT_EQ(a().database().query("SELECT a.name FROM measurements m JOIN accounts a ON a.id = m.account_id")[0].text(0),
            "vera");
  EXPECT_EQ(a().catalogue().listMaps(viewer_, false).at(0).format, "ply");
  EXPECT_EQ(audit("measurement").at(0).account, "vera");
  EXPECT_THROW(a().catalogue().recordMeasurement(viewer_, map + 99, "distance", 1.0, "", ""), geoyolo::Error);
}

TEST_P(ArchiveTest, SqlMetacharactersAndAMegabyteNameAreDataNotCommands) {
  makeTeam();
  const std::vector<std::string> nasty = {"x'); DROP TABLE accounts; --", "a\"b`c\\d", "100% _under_ ; -- /* */",
                                          "O'Brien", "1 OR 1=1"};
  for (const std::string& n : nasty) {
    const ga::Session s = a().accounts().registerAccount(n, kPassword);
    EXPECT_EQ(a().accounts().login(n, kPassword).account, n);
    EXPECT_EQ(s.role, ga::Role::Viewer);
  }
  EXPECT_THROW(a().accounts().login("1 OR 1=1' --", kPassword), ga::AccessDenied);
  EXPECT_THROW(a().accounts().login("%", kPassword), ga::AccessDenied);
  const std::string out = dir_ + "/it's; DROP TABLE runs; --";
  fs::create_directories(out);
  const int64_t run = a().catalogue().startRun(op_, {nasty[0], nasty[1], nasty[2], "lockstep", out, nasty[3]});
  a().catalogue().finishRun(op_, run, "completed", std::nullopt);
  const ga::RunRecord r = a().catalogue().run(op_, run);
  EXPECT_EQ(r.start.dataset, nasty[0]);
  EXPECT_EQ(r.start.config, nasty[1]);
  EXPECT_EQ(r.start.model, nasty[2]);
  EXPECT_EQ(r.start.output_dir, out);
  EXPECT_EQ(r.start.comment, nasty[3]);
  EXPECT_FALSE(r.ate_m.has_value());
  // A map and a measurement with the same texts in their path, comment and points.
  const std::string map_path = out + "/cloud'; DELETE FROM maps; --.ply";
  geoyolo::test::writeText(map_path, "ply");
  const int64_t map = a().catalogue().registerMap(op_, map_path, run, "import", nasty[4]);
  a().catalogue().recordMeasurement(viewer_, map, nasty[2], 1.5, nasty[0], nasty[1]);
  const std::vector<ga::MapRecord> maps = a().catalogue().listMaps(viewer_, false);
  ASSERT_EQ(maps.size(), 1u);
  EXPECT_EQ(maps[0].path, map_path);
  EXPECT_EQ(maps[0].comment, nasty[4]);
  const std::vector<ga::Row> m = a().database().query("SELECT kind, points, comment FROM measurements");
  ASSERT_EQ(m.size(), 1u);
  EXPECT_EQ(m[0].text(0), nasty[2]);
  EXPECT_EQ(m[0].text(1), nasty[0]);
  EXPECT_EQ(m[0].text(2), nasty[1]);
  EXPECT_EQ(count("accounts"), 3u + nasty.size());
  EXPECT_EQ(count("runs"), 1u);
  ga::AuditFilter f;
  f.account = nasty[0];
  EXPECT_EQ(a().audit().query(f).size(), 3u);  // register, login after it, login

  // A 1 MB name: refused with a message, recorded cut, never stored.
  const std::string huge(1 << 20, 'n');
  const size_t before = count("accounts");
  try {
    a().accounts().registerAccount(huge, kPassword);
    ADD_FAILURE() << "a 1 MB name was registered";
  } catch (const ga::AccessDenied& e) {
    EXPECT_NE(std::string(e.what()).find("1 to 64 characters"), std::string::npos) << std::string(e.what()).substr(0, 200);
    EXPECT_LT(std::string(e.what()).size(), 200u);
  }
  EXPECT_THROW(a().accounts().login(huge, kPassword), ga::AccessDenied);
  EXPECT_THROW(a().accounts().createAccount(admin_, huge, kPassword, ga::Role::Viewer), ga::AccessDenied);
  EXPECT_EQ(count("accounts"), before);
  const std::vector<ga::AuditEntry> refused = audit("register_refused");
  ASSERT_EQ(refused.size(), 1u);
  EXPECT_LT(refused[0].account.size(), 300u);
  EXPECT_EQ(audit("login_failed").size(), 3u);
  EXPECT_THROW(a().accounts().registerAccount("ok name", "short"), ga::AccessDenied);
  EXPECT_THROW(a().accounts().registerAccount("tab\tname", kPassword), ga::AccessDenied);
}

TEST_P(ArchiveTest, TheAuditLogIsAppendOnlyFilteredAndExportedAsCsv) {
  makeTeam();
  const int64_t t0 = clock_.now->load();
  clock_.advance(60'000);
  EXPECT_THROW(a().accounts().login("vera", "wrong, \"quoted\" password"), ga::AccessDenied);
  a().audit().warning("test", "note", "vera", "a,b", "line one\nline \"two\"");
  EXPECT_THROW(a().database().execute("UPDATE audit_log SET account = 'someone else'"), geoyolo::Error);
  EXPECT_THROW(a().database().execute("DELETE FROM audit_log"), geoyolo::Error);
  ga::AuditFilter f;
  f.since_ms = t0 + 1;
  f.account = "vera";
  const std::vector<ga::AuditEntry> e = a().auditFor(admin_, f);
  ASSERT_EQ(e.size(), 2u);
  EXPECT_EQ(e[0].action, "login_failed");
  EXPECT_FALSE(e[0].thread.empty());
  const std::string csv = ga::AuditLog::toCsv(e);
  EXPECT_EQ(csv.substr(0, csv.find('\n')), "id,time_utc,level,component,thread,action,account,object,detail");
  EXPECT_NE(csv.find(",\"a,b\",\"line one\nline \"\"two\"\"\"\n"), std::string::npos) << csv;
  EXPECT_EQ(a().auditFor(admin_, {}).size(), count("audit_log"));
  EXPECT_EQ(ga::parseUtc("2026-12-21T04:35:10"), 1'797'827'710'000);
  EXPECT_EQ(ga::formatUtc(1'797'827'710'123), "2026-12-21T04:35:10.123Z");
  EXPECT_THROW(ga::parseUtc("yesterday"), geoyolo::Error);
}

/// Every byte the back-end keeps on disk (the SQLite file and its WAL, or
/// the MariaDB data folder).
std::string storedBytes(const std::string& root) {
  std::string all;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (!e.is_regular_file()) continue;
    std::ifstream in(e.path(), std::ios::binary);
    std::ostringstream s;
    s << in.rdbuf();
    all += s.str();
  }
  return all;
}

TEST_P(ArchiveTest, TheDatabaseNeverHoldsAPasswordOrATokenInClear) {
  const std::string secret = "Tr0ub4dor&3-unique-marker";
  const ga::Session s = a().accounts().registerAccount("ada", secret);
  a().accounts().login("ada", secret);
  EXPECT_THROW(a().accounts().login("ada", secret + "-wrong"), ga::AccessDenied);
  a().accounts().changePassword(s, secret, secret + "-new");
  if (GetParam() == "mariadb") {  // the server writes its pages lazily: make it write them now
    archive_.reset();
  }
  const std::string bytes = storedBytes(GetParam() == "mariadb" ? server_dir_ : dir_);
  EXPECT_GT(bytes.size(), 1000u);
  EXPECT_NE(bytes.find("$argon2id$"), std::string::npos) << "the hashes were not found: wrong files searched";
  EXPECT_EQ(bytes.find(secret), std::string::npos) << "a password is stored in clear";
  EXPECT_EQ(bytes.find(s.token), std::string::npos) << "a session token is stored in clear";
}

TEST_P(ArchiveTest, TwoProcessesWritingAtOnceLoseAndDuplicateNothing) {
  makeTeam();
  constexpr int kPerProcess = 2500;  // each: 2500 audit lines and 2500 runs; 10 000 writes in all
  std::vector<pid_t> children;
  for (int p = 0; p < 2; ++p) {
    const pid_t pid = ::fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      int rc = 0;
      try {
        ga::Archive mine(config_, clock_.clock());  // each process its own connection
        const ga::Session s = mine.accounts().authenticate(op_.token);
        for (int i = 0; i < kPerProcess; ++i) {
          const std::string tag = "p" + std::to_string(p) + "-" + std::to_string(i);
          mine.audit().info("test", "concurrent", s.account, tag);
          mine.catalogue().startRun(s, {tag, "c", "", "lockstep", "/nonexistent/" + tag, ""});
        }
      } catch (const std::exception& e) {
        std::fprintf(stderr, "child %d: %s\n", p, e.what());
        rc = 1;
      }
      ::_exit(rc);  // no static destructors: the test's server belongs to the parent
    }
    children.push_back(pid);
  }
  for (pid_t c : children) {
    int status = 0;
    ASSERT_EQ(::waitpid(c, &status, 0), c);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "a writer failed";
  }
  std::set<std::string> seen_audit, seen_runs;
  size_t audit_rows = 0, run_rows = 0;
  for (const ga::Row& r : a().database().query("SELECT object FROM audit_log WHERE action = 'concurrent'")) {
    seen_audit.insert(r.text(0));
    ++audit_rows;
  }
  for (const ga::Row& r : a().database().query("SELECT dataset FROM runs")) {
    seen_runs.insert(r.text(0));
    ++run_rows;
  }
  EXPECT_EQ(audit_rows, 2u * kPerProcess);
  EXPECT_EQ(seen_audit.size(), 2u * kPerProcess);
  EXPECT_EQ(run_rows, 2u * kPerProcess);
  EXPECT_EQ(seen_runs.size(), 2u * kPerProcess);
  EXPECT_EQ(audit("run_start").size(), 2u * kPerProcess);
}

INSTANTIATE_TEST_SUITE_P(Backends, ArchiveTest, ::testing::Values("sqlite", "mariadb"),
                         [](const ::testing::TestParamInfo<std::string>& i) { return i.param; });

// ---------------------------------------------------------------------------
// The configuration file and the command-line tool (SQLite).

TEST(ArchiveConfig, TheYamlChoosesTheBackEndAndTheServerPasswordNeverComesFromTheYamlItself) {
  const std::string dir = geoyolo::test::makeTempDir("archive_config");
  ga::ArchiveConfig d = ga::loadArchiveConfig(dir);
  EXPECT_EQ(d.backend, "sqlite");
  EXPECT_EQ(d.sqlite_file, dir + "/archive.sqlite");
  geoyolo::test::writeText(dir + "/pw", "from-the-file\n");
  geoyolo::test::writeText(dir + "/archive.yaml",
                           "archive: {backend: mariadb}\nserver: {host: db.lab, port: 3307, user: ops, password_file: pw}\n"
                           "accounts: {failures_before_lock: 3, session_hours: 2}\n");
  ga::ArchiveConfig c = ga::loadArchiveConfig(dir);
  EXPECT_EQ(c.backend, "mariadb");
  EXPECT_EQ(c.server.port, 3307);
  EXPECT_EQ(c.server.password, "from-the-file");
  EXPECT_EQ(c.policy.failures_before_lock, 3);
  EXPECT_EQ(c.policy.session_ms, 2 * 3'600'000);
  geoyolo::test::writeText(dir + "/archive.yaml", "archive: {backend: mariadb}\nserver: {password: inline}\n");
  EXPECT_THROW(ga::loadArchiveConfig(dir), geoyolo::Error);  // no such key: 'password'
  geoyolo::test::writeText(dir + "/archive.yaml", "archive: {backend: mariadb}\nserver: {password_env: GEOYOLO_TEST_UNSET_PW}\n");
  ::unsetenv("GEOYOLO_TEST_UNSET_PW");
  EXPECT_THROW(ga::loadArchiveConfig(dir), geoyolo::Error);
  geoyolo::test::writeText(dir + "/archive.yaml", "archive: {backend: postgres}\n");
  EXPECT_THROW(ga::loadArchiveConfig(dir), geoyolo::Error);
}

struct ToolResult {
  int rc = 0;
  std::string out;
};

ToolResult tool(const std::string& args, const std::string& stdin_text = "") {
  const std::string dir = geoyolo::test::makeTempDir("archive_tool_io");
  geoyolo::test::writeText(dir + "/in", stdin_text);
  const std::string cmd = std::string(GEOYOLO_BIN_DIR) + "/geoyolo_archive " + args + " < " + dir + "/in > " + dir +
                          "/out 2>&1";
  const int status = std::system(cmd.c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, geoyolo::test::readText(dir + "/out")};
}

TEST(ArchiveTool, AccountsRunsAndTheAuditFromTheCommandLine) {
  const std::string dir = geoyolo::test::makeTempDir("archive_tool");
  ::unsetenv("GEOYOLO_PASSWORD");
  ::unsetenv("GEOYOLO_ARCHIVE_TOKEN");
  ToolResult r = tool(dir + " register --user ada", kPassword + "\n");
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("administrator"), std::string::npos) << r.out;
  r = tool(dir + " account add vera --role viewer --user ada", kPassword + "\n" + kPassword + "\n");
  ASSERT_EQ(r.rc, 0) << r.out;
  // A password on the command line is refused before anything runs.
  r = tool(dir + " login --user ada --password " + kPassword);
  EXPECT_EQ(r.rc, 2) << r.out;
  EXPECT_NE(r.out.find("not accepted"), std::string::npos) << r.out;
  r = tool(dir + " login --user ada", "wrong password\n");
  EXPECT_EQ(r.rc, 3) << r.out;
  EXPECT_NE(r.out.find("refused: wrong account name or password"), std::string::npos) << r.out;

  geoyolo::test::writeText(dir + "/pw", kPassword + "\n");
  r = tool(dir + " login --user ada --password-file " + dir + "/pw");
  ASSERT_EQ(r.rc, 0) << r.out;
  const std::string token = r.out.substr(r.out.rfind('\n', r.out.size() - 2) + 1, 64);
  geoyolo::test::writeText(dir + "/token", token + "\n");
  const std::string as_ada = " --token-file " + dir + "/token";
  fs::create_directories(dir + "/out1");
  geoyolo::test::writeText(dir + "/out1/trajectory.txt", "abc");
  r = tool(dir + " run-start --dataset crowd --config bonn.yaml --mode lockstep --out " + dir + "/out1" + as_ada);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_EQ(r.out, "1\n");
  r = tool(dir + " run-end 1 --status completed --ate 0.01x" + as_ada);
  EXPECT_EQ(r.rc, 2) << r.out;
  EXPECT_NE(r.out.find("--ate must be a finite number, not '0.01x'"), std::string::npos) << r.out;
  ASSERT_EQ(tool(dir + " run-end 1 --status completed --ate 0.0152" + as_ada).rc, 0);
  r = tool(dir + " show 1" + as_ada);
  EXPECT_NE(r.out.find("ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"), std::string::npos) << r.out;
  r = tool(dir + " delete 1 --user vera", kPassword + "\n");
  EXPECT_EQ(r.rc, 3) << r.out;
  EXPECT_NE(r.out.find("only administrators may delete a run"), std::string::npos) << r.out;
  r = tool(dir + " audit --csv --account vera" + as_ada);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_NE(r.out.find("permission_denied"), std::string::npos) << r.out;
  EXPECT_EQ(tool(dir + " audit" + std::string(" --user vera"), kPassword + "\n").rc, 3);
  // A map catalogued, then opened: the opening names it.
  geoyolo::test::writeText(dir + "/out1/static_cloud.ply", "ply");
  r = tool(dir + " map-add " + dir + "/out1/static_cloud.ply --run 1 --action convert" + as_ada);
  ASSERT_EQ(r.rc, 0) << r.out;
  EXPECT_EQ(r.out, "1\n");
  r = tool(dir + " map-open " + dir + "/out1" + as_ada);
  EXPECT_EQ(r.out, "1\n") << "a run folder stands for its cloud";
  r = tool(dir + " audit --action map_convert" + as_ada);
  EXPECT_NE(r.out.find("static_cloud.ply"), std::string::npos) << r.out;
  EXPECT_EQ(tool(dir + " frobnicate" + as_ada).rc, 2);
  EXPECT_EQ(tool(dir + " whoami").rc, 3);  // no session
}

}  // namespace
