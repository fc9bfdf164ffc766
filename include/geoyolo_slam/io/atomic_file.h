// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

namespace geoyolo::io {

/// Writes `content` to `path` so that a reader never sees a half-written file:
/// the bytes go to a temporary file in the same directory, are flushed to disk
/// and then renamed over `path` (rename is atomic on POSIX file systems). A
/// Ctrl-C during the write leaves either the old file or the new one.
/// Throws geoyolo::Error naming the path when the directory is not writable.
void writeFileAtomically(const std::string& path, const std::string& content);

/// Creates `dir` and its parents if needed; throws geoyolo::Error on failure.
void ensureDirectory(const std::string& dir);

/// ensureDirectory(), then proves that a file can be created in `dir` (a
/// probe file, removed at once): a run checks its output folder before the
/// first frame instead of failing after the last. Throws geoyolo::Error
/// naming the folder and the reason.
void ensureWritableDirectory(const std::string& dir);

}  // namespace geoyolo::io
