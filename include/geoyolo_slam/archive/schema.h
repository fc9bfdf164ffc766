// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include "geoyolo_slam/archive/database.h"

namespace geoyolo::archive {

/// The schema version this build writes. Version 1: accounts, sessions,
/// runs and their outputs, maps, measurements, the audit log.
constexpr int kSchemaVersion = 1;

/// Brings the database to kSchemaVersion, one migration per version, each in
/// its own transaction; a database already there is left as it is. Two
/// processes opening a new archive at once apply each migration once.
/// Throws geoyolo::Error for a database newer than this build.
void migrate(Database& db);

/// The version the database is at (0 for an empty one).
int schemaVersion(Database& db);

}  // namespace geoyolo::archive
