// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "geoyolo_slam/camera/camera_config.h"
#include "geoyolo_slam/features/feature_set.h"
#include "geoyolo_slam/mapping/replica_protocol.h"

/// Saved maps (docs/loop_closing.md, "Saved maps"): a MapSnapshot in a
/// versioned binary file.
///
/// Layout, little-endian: the magic "GYMAP\0\0\n", a uint32 version, a uint64
/// payload size, the payload, and the payload's 64-bit FNV-1a checksum. The
/// payload starts with the header below (what a map can only be used with:
/// the camera's intrinsics, the ORB pyramid and the vocabulary's checksum),
/// then the keyframes (features, pose, objects, associations), the graph
/// (spanning tree, culled keyframes, covisibility) and the points (position,
/// normal, range, descriptor, tracking counters, moving probability). The
/// keyframe database is not stored: it is rebuilt from the keyframes'
/// descriptors with the run's vocabulary (the one the checksum names gives
/// the same database).
namespace geoyolo::mapping {

constexpr uint32_t kMapFileVersion = 1;

struct MapFileHeader {
  int32_t width = 0, height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;
  std::array<double, 5> distortion{};
  int32_t orb_levels = 0;
  double orb_scale_factor = 0;
  uint64_t vocabulary_checksum = 0;  ///< 0: saved without a vocabulary
  double saved_at = 0;               ///< Unix time of the save
};

/// The header for a map made with this camera, pyramid and vocabulary (0: none).
MapFileHeader mapFileHeader(const camera::CameraConfig& camera, const features::ScaleInfo& scales,
                            uint64_t vocabulary_checksum);

/// Writes the file atomically (a reader never sees half a map; Ctrl-C leaves
/// the old file or the new one). Returns the file's size in bytes. Throws
/// geoyolo::Error naming the path when it cannot be written.
size_t saveMapFile(const std::string& path, const MapFileHeader& header, const MapSnapshot& snapshot);

struct MapFile {
  MapFileHeader header;
  MapSnapshot snapshot;
  size_t bytes = 0;
};
/// Reads a saved map. Throws geoyolo::Error naming the path when it is
/// missing, not a map file, of another version, truncated, has trailing
/// bytes or a checksum that does not match (a corrupt file).
MapFile loadMapFile(const std::string& path);

/// Throws geoyolo::Error naming `path` and both values when the map was
/// saved with another camera (size, intrinsics or distortion) or another ORB
/// pyramid: its features would not match this run's. Returns a note (empty
/// when none) when the vocabularies differ: the database is rebuilt with
/// this run's vocabulary, so that only changes which keyframes come first.
std::string checkMapFileCompatible(const MapFileHeader& saved, const MapFileHeader& current, const std::string& path);

}  // namespace geoyolo::mapping
