// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <string>

#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/io/camera_config.h"
#include "geoyolo_slam/mapping/local_mapper.h"
#include "geoyolo_slam/mapping/loop_detector.h"
#include "geoyolo_slam/tracking/tracker.h"

namespace geoyolo::system {

/// Every parameter of a run, loaded from one YAML (config/<dataset>.yaml):
/// `camera`, `depth`, `dataset` (camera::CameraConfig) plus `orb`, `tracking`
/// and `mapping`. Keys left out keep the defaults of the structs.
struct SlamConfig {
  camera::CameraConfig camera;
  features::OrbParams orb;
  tracking::TrackingParams tracking;
  mapping::LocalMappingParams mapping;
  mapping::LoopParams loop;  ///< `loop` section (needs a vocabulary)
  /// `place.vocabulary`, resolved: the ORB vocabulary file for place
  /// recognition, or "" for none (relocalization then tries the recent
  /// keyframes only). See resolveVocabulary.
  std::string vocabulary;
  /// Why there is none when `place.vocabulary` is `default` and no file was
  /// found (for a warning); "" otherwise.
  std::string vocabulary_note;
};

/// The vocabulary a `place.vocabulary` setting names:
///   default  the GEOYOLO_VOCABULARY environment variable when set, else the
///            vocabulary the build trains from ../shared/data
///            (docs/loop_closing.md); "" with `note` set when that file does not exist;
///   none     "";
///   a path   that file, relative to `config_dir` unless absolute (it must exist).
/// Throws geoyolo::Error when a named file does not exist.
std::string resolveVocabulary(const std::string& setting, const std::string& config_dir, std::string* note = nullptr);
/// Where the build puts the vocabulary it trains ("" when it had no data).
std::string builtVocabularyPath();

/// Throws geoyolo::Error naming file and key on a bad value.
SlamConfig loadSlamConfig(const std::string& yaml_path);

}  // namespace geoyolo::system
