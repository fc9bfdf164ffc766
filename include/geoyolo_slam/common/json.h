// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

namespace geoyolo {

/// Escapes a string for a JSON string literal (quotes, backslashes, control characters).
inline std::string jsonEscape(const std::string& s) {
  std::string out;
  out.reserve(s.size());
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      out += ' ';
    } else {
      out += c;
    }
  }
  return out;
}

}  // namespace geoyolo
