// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_archive: accounts, the run catalogue, maps and the audit log of an
// operator archive (docs/archive.md). Passwords come from a file, the
// environment or standard input, never from the command line.
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "geoyolo_slam/archive/archive.h"
#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/io/atomic_file.h"

namespace ga = geoyolo::archive;

namespace {

const char* kUsage = R"(usage: geoyolo_archive ARCHIVE_DIR COMMAND [args]

Accounts (the first account registered becomes the administrator):
  register --user NAME            a new account; prints its session token
  login --user NAME               prints a session token (export GEOYOLO_ARCHIVE_TOKEN=...)
  logout | whoami
  passwd                          the current password, then the new one
  account list
  account add NAME --role viewer|operator|administrator
  account disable NAME | account enable NAME
  account reset NAME              a new password (unlocks, ends its sessions)
  account role NAME ROLE
Runs:
  run-start --dataset D --config C --mode M --out DIR [--model M] [--comment T]   prints the run id
  run-end ID --status completed|failed|stopped [--ate METRES]
  list [--all]  |  show ID  |  export ID [--out FILE]  |  delete ID  |  trash-empty
Maps:
  map-add FILE [--run ID] [--action save|import|export|convert] [--comment T]
  map-open FILE|DIR               a map opened for viewing (audited); prints its id, 0 when not catalogued
  maps [--all]  |  map-delete ID
  measure MAP_ID --kind distance --value METRES --points "x y z; x y z" [--comment T]
Audit log (administrators):
  audit [--since T] [--until T] [--account NAME] [--action A] [--level L] [--csv] [--out FILE]
        T: 2026-12-21, 2026-12-21T04:35[:10] (UTC) or epoch milliseconds

Who: --token-file F or $GEOYOLO_ARCHIVE_TOKEN (a session from login), or
     --user NAME with a password (a session for this command only).
Passwords: --password-file F, $GEOYOLO_PASSWORD, or a line on standard input
     (passwd and reset: --new-password-file F, $GEOYOLO_NEW_PASSWORD, or the next line).
Exit: 0 done, 1 error, 2 usage, 3 refused (wrong password, role, session).
)";

struct Options {
  std::string dir, command;
  std::vector<std::string> positional;
  std::map<std::string, std::string> values;
  bool all = false, csv = false;
  std::string get(const std::string& k, const std::string& fallback = "") const {
    const auto it = values.find(k);
    return it == values.end() ? fallback : it->second;
  }
};

class Usage : public geoyolo::Error {
 public:
  using Error::Error;
};

std::string readLineHidden(const std::string& prompt) {
  const bool tty = ::isatty(STDIN_FILENO);
  termios old{};
  if (tty) {
    std::fprintf(stderr, "%s", prompt.c_str());
    tcgetattr(STDIN_FILENO, &old);
    termios quiet = old;
    quiet.c_lflag &= ~static_cast<tcflag_t>(ECHO);
    tcsetattr(STDIN_FILENO, TCSANOW, &quiet);
  }
  std::string line;
  const bool got = static_cast<bool>(std::getline(std::cin, line));
  if (tty) {
    tcsetattr(STDIN_FILENO, TCSANOW, &old);
    std::fprintf(stderr, "\n");
  }
  if (!got) throw geoyolo::Error("no password given (--password-file, $GEOYOLO_PASSWORD or standard input)");
  return line;
}

std::string password(const Options& o, const char* file_key, const char* env, const std::string& prompt) {
  const std::string file = o.get(file_key);
  if (!file.empty()) {
    std::ifstream in(file);
    std::string line;
    if (!in || !std::getline(in, line)) throw geoyolo::Error("cannot read a password from " + file);
    return line;
  }
  if (const char* v = std::getenv(env)) return v;
  return readLineHidden(prompt);
}

/// The caller's session: a token, or --user with a password (ended after the command).
struct Caller {
  ga::Session session;
  bool temporary = false;
};

Caller caller(ga::Archive& a, const Options& o) {
  std::string token = o.get("--token-file").empty() ? "" : [&] {
    std::ifstream in(o.get("--token-file"));
    std::string t;
    if (!in || !std::getline(in, t)) throw geoyolo::Error("cannot read a session token from " + o.get("--token-file"));
    return t;
  }();
  if (token.empty() && !o.get("--user").empty()) {
    return {a.accounts().login(o.get("--user"), password(o, "--password-file", "GEOYOLO_PASSWORD", "password: ")), true};
  }
  if (token.empty()) {
    if (const char* v = std::getenv("GEOYOLO_ARCHIVE_TOKEN")) token = v;
  }
  if (token.empty()) throw ga::AccessDenied("not logged in: --user NAME, --token-file F or $GEOYOLO_ARCHIVE_TOKEN");
  return {a.accounts().authenticate(token), false};
}

int64_t number(const std::string& s, const char* what) {
  try {
    size_t used = 0;
    const long long v = std::stoll(s, &used);
    if (used == s.size()) return v;
  } catch (const std::exception&) {
  }
  throw Usage(std::string(what) + " must be a number, not '" + s.substr(0, 40) + "'");
}

double real(const std::string& s, const char* what) {
  try {
    size_t used = 0;
    const double v = std::stod(s, &used);
    if (used == s.size() && std::isfinite(v)) return v;
  } catch (const std::exception&) {
  }
  throw Usage(std::string(what) + " must be a finite number, not '" + s.substr(0, 40) + "'");
}

const std::string& arg(const Options& o, size_t i, const char* what) {
  if (o.positional.size() <= i) throw Usage(o.command + " needs " + what);
  return o.positional[i];
}

void printRun(const ga::RunRecord& r) {
  char ate[32] = "   -    ";
  if (r.ate_m) std::snprintf(ate, sizeof ate, "%.4f m", *r.ate_m);
  std::printf("%6lld  %-9s  %s  %-10s  %-14s  %s  %s%s\n", static_cast<long long>(r.id), r.status.c_str(),
              ga::formatUtc(r.started_ms).c_str(), r.start.mode.c_str(), r.account.c_str(), ate,
              r.start.dataset.c_str(), r.trashed ? "  (trash)" : "");
}

void output(const Options& o, const std::string& text) {
  if (o.get("--out").empty()) {
    std::fwrite(text.data(), 1, text.size(), stdout);
  } else {
    geoyolo::io::writeFileAtomically(o.get("--out"), text);
    std::fprintf(stderr, "wrote %s\n", o.get("--out").c_str());
  }
}

int runCommand(ga::Archive& a, const Options& o) {
  const std::string& c = o.command;
  if (c == "register" || c == "login") {
    const std::string user = o.get("--user");
    if (user.empty()) throw Usage(c + " needs --user NAME");
    const std::string pw = password(o, "--password-file", "GEOYOLO_PASSWORD", "password: ");
    const ga::Session s = c == "register" ? a.accounts().registerAccount(user, pw) : a.accounts().login(user, pw);
    std::fprintf(stderr, "%s: %s, %s, session until %s\n", c == "register" ? "registered" : "logged in",
                 s.account.c_str(), ga::roleName(s.role).c_str(), ga::formatUtc(s.expires_ms).c_str());
    std::printf("%s\n", s.token.c_str());
    return 0;
  }
  Caller who = caller(a, o);
  const ga::Session& s = who.session;
  struct EndTemporary {
    ga::Archive& a;
    Caller& w;
    ~EndTemporary() {
      try {
        if (w.temporary) a.accounts().logout(w.session.token);
      } catch (...) {
      }
    }
  } end_temporary{a, who};
  ga::Catalogue& cat = a.catalogue();
  if (c == "logout") {
    a.accounts().logout(s.token);
    who.temporary = false;
  } else if (c == "whoami") {
    std::printf("%s (%s), session until %s\n", s.account.c_str(), ga::roleName(s.role).c_str(),
                ga::formatUtc(s.expires_ms).c_str());
  } else if (c == "passwd") {
    const std::string old_pw = password(o, "--password-file", "GEOYOLO_PASSWORD", "current password: ");
    a.accounts().changePassword(s, old_pw, password(o, "--new-password-file", "GEOYOLO_NEW_PASSWORD", "new password: "));
  } else if (c == "account") {
    const std::string& what = arg(o, 0, "list | add | disable | enable | reset | role");
    if (what == "list") {
      for (const ga::AccountInfo& i : a.accounts().list(s)) {
        std::printf("%4lld  %-24s  %-13s  %s%s\n", static_cast<long long>(i.id), i.name.c_str(),
                    ga::roleName(i.role).c_str(), i.disabled ? "disabled" : "active",
                    i.failed_logins ? ("  " + std::to_string(i.failed_logins) + " failed logins").c_str() : "");
      }
    } else if (what == "add") {
      a.accounts().createAccount(s, arg(o, 1, "a name"),
                                 password(o, "--new-password-file", "GEOYOLO_NEW_PASSWORD", "password for the account: "),
                                 ga::parseRole(o.get("--role", "viewer")));
    } else if (what == "disable" || what == "enable") {
      a.accounts().setDisabled(s, arg(o, 1, "a name"), what == "disable");
    } else if (what == "reset") {
      a.accounts().resetPassword(s, arg(o, 1, "a name"),
                                 password(o, "--new-password-file", "GEOYOLO_NEW_PASSWORD", "new password: "));
    } else if (what == "role") {
      a.accounts().setRole(s, arg(o, 1, "a name"), ga::parseRole(arg(o, 2, "a role")));
    } else {
      throw Usage("account " + what + ": list | add | disable | enable | reset | role");
    }
  } else if (c == "run-start") {
    for (const char* k : {"--dataset", "--config", "--mode", "--out"}) {
      if (o.get(k).empty()) throw Usage(std::string("run-start needs ") + k);
    }
    std::printf("%lld\n", static_cast<long long>(cat.startRun(
                              s, {o.get("--dataset"), o.get("--config"), o.get("--model"), o.get("--mode"),
                                  o.get("--out"), o.get("--comment")})));
  } else if (c == "run-end") {
    std::optional<double> ate;
    if (!o.get("--ate").empty()) ate = real(o.get("--ate"), "--ate");
    cat.finishRun(s, number(arg(o, 0, "a run id"), "the run id"), o.get("--status", "completed"), ate);
  } else if (c == "list") {
    for (const ga::RunRecord& r : cat.listRuns(s, o.all)) printRun(r);
  } else if (c == "show") {
    const ga::RunRecord r = cat.run(s, number(arg(o, 0, "a run id"), "the run id"));
    printRun(r);
    std::printf("  config %s\n  model  %s\n  output %s%s\n", r.start.config.c_str(), r.start.model.c_str(),
                r.start.output_dir.c_str(), r.trashed ? ("  (in the trash: " + r.trash_dir + ")").c_str() : "");
    for (const ga::OutputFile& f : r.outputs) {
      std::printf("  %12lld  %s  %s\n", static_cast<long long>(f.size_bytes), f.sha256.c_str(), f.path.c_str());
    }
  } else if (c == "export") {
    output(o, cat.exportRun(s, number(arg(o, 0, "a run id"), "the run id")));
  } else if (c == "delete") {
    cat.deleteRun(s, number(arg(o, 0, "a run id"), "the run id"));
  } else if (c == "trash-empty") {
    std::printf("%d items removed\n", cat.emptyTrash(s));
  } else if (c == "map-add") {
    const int64_t run = o.get("--run").empty() ? 0 : number(o.get("--run"), "--run");
    std::printf("%lld\n", static_cast<long long>(cat.registerMap(s, arg(o, 0, "a map file"), run,
                                                                 o.get("--action", "save"), o.get("--comment"))));
  } else if (c == "map-open") {
    std::printf("%lld\n", static_cast<long long>(cat.openMap(s, arg(o, 0, "a map file or folder"))));
  } else if (c == "maps") {
    for (const ga::MapRecord& m : cat.listMaps(s, o.all)) {
      std::printf("%6lld  %s  %-14s  %12lld  %s%s\n", static_cast<long long>(m.id), ga::formatUtc(m.created_ms).c_str(),
                  m.account.c_str(), static_cast<long long>(m.size_bytes), m.path.c_str(), m.trashed ? "  (trash)" : "");
    }
  } else if (c == "map-delete") {
    cat.deleteMap(s, number(arg(o, 0, "a map id"), "the map id"));
  } else if (c == "measure") {
    std::printf("%lld\n", static_cast<long long>(cat.recordMeasurement(
                              s, number(arg(o, 0, "a map id"), "the map id"), o.get("--kind", "distance"),
                              real(o.get("--value", "0"), "--value"), o.get("--points"), o.get("--comment"))));
  } else if (c == "audit") {
    ga::AuditFilter f;
    if (!o.get("--since").empty()) f.since_ms = ga::parseUtc(o.get("--since"));
    if (!o.get("--until").empty()) f.until_ms = ga::parseUtc(o.get("--until"));
    f.account = o.get("--account");
    f.action = o.get("--action");
    f.level = o.get("--level");
    const std::vector<ga::AuditEntry> entries = a.auditFor(s, f);
    if (o.csv || !o.get("--out").empty()) {
      output(o, ga::AuditLog::toCsv(entries));
    } else {
      for (const ga::AuditEntry& e : entries) {
        std::printf("%s  %-7s  %-9s  %-22s  %-14s  %s  %s\n", ga::formatUtc(e.time_ms).c_str(), e.level.c_str(),
                    e.component.c_str(), e.action.c_str(), e.account.c_str(), e.object.c_str(), e.detail.c_str());
      }
    }
  } else {
    throw Usage("unknown command '" + c + "'");
  }
  return 0;
}

Options parse(int argc, char** argv) {
  Options o;
  static const std::vector<std::string> with_value = {
      "--user", "--password-file", "--new-password-file", "--token-file", "--role", "--dataset", "--config", "--model",
      "--mode", "--out", "--comment", "--status", "--ate", "--run", "--action", "--kind", "--value", "--points",
      "--since", "--until", "--account", "--level"};
  for (geoyolo::cli::Args args(argc, argv); args.next();) {
    const std::string& a = args.current();
    if (args.help()) throw Usage("");
    if (a == "--all") {
      o.all = true;
    } else if (a == "--csv") {
      o.csv = true;
    } else if (a == "--password" || a == "--new-password") {
      throw Usage(a + " is not accepted: a password on the command line is visible to every user of the machine; "
                      "use --password-file, $GEOYOLO_PASSWORD or standard input");
    } else if (std::find(with_value.begin(), with_value.end(), a) != with_value.end()) {
      o.values[a] = args.value();
    } else if (a.rfind("--", 0) == 0) {
      throw Usage("unknown option " + a);
    } else if (o.dir.empty()) {
      o.dir = a;
    } else if (o.command.empty()) {
      o.command = a;
    } else {
      o.positional.push_back(a);
    }
  }
  if (o.dir.empty() || o.command.empty()) throw Usage("an archive folder and a command are needed");
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  Options o;
  try {
    o = parse(argc, argv);
  } catch (const Usage& e) {
    const bool help = std::string(e.what()).empty();
    if (!help) std::fprintf(stderr, "geoyolo_archive: %s\n", e.what());
    std::fprintf(help ? stdout : stderr, "%s", kUsage);
    return help ? 0 : 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_archive: error: %s\n", e.what());
    return 2;
  }
  try {
    ga::Archive archive(ga::loadArchiveConfig(o.dir));
    return runCommand(archive, o);
  } catch (const Usage& e) {
    std::fprintf(stderr, "geoyolo_archive: %s\n", e.what());
    return 2;
  } catch (const ga::AccessDenied& e) {
    std::fprintf(stderr, "geoyolo_archive: refused: %s\n", e.what());
    return 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_archive: error: %s\n", e.what());
    return 1;
  }
}
