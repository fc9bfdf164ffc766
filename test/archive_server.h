// SPDX-License-Identifier: GPL-3.0-or-later
// A throwaway MariaDB server for the archive's tests: Debian's mariadbd on a
// free port with its own data folder, started once per test program and
// stopped (the folder removed) at exit.
#pragma once

#include <memory>
#include <string>

#include "geoyolo_slam/archive/database.h"

namespace geoyolo::test {

class MariaDbServer {
 public:
  /// The running server, started on the first call; nullptr (and `why`
  /// set) when mariadbd is not installed or does not start.
  static MariaDbServer* get(std::string& why);
  ~MariaDbServer();

  /// A new empty database and the address of a non-root account that owns
  /// it (password-protected, as a shared server would have).
  archive::ServerAddress freshDatabase();
  const std::string& dataDir() const { return data_dir_; }

 private:
  MariaDbServer() = default;
  bool start(std::string& why);

  std::string data_dir_;
  int port_ = 0;
  int pid_ = 0;
  int databases_ = 0;
};

}  // namespace geoyolo::test
