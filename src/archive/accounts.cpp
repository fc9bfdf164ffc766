// SPDX-License-Identifier: GPL-3.0-or-later
// Accounts, roles and sessions; Argon2id from libsodium.
#include "geoyolo_slam/archive/accounts.h"

#include <sodium.h>

#include <algorithm>

namespace geoyolo::archive {

std::string roleName(Role role) {
  switch (role) {
    case Role::Viewer:
      return "viewer";
    case Role::Operator:
      return "operator";
    case Role::Administrator:
      return "administrator";
  }
  return "viewer";
}

Role parseRole(const std::string& name) {
  if (name == "viewer") return Role::Viewer;
  if (name == "operator") return Role::Operator;
  if (name == "administrator" || name == "admin") return Role::Administrator;
  throw Error("unknown role '" + name.substr(0, 40) + "' (viewer | operator | administrator)");
}

Role requiredRole(Permission p) {
  switch (p) {
    case Permission::OpenMap:
    case Permission::Measure:
    case Permission::ViewRuns:
      return Role::Viewer;
    case Permission::StartRun:
    case Permission::SaveMap:
    case Permission::ImportMap:
    case Permission::ExportMap:
    case Permission::ConvertMap:
      return Role::Operator;
    default:
      return Role::Administrator;
  }
}

std::string permissionName(Permission p) {
  static const char* names[] = {"open a map", "measure",   "view runs",    "start a run",   "save a map",
                                "import a map", "export a map", "convert a map", "delete a run", "delete a map",
                                "empty the trash", "manage accounts", "view the audit log"};
  return names[static_cast<int>(p)];
}

namespace {

std::string hex(const unsigned char* data, size_t n) {
  std::string s(2 * n, '0');
  sodium_bin2hex(s.data(), s.size() + 1, data, n);
  return s;
}

/// Tokens are kept hashed: a copy of the database does not log anyone in.
std::string tokenHash(const std::string& token) {
  unsigned char h[32];
  crypto_generichash(h, sizeof h, reinterpret_cast<const unsigned char*>(token.data()), token.size(), nullptr, 0);
  return hex(h, sizeof h);
}

AccountInfo infoOf(const Row& r) {
  return {r.integer(0), r.text(1), static_cast<Role>(std::clamp<int64_t>(r.integer(2), 0, 2)), r.integer(3) != 0,
          static_cast<int>(r.integer(4)), r.integer(5), r.integer(6)};
}

int roleCode(Role r) { return static_cast<int>(r); }

}  // namespace

Accounts::Accounts(Database& db, AuditLog& audit, AccountPolicy policy, Clock clock)
    : db_(db), audit_(audit), policy_(policy), clock_(std::move(clock)) {
  if (sodium_init() < 0) throw Error("archive: libsodium failed to initialise");
  policy_.hash_ops = std::max<unsigned long long>(policy_.hash_ops, crypto_pwhash_OPSLIMIT_MIN);
  policy_.hash_memory_bytes = std::max<size_t>(policy_.hash_memory_bytes, crypto_pwhash_MEMLIMIT_MIN);
  unsigned char random[16];
  randombytes_buf(random, sizeof random);
  dummy_hash_ = hash(hex(random, sizeof random));
}

std::string Accounts::hash(const std::string& password) const {
  char out[crypto_pwhash_STRBYTES];
  if (crypto_pwhash_str(out, password.data(), password.size(), policy_.hash_ops, policy_.hash_memory_bytes) != 0) {
    throw Error("archive: Argon2id hashing ran out of memory");
  }
  return out;
}

void Accounts::refuse(const std::string& action, const std::string& account, const std::string& object,
                      const std::string& message) {
  audit_.warning("accounts", action, account, object, message);
  throw AccessDenied(message);
}

void Accounts::checkName(const std::string& name, const std::string& action) {
  if (name.empty() || name.size() > policy_.max_name_chars) {
    refuse(action, name, name,
           "an account name must have 1 to " + std::to_string(policy_.max_name_chars) + " characters (this one has " +
               std::to_string(name.size()) + ")");
  }
  // Printable, no spaces at the ends: a name must read the same in the log.
  for (unsigned char c : name) {
    if (c < 0x20 || c == 0x7f) refuse(action, name, name, "an account name may not hold control characters");
  }
  if (name.front() == ' ' || name.back() == ' ') refuse(action, name, name, "an account name may not start or end with a space");
}

void Accounts::checkPassword(const std::string& password, const std::string& account, const std::string& action) {
  if (password.size() < policy_.min_password_chars || password.size() > policy_.max_password_chars) {
    refuse(action, account, account,
           "a password must have " + std::to_string(policy_.min_password_chars) + " to " +
               std::to_string(policy_.max_password_chars) + " characters");
  }
}

size_t Accounts::accountCount() const {
  const std::vector<Row> r = db_.query("SELECT COUNT(*) FROM accounts");
  return r.empty() ? 0 : static_cast<size_t>(r[0].integer(0));
}

AccountInfo Accounts::find(const std::string& name) const {
  const std::vector<Row> r = db_.query(
      "SELECT id, name, role, disabled, failed_logins, locked_until_ms, created_ms FROM accounts WHERE name = ?", {name});
  return r.empty() ? AccountInfo{} : infoOf(r[0]);
}

int64_t Accounts::insertAccount(const std::string& name, const std::string& password, Role role) {
  const int64_t now = clock_();
  return db_.insert(
      "INSERT INTO accounts (name, password_hash, role, created_ms, password_changed_ms) VALUES (?, ?, ?, ?, ?)",
      {name, hash(password), int64_t{roleCode(role)}, now, now});
}

Session Accounts::openSession(int64_t account_id, const std::string& name, Role role) {
  unsigned char random[32];
  randombytes_buf(random, sizeof random);
  Session s{account_id, name, role, hex(random, sizeof random), clock_() + policy_.session_ms};
  db_.insert("INSERT INTO sessions (token_hash, account_id, created_ms, expires_ms) VALUES (?, ?, ?, ?)",
             {tokenHash(s.token), account_id, clock_(), s.expires_ms});
  return s;
}

Session Accounts::registerAccount(const std::string& name, const std::string& password) {
  checkName(name, "register_refused");
  checkPassword(password, name, "register_refused");
  Role role = Role::Viewer;
  int64_t id = 0;
  std::string refusal;
  {
    // The count and the insert in one write transaction: of two first
    // registrations at once, one becomes the administrator. A refusal is
    // recorded after it, so that the rollback does not take its audit line.
    Transaction tx(db_);
    const bool first =
        db_.query("SELECT COUNT(*) FROM accounts" + db_.dialect().for_update)[0].integer(0) == 0;
    if (!first && !policy_.open_registration) {
      refusal = "registration is closed: an administrator creates accounts";
    } else if (find(name).id != 0) {
      refusal = "the account name '" + name + "' is taken";
    } else {
      role = first ? Role::Administrator : Role::Viewer;
      id = insertAccount(name, password, role);
      tx.commit();
    }
  }
  if (!refusal.empty()) refuse("register_refused", name, name, refusal);
  audit_.info("accounts", "register", name, name, "role " + roleName(role));
  Session s = openSession(id, name, role);
  audit_.info("accounts", "login", name, name, "after registration");
  return s;
}

Session Accounts::login(const std::string& name, const std::string& password) {
  if (name.empty() || name.size() > policy_.max_name_chars) {
    refuse("login_failed", name, name, "wrong account name or password");
  }
  const std::vector<Row> r = db_.query(
      "SELECT id, name, role, disabled, failed_logins, locked_until_ms, created_ms, password_hash FROM accounts "
      "WHERE name = ?",
      {name});
  if (r.empty()) {
    // The same Argon2id work as for a known name: timing does not tell which names exist.
    const std::string guess = password.substr(0, policy_.max_password_chars);
    const int never_matches = crypto_pwhash_str_verify(dummy_hash_.c_str(), guess.data(), guess.size());
    (void)never_matches;
    refuse("login_failed", name, name, "wrong account name or password");
  }
  const AccountInfo a = infoOf(r[0]);
  const std::string stored = r[0].text(7);
  const int64_t now = clock_();
  if (a.disabled) refuse("login_failed", name, name, "the account '" + name + "' is disabled");
  if (a.locked_until_ms > now) {
    refuse("login_failed", name, name,
           "the account '" + name + "' is locked for " + std::to_string((a.locked_until_ms - now + 999) / 1000) +
               " s after " + std::to_string(a.failed_logins) + " wrong passwords");
  }
  const bool ok = password.size() <= policy_.max_password_chars &&
                  crypto_pwhash_str_verify(stored.c_str(), password.data(), password.size()) == 0;
  if (!ok) {
    const int failures = a.failed_logins + 1;
    int64_t locked_until = 0;
    if (failures >= policy_.failures_before_lock) {
      // 30 s, 60 s, 120 s, ...: each wrong password past the limit doubles the wait.
      const int doublings = std::min(failures - policy_.failures_before_lock, 20);
      locked_until = now + std::min(policy_.max_lock_ms, policy_.first_lock_ms << doublings);
    }
    db_.execute("UPDATE accounts SET failed_logins = ?, locked_until_ms = ? WHERE id = ?",
                {int64_t{failures}, locked_until, a.id});
    refuse("login_failed", name, name,
           locked_until ? "wrong account name or password; the account is locked for " +
                              std::to_string((locked_until - now) / 1000) + " s"
                        : "wrong account name or password");
  }
  if (crypto_pwhash_str_needs_rehash(stored.c_str(), policy_.hash_ops, policy_.hash_memory_bytes) != 0) {
    db_.execute("UPDATE accounts SET password_hash = ? WHERE id = ?", {hash(password), a.id});
  }
  db_.execute("UPDATE accounts SET failed_logins = 0, locked_until_ms = 0 WHERE id = ?", {a.id});
  Session s = openSession(a.id, a.name, a.role);
  audit_.info("accounts", "login", name, name);
  return s;
}

void Accounts::logout(const std::string& token) {
  const Session s = authenticate(token);
  db_.execute("UPDATE sessions SET ended_ms = ? WHERE token_hash = ?", {clock_(), tokenHash(token)});
  audit_.info("accounts", "logout", s.account, s.account);
}

Session Accounts::authenticate(const std::string& token) {
  const std::vector<Row> r = db_.query(
      "SELECT a.id, a.name, a.role, a.disabled, s.expires_ms, s.ended_ms FROM sessions s JOIN accounts a ON "
      "a.id = s.account_id WHERE s.token_hash = ?",
      {tokenHash(token)});
  if (r.empty()) refuse("session_refused", "", "", "not logged in (unknown session token)");
  const std::string name = r[0].text(1);
  if (!r[0].isNull(5)) refuse("session_refused", name, name, "the session has ended: log in again");
  if (r[0].integer(4) <= clock_()) refuse("session_refused", name, name, "the session has expired: log in again");
  if (r[0].integer(3) != 0) refuse("session_refused", name, name, "the account '" + name + "' is disabled");
  return {r[0].integer(0), name, static_cast<Role>(std::clamp<int64_t>(r[0].integer(2), 0, 2)), token, r[0].integer(4)};
}

void Accounts::require(const Session& s, Permission p, const std::string& object) {
  if (roleCode(s.role) >= roleCode(requiredRole(p))) return;
  refuse("permission_denied", s.account, object,
         "'" + s.account + "' is " + roleName(s.role) + ": only " +
             (requiredRole(p) == Role::Operator ? "operators and administrators" : "administrators") + " may " +
             permissionName(p));
}

void Accounts::changePassword(const Session& s, const std::string& old_password, const std::string& new_password) {
  const std::vector<Row> r = db_.query("SELECT password_hash FROM accounts WHERE id = ?", {s.account_id});
  const std::string stored = r.empty() ? dummy_hash_ : r[0].text(0);
  if (crypto_pwhash_str_verify(stored.c_str(), old_password.data(), old_password.size()) != 0) {
    refuse("password_change_refused", s.account, s.account, "the current password is wrong");
  }
  checkPassword(new_password, s.account, "password_change_refused");
  db_.execute("UPDATE accounts SET password_hash = ?, password_changed_ms = ? WHERE id = ?",
              {hash(new_password), clock_(), s.account_id});
  audit_.info("accounts", "password_change", s.account, s.account);
}

void Accounts::createAccount(const Session& admin, const std::string& name, const std::string& password, Role role) {
  require(admin, Permission::ManageAccounts, name);
  checkName(name, "account_create_refused");
  checkPassword(password, name, "account_create_refused");
  if (find(name).id != 0) refuse("account_create_refused", admin.account, name, "the account name '" + name + "' is taken");
  insertAccount(name, password, role);
  audit_.info("accounts", "account_create", admin.account, name, "role " + roleName(role));
}

void Accounts::endSessions(int64_t account_id) {
  db_.execute("UPDATE sessions SET ended_ms = ? WHERE account_id = ? AND ended_ms IS NULL", {clock_(), account_id});
}

void Accounts::setDisabled(const Session& admin, const std::string& name, bool disabled) {
  require(admin, Permission::ManageAccounts, name);
  const AccountInfo a = find(name);
  if (a.id == 0) refuse("account_change_refused", admin.account, name, "no account '" + name + "'");
  if (disabled && a.id == admin.account_id) {
    refuse("account_change_refused", admin.account, name, "an administrator cannot disable their own account");
  }
  db_.execute("UPDATE accounts SET disabled = ? WHERE id = ?", {int64_t{disabled ? 1 : 0}, a.id});
  if (disabled) endSessions(a.id);
  audit_.info("accounts", disabled ? "account_disable" : "account_enable", admin.account, name);
}

void Accounts::resetPassword(const Session& admin, const std::string& name, const std::string& password) {
  require(admin, Permission::ManageAccounts, name);
  const AccountInfo a = find(name);
  if (a.id == 0) refuse("account_change_refused", admin.account, name, "no account '" + name + "'");
  checkPassword(password, name, "account_change_refused");
  db_.execute(
      "UPDATE accounts SET password_hash = ?, password_changed_ms = ?, failed_logins = 0, locked_until_ms = 0 "
      "WHERE id = ?",
      {hash(password), clock_(), a.id});
  endSessions(a.id);
  audit_.info("accounts", "password_reset", admin.account, name);
}

void Accounts::setRole(const Session& admin, const std::string& name, Role role) {
  require(admin, Permission::ManageAccounts, name);
  const AccountInfo a = find(name);
  if (a.id == 0) refuse("account_change_refused", admin.account, name, "no account '" + name + "'");
  if (a.id == admin.account_id && role != Role::Administrator) {
    refuse("account_change_refused", admin.account, name, "an administrator cannot demote their own account");
  }
  db_.execute("UPDATE accounts SET role = ? WHERE id = ?", {int64_t{roleCode(role)}, a.id});
  audit_.info("accounts", "role_change", admin.account, name, roleName(a.role) + " -> " + roleName(role));
}

std::vector<AccountInfo> Accounts::list(const Session& admin) {
  require(admin, Permission::ManageAccounts, "accounts");
  std::vector<AccountInfo> out;
  for (const Row& r : db_.query("SELECT id, name, role, disabled, failed_logins, locked_until_ms, created_ms FROM "
                                "accounts ORDER BY id")) {
    out.push_back(infoOf(r));
  }
  return out;
}

}  // namespace geoyolo::archive
