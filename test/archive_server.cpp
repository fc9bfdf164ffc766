// SPDX-License-Identifier: GPL-3.0-or-later
#include "archive_server.h"

#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <thread>
#include <vector>

extern char** environ;

namespace geoyolo::test {

namespace fs = std::filesystem;

namespace {

int freePort() {
  const int s = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  a.sin_port = 0;
  socklen_t n = sizeof a;
  int port = 0;
  if (::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0 &&
      ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &n) == 0) {
    port = ntohs(a.sin_port);
  }
  ::close(s);
  return port;
}

std::string findProgram(const std::vector<std::string>& names) {
  for (const std::string& n : names) {
    for (const char* dir : {"/usr/sbin", "/usr/bin", "/usr/local/sbin", "/usr/local/bin"}) {
      const fs::path p = fs::path(dir) / n;
      if (fs::exists(p)) return p.string();
    }
  }
  return "";
}

/// root@localhost, over the server's Unix socket (the only way it may log in).
archive::ServerAddress rootAddress(const std::string& socket) {
  archive::ServerAddress a;
  a.host = "localhost";
  a.unix_socket = socket;
  a.user = "root";
  a.database = "mysql";
  return a;
}

std::unique_ptr<MariaDbServer> g_server;
bool g_tried = false;
std::string g_why;

}  // namespace

MariaDbServer* MariaDbServer::get(std::string& why) {
  if (!g_tried) {
    g_tried = true;
    std::unique_ptr<MariaDbServer> s(new MariaDbServer());
    if (s->start(g_why)) g_server = std::move(s);
  }
  why = g_why;
  return g_server.get();
}

bool MariaDbServer::start(std::string& why) {
  const std::string install = findProgram({"mariadb-install-db", "mysql_install_db"});
  const std::string server = findProgram({"mariadbd", "mysqld"});
  if (install.empty() || server.empty()) {
    why = "mariadb-server is not installed (apt-get install -y mariadb-server)";
    return false;
  }
  data_dir_ = (fs::temp_directory_path() / ("geoyolo_mariadb_" + std::to_string(::getpid()))).string();
  fs::remove_all(data_dir_);
  fs::create_directories(data_dir_ + "/data");
  const std::string log = data_dir_ + "/install.log";
  const std::string cmd = install + " --no-defaults --datadir=" + data_dir_ + "/data --user=" +
                          (::geteuid() == 0 ? "root" : std::string(std::getenv("USER") ? std::getenv("USER") : "")) +
                          " --auth-root-authentication-method=normal --skip-test-db > " + log + " 2>&1";
  if (std::system(cmd.c_str()) != 0) {
    why = "mariadb-install-db failed (log: " + log + ")";
    return false;
  }
  port_ = freePort();
  std::vector<std::string> args = {server,
                                   "--no-defaults",
                                   "--datadir=" + data_dir_ + "/data",
                                   "--port=" + std::to_string(port_),
                                   "--bind-address=127.0.0.1",
                                   "--socket=" + data_dir_ + "/mysqld.sock",
                                   "--pid-file=" + data_dir_ + "/mysqld.pid",
                                   "--log-error=" + data_dir_ + "/error.log",
                                   "--innodb-buffer-pool-size=32M",
                                   "--innodb-log-file-size=16M",
                                   "--innodb-flush-log-at-trx-commit=2",  // a test server: fast over durable
                                   "--skip-name-resolve",
                                   "--skip-log-bin"};
  if (::geteuid() == 0) args.push_back("--user=root");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  pid_t pid = 0;
  if (posix_spawn(&pid, server.c_str(), nullptr, nullptr, argv.data(), environ) != 0) {
    why = "cannot start " + server;
    return false;
  }
  pid_ = pid;
  for (int i = 0; i < 300; ++i) {  // 30 s
    try {
      archive::openMariaDb(rootAddress(data_dir_ + "/mysqld.sock"));
      return true;
    } catch (const std::exception& e) {
      why = e.what();
    }
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      pid_ = 0;
      why = "mariadbd exited at start (log: " + data_dir_ + "/error.log)";
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  why = "mariadbd did not answer in 30 s: " + why;
  return false;
}

MariaDbServer::~MariaDbServer() {
  if (pid_ > 0) {
    ::kill(pid_, SIGTERM);
    int status = 0;
    for (int i = 0; i < 200 && ::waitpid(pid_, &status, WNOHANG) == 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, &status, 0);
  }
  if (!data_dir_.empty()) fs::remove_all(data_dir_);
}

archive::ServerAddress MariaDbServer::freshDatabase() {
  auto root = archive::openMariaDb(rootAddress(data_dir_ + "/mysqld.sock"));
  const std::string db = "archive_test_" + std::to_string(++databases_);
  root->execute("CREATE DATABASE " + db + " CHARACTER SET utf8mb4");
  if (databases_ == 1) {
    root->execute("CREATE USER IF NOT EXISTS 'geoyolo'@'%' IDENTIFIED BY 'archive-test-db-pw'");
  }
  root->execute("GRANT ALL PRIVILEGES ON " + db + ".* TO 'geoyolo'@'%'");
  archive::ServerAddress a;
  a.host = "127.0.0.1";
  a.port = port_;
  a.database = db;
  a.user = "geoyolo";
  a.password = "archive-test-db-pw";
  return a;
}

}  // namespace geoyolo::test
