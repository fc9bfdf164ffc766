// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::cli {

/// Walks a command line for the tools' hand-written option loops:
///
///   for (cli::Args args(argc, argv); args.next();) {
///     const std::string& a = args.current();
///     if (args.help()) ... else if (a == "--out") out = args.value(); ...
///   }
class Args {
 public:
  Args(int argc, char** argv) : argc_(argc), argv_(argv) {}
  /// Moves to the next argument; false after the last one.
  bool next() {
    if (++i_ >= argc_) return false;
    current_ = argv_[i_];
    return true;
  }
  const std::string& current() const { return current_; }
  bool help() const { return current_ == "-h" || current_ == "--help"; }
  /// The current option's value (the next argument); throws geoyolo::Error
  /// "<option> needs a value" when there is none.
  std::string value() {
    if (i_ + 1 >= argc_) throw Error(current_ + " needs a value");
    return argv_[++i_];
  }

 private:
  int argc_;
  char** argv_;
  int i_ = 0;
  std::string current_;
};

}  // namespace geoyolo::cli
