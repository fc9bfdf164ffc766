// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/place/training_images.h"

#include <opencv2/imgcodecs.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/image_folder.h"

namespace geoyolo::place {

std::vector<std::string> everyNthImage(const std::vector<std::string>& dirs, size_t step) {
  if (step < 1) throw Error("every N-th image: N must be >= 1");
  std::vector<std::string> paths;
  for (const std::string& d : dirs) {
    const std::vector<std::string> all = io::colourImagesOf(d);
    for (size_t i = 0; i < all.size(); i += step) paths.push_back(all[i]);
  }
  return paths;
}

std::vector<cv::Mat> orbDescriptorsOf(const std::vector<std::string>& paths, const features::OrbParams& orb,
                                      size_t* total) {
  features::OrbExtractor extractor(orb);
  std::vector<cv::Mat> out;
  out.reserve(paths.size());
  size_t n = 0;
  for (const std::string& p : paths) {
    const cv::Mat grey = cv::imread(p, cv::IMREAD_GRAYSCALE);
    if (grey.empty()) throw Error(p + ": cannot read the image");
    std::vector<cv::KeyPoint> kps;
    cv::Mat d;
    extractor.extract(grey, kps, d);
    n += static_cast<size_t>(d.rows);
    out.push_back(d);
  }
  if (total) *total = n;
  return out;
}

bool readVocabularyOption(cli::Args& args, VocabularyParams& params) {
  const std::string& a = args.current();
  if (a == "--branching") {
    params.branching = std::stoi(args.value());
  } else if (a == "--levels") {
    params.levels = std::stoi(args.value());
  } else if (a == "--seed") {
    params.seed = static_cast<uint32_t>(std::stoul(args.value()));
  } else if (a == "--iterations") {
    params.max_iterations = std::stoi(args.value());
  } else {
    return false;
  }
  return true;
}

}  // namespace geoyolo::place
