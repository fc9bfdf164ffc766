// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_train_vocabulary: a bag-of-binary-words vocabulary from image folders.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/features/orb_extractor.h"
#include "geoyolo_slam/place/training_images.h"
#include "geoyolo_slam/place/vocabulary.h"

namespace {

void usage(FILE* out) {
  std::fprintf(out,
               "usage: geoyolo_train_vocabulary DIR... --out FILE [--branching K] [--levels L] [--seed S]\n"
               "                                [--step N] [--max-images M] [--features F] [--iterations I]\n"
               "\n"
               "Trains an ORB vocabulary (hierarchical k-majority clustering, TF-IDF weights) on the\n"
               "colour images of each DIR: a TUM / Bonn folder (the images in its rgb/) or a folder of\n"
               ".png / .jpg files, in name order. The same images and seed give the same file.\n"
               "  --branching K  children per node (default 10)\n"
               "  --levels L     depth of the tree (default 5: at most K^L words)\n"
               "  --seed S       k-means++ seeding (default 1)\n"
               "  --step N       every N-th image of each folder (default 5: neighbouring frames repeat)\n"
               "  --max-images M at most M images in all, spread over the folders (default 0: all)\n"
               "  --features F   ORB features per image (default 1000, as tracking)\n"
               "  --iterations I k-majority rounds per node (default 10)\n");
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> dirs;
  std::string out_path;
  geoyolo::place::VocabularyParams params;
  geoyolo::features::OrbParams orb;
  long step = 5, max_images = 0;
  try {
    for (geoyolo::cli::Args args(argc, argv); args.next();) {
      const std::string& a = args.current();
      if (args.help()) {
        usage(stdout);
        return 0;
      } else if (geoyolo::place::readVocabularyOption(args, params)) {
      } else if (a == "--out") {
        out_path = args.value();
      } else if (a == "--step") {
        step = std::stol(args.value());
      } else if (a == "--max-images") {
        max_images = std::stol(args.value());
      } else if (a == "--features") {
        orb.n_features = std::stoi(args.value());
      } else if (!a.empty() && a[0] == '-') {
        throw geoyolo::Error("unknown option " + a);
      } else {
        dirs.push_back(a);
      }
    }
    if (dirs.empty() || out_path.empty()) {
      usage(stderr);
      return 2;
    }
    if (step < 1) throw geoyolo::Error("--step must be >= 1");
    if (max_images < 0) throw geoyolo::Error("--max-images must be >= 0");
    if (orb.n_features < 50) throw geoyolo::Error("--features must be >= 50");

    std::vector<std::string> paths = geoyolo::place::everyNthImage(dirs, static_cast<size_t>(step));
    if (max_images > 0 && paths.size() > static_cast<size_t>(max_images)) {
      std::vector<std::string> spread;
      for (long i = 0; i < max_images; ++i) spread.push_back(paths[static_cast<size_t>(i) * paths.size() / max_images]);
      paths.swap(spread);
    }
    const auto t0 = std::chrono::steady_clock::now();
    size_t total = 0;
    const std::vector<cv::Mat> descriptors = geoyolo::place::orbDescriptorsOf(paths, orb, &total);
    const auto t1 = std::chrono::steady_clock::now();
    const geoyolo::place::Vocabulary voc = geoyolo::place::Vocabulary::train(descriptors, params);
    const auto t2 = std::chrono::steady_clock::now();
    voc.save(out_path);
    std::printf("%zu images, %zu descriptors: %zu words (k %d, %d levels, seed %u); ORB %.1f s, training %.1f s\n"
                "wrote %s (checksum %016llx)\n",
                paths.size(), total, voc.size(), params.branching, params.levels, params.seed,
                std::chrono::duration<double>(t1 - t0).count(), std::chrono::duration<double>(t2 - t1).count(),
                out_path.c_str(), static_cast<unsigned long long>(voc.checksum()));
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_train_vocabulary: error: %s\n", e.what());
    return 1;
  }
}
