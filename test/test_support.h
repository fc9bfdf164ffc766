// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <gtest/gtest.h>

#include <string>

namespace geoyolo::test {

/// A fresh empty directory under the system temp dir, removed at exit.
std::string makeTempDir(const std::string& tag);

/// ../shared next to the repository (or $GEOYOLO_SHARED_DIR).
std::string sharedDir();
std::string configPath(const std::string& name);

/// True if `relative` exists under sharedDir(). When it does not, the test is
/// skipped with a message -- or fails when GEOYOLO_REQUIRE_SHARED=1 (CI sets
/// it, so real-data tests can never be skipped silently there).
bool haveShared(const std::string& relative);

void writeText(const std::string& path, const std::string& text);
/// The whole file as text ("" when it cannot be read).
std::string readText(const std::string& path);

}  // namespace geoyolo::test

#define GEOYOLO_REQUIRE_SHARED(rel)                                                  \
  do {                                                                               \
    if (!::geoyolo::test::haveShared(rel)) {                                         \
      if (std::getenv("GEOYOLO_REQUIRE_SHARED")) FAIL() << "missing shared data " << rel; \
      GTEST_SKIP() << "shared data not found: " << rel;                              \
    }                                                                                \
  } while (0)
