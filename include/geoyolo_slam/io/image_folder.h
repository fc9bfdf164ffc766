// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>
#include <vector>

namespace geoyolo::io {

/// The colour images of a folder, in name order: a TUM / Bonn folder's rgb/
/// or a folder of .png / .jpg files. Throws geoyolo::Error naming the folder
/// when it is none or holds no image.
std::vector<std::string> colourImagesOf(const std::string& dir);

/// Resident memory of this process now (from /proc/self/statm), in bytes;
/// 0 where it cannot be read.
size_t residentBytes();

}  // namespace geoyolo::io
