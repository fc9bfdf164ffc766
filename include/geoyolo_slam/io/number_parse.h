// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdlib>
#include <string>

namespace geoyolo::io {

/// Parses the whole of `token` as a decimal number (strtod: "nan" and "inf"
/// parse too, callers reject them). False for "", "15x83", "1.5.2" and hex
/// ("0x5"): operator>> read "15x8339820.44382" as 15 and went on with a
/// wrong timestamp.
inline bool parseWholeNumber(const std::string& token, double& value) {
  if (token.empty() || token.find_first_of("xX") != std::string::npos) return false;
  char* end = nullptr;
  value = std::strtod(token.c_str(), &end);
  return end != token.c_str() && *end == '\0';
}

}  // namespace geoyolo::io
