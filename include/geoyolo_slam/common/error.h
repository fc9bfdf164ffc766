// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <stdexcept>
#include <string>

namespace geoyolo {

/// Error raised at a boundary of the core library (bad file, bad parameter,
/// inconsistent input). The message always names the offending file, topic or
/// parameter so that a command-line tool can print it as a one-line error.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

}  // namespace geoyolo
