// SPDX-License-Identifier: GPL-3.0-or-later
#include <string>

#include "geoyolo_slam/archive/database.h"

namespace geoyolo::archive {

int64_t Row::integer(size_t i) const {
  const Value& v = values_.at(i);
  if (const auto* n = std::get_if<int64_t>(&v)) return *n;
  if (const auto* d = std::get_if<double>(&v)) return static_cast<int64_t>(*d);
  if (std::holds_alternative<std::nullptr_t>(v)) return 0;
  const std::string& s = std::get<std::string>(v);
  size_t used = 0;
  try {
    const long long n = std::stoll(s, &used);
    if (used == s.size()) return n;
  } catch (const std::exception&) {
  }
  throw Error("archive: column " + std::to_string(i) + " is not an integer: '" + s.substr(0, 40) + "'");
}

double Row::real(size_t i) const {
  const Value& v = values_.at(i);
  if (const auto* d = std::get_if<double>(&v)) return *d;
  if (const auto* n = std::get_if<int64_t>(&v)) return static_cast<double>(*n);
  if (std::holds_alternative<std::nullptr_t>(v)) return 0.0;
  try {
    return std::stod(std::get<std::string>(v));
  } catch (const std::exception&) {
    throw Error("archive: column " + std::to_string(i) + " is not a number");
  }
}

std::string Row::text(size_t i) const {
  const Value& v = values_.at(i);
  if (const auto* s = std::get_if<std::string>(&v)) return *s;
  if (const auto* n = std::get_if<int64_t>(&v)) return std::to_string(*n);
  if (const auto* d = std::get_if<double>(&v)) return std::to_string(*d);
  return "";
}

}  // namespace geoyolo::archive
