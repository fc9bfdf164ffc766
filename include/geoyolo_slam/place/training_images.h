// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/place/vocabulary.h"

namespace geoyolo::place {

/// Every `step`-th colour image of each folder (io::colourImagesOf), folder
/// by folder, in name order: what a vocabulary is trained on.
std::vector<std::string> everyNthImage(const std::vector<std::string>& dirs, size_t step);

/// The ORB descriptors of each image (tracking's extractor with `orb`), one
/// N x 32 matrix per image, in order; `total` receives their sum. Throws
/// geoyolo::Error naming an image that cannot be read.
std::vector<cv::Mat> orbDescriptorsOf(const std::vector<std::string>& paths, const features::OrbParams& orb,
                                      size_t* total = nullptr);

/// The vocabulary's shape options of the command-line tools (--branching,
/// --levels, --seed, --iterations): true when `args`' current argument was
/// one of them, its value then read into `params`.
bool readVocabularyOption(cli::Args& args, VocabularyParams& params);

}  // namespace geoyolo::place
