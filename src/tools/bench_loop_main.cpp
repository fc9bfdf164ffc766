// SPDX-License-Identifier: GPL-3.0-or-later
// geoyolo_bench_loop: place recognition's costs (issue 17): vocabulary
// training, BoW vectors, and the keyframe database's insertion, query time
// and memory against its size, on generated keyframes.
#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "geoyolo_slam/common/cli.h"
#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/image_folder.h"
#include "geoyolo_slam/place/training_images.h"
#include "geoyolo_slam/place/keyframe_database.h"
#include "geoyolo_slam/place/vocabulary.h"

namespace {

void usage(FILE* out) {
  std::fprintf(out,
               "usage: geoyolo_bench_loop DIR... [--sizes \"100 1000 10000\"] [--queries Q] [--step N]\n"
               "                          [--branching K] [--levels L] [--seed S] [--bits B] [--new-share F]\n"
               "\n"
               "Place recognition's costs on this machine. ORB descriptors of every N-th image of each\n"
               "DIR (a TUM / Bonn folder or a folder of images) train a vocabulary (timed). The\n"
               "database keyframes are generated from them: each is one of those images' descriptors\n"
               "with B random bits flipped in each and a share F replaced by descriptors of other\n"
               "images (another view of the same place). For each size: insertion per keyframe,\n"
               "query time per keyframe (median, p90 over Q queries, each a new view of a random\n"
               "image), how often the best candidate is a view of the query's image, and the memory\n"
               "the database took (resident bytes before and after filling it).\n"
               "  --sizes     database sizes in keyframes (default \"100 1000 10000\")\n"
               "  --queries   queries per size (default 200)\n"
               "  --step      every N-th image (default 5)\n"
               "  --branching, --levels  the vocabulary's shape (default 10, 4: the default vocabulary's)\n"
               "  --seed      training and generation seed (default 1); --iterations I as geoyolo_train_vocabulary\n"
               "  --bits      bits flipped per descriptor in a generated view (default 10 of 256)\n"
               "  --new-share share of a view's descriptors taken from other images (default 0.3)\n");
}

double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size() - 1) + 0.5))];
}

/// Another view of image `source`: its descriptors with `bits` random bits
/// flipped in each, and a share `new_share` of rows taken from other images.
cv::Mat generatedView(const std::vector<cv::Mat>& images, size_t source, int bits, double new_share,
                      std::mt19937& rng) {
  cv::Mat view = images[source].clone();
  std::uniform_real_distribution<double> u(0, 1);
  std::uniform_int_distribution<int> bit(0, 255);
  std::uniform_int_distribution<size_t> pick_image(0, images.size() - 1);
  for (int r = 0; r < view.rows; ++r) {
    uint8_t* d = view.ptr<uint8_t>(r);
    if (images.size() > 1 && u(rng) < new_share) {
      size_t other = pick_image(rng);
      while (other == source) other = pick_image(rng);
      const cv::Mat& o = images[other];
      std::uniform_int_distribution<int> row(0, o.rows - 1);
      const uint8_t* src = o.ptr<uint8_t>(row(rng));
      std::copy(src, src + 32, d);
    }
    for (int b = 0; b < bits; ++b) {
      const int k = bit(rng);
      d[k / 8] = static_cast<uint8_t>(d[k / 8] ^ (1u << (k % 8)));
    }
  }
  return view;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> dirs;
  std::vector<size_t> sizes = {100, 1000, 10000};
  size_t queries = 200;
  long step = 5;
  int bits = 10;
  double new_share = 0.3;
  geoyolo::place::VocabularyParams params;
  params.levels = 4;
  try {
    for (geoyolo::cli::Args args(argc, argv); args.next();) {
      const std::string& a = args.current();
      if (args.help()) {
        usage(stdout);
        return 0;
      } else if (a == "--sizes") {
        sizes.clear();
        std::istringstream in(args.value());
        for (long n; in >> n;) {
          if (n < 1) throw geoyolo::Error("--sizes: a size must be >= 1");
          sizes.push_back(static_cast<size_t>(n));
        }
        if (sizes.empty()) throw geoyolo::Error("--sizes: no size given");
      } else if (a == "--queries") {
        queries = static_cast<size_t>(std::stoul(args.value()));
      } else if (a == "--step") {
        step = std::stol(args.value());
      } else if (geoyolo::place::readVocabularyOption(args, params)) {
      } else if (a == "--bits") {
        bits = std::stoi(args.value());
      } else if (a == "--new-share") {
        new_share = std::stod(args.value());
      } else if (!a.empty() && a[0] == '-') {
        throw geoyolo::Error("unknown option " + a);
      } else {
        dirs.push_back(a);
      }
    }
    if (dirs.empty()) {
      usage(stderr);
      return 2;
    }
    if (step < 1) throw geoyolo::Error("--step must be >= 1");
    if (queries < 1) throw geoyolo::Error("--queries must be >= 1");
    if (bits < 0 || bits > 256) throw geoyolo::Error("--bits must be in 0-256");
    if (!(new_share >= 0 && new_share <= 1)) throw geoyolo::Error("--new-share must be in 0-1");

    // Descriptors of the images.
    auto t0 = std::chrono::steady_clock::now();
    size_t descriptors = 0;
    std::vector<cv::Mat> images = geoyolo::place::orbDescriptorsOf(
        geoyolo::place::everyNthImage(dirs, static_cast<size_t>(step)), geoyolo::features::OrbParams{}, &descriptors);
    images.erase(std::remove_if(images.begin(), images.end(), [](const cv::Mat& d) { return d.rows == 0; }),
                 images.end());
    if (images.size() < 2) throw geoyolo::Error("fewer than 2 images with ORB features");
    const double orb_s = msSince(t0) / 1000.0;
    t0 = std::chrono::steady_clock::now();
    const geoyolo::place::Vocabulary voc = geoyolo::place::Vocabulary::train(images, params);
    const double train_s = msSince(t0) / 1000.0;
    std::printf("vocabulary: %zu images, %zu descriptors -> %zu words (k %d, %d levels, seed %u): ORB %.1f s, "
                "training %.1f s\n\n",
                images.size(), descriptors, voc.size(), params.branching, params.levels, params.seed, orb_s, train_s);

    std::printf("%10s %12s %14s %14s %14s %10s %12s %14s\n", "keyframes", "BoW ms/KF", "insert ms/KF", "query ms med",
                "query ms p90", "top-1", "memory MB", "bytes / KF");
    for (const size_t n : sizes) {
      std::mt19937 rng(params.seed + static_cast<uint32_t>(n));
      std::uniform_int_distribution<size_t> pick(0, images.size() - 1);
      // Generated first, so that the memory below is the database's alone.
      std::vector<size_t> source(n);
      std::vector<geoyolo::place::BowVector> bows(n);
      std::vector<double> bow_ms;
      for (size_t k = 0; k < n; ++k) {
        source[k] = pick(rng);
        const cv::Mat view = generatedView(images, source[k], bits, new_share, rng);
        const auto tb = std::chrono::steady_clock::now();
        voc.transform(view, bows[k]);
        bow_ms.push_back(msSince(tb));
      }
      malloc_trim(0);  // what the previous size's database freed goes back first
      const size_t rss_before = geoyolo::io::residentBytes();
      double insert_ms = 0;
      {
        geoyolo::place::KeyFrameDatabase db(voc.size());
        const auto ti = std::chrono::steady_clock::now();
        for (size_t k = 0; k < n; ++k) db.add(k + 1, bows[k]);
        insert_ms = msSince(ti) / static_cast<double>(n);
        const size_t rss_after = geoyolo::io::residentBytes();
        std::vector<double> query_ms;
        size_t top_right = 0;
        geoyolo::place::KeyFrameDatabase::Query q;
        q.max_results = 10;
        for (size_t i = 0; i < queries; ++i) {
          const size_t s = source[pick(rng) % n];  // an image the database has views of
          geoyolo::place::BowVector bow;
          voc.transform(generatedView(images, s, bits, new_share, rng), bow);
          const auto tq = std::chrono::steady_clock::now();
          const auto found = db.query(bow, q);
          query_ms.push_back(msSince(tq));
          if (!found.empty() && source[found.front().id - 1] == s) ++top_right;
        }
        const double mb = rss_after > rss_before ? static_cast<double>(rss_after - rss_before) / 1048576.0 : 0.0;
        std::printf("%10zu %12.3f %14.4f %14.3f %14.3f %9.1f%% %12.1f %14.0f\n", n, percentile(bow_ms, 0.5), insert_ms,
                    percentile(query_ms, 0.5), percentile(query_ms, 0.9),
                    100.0 * static_cast<double>(top_right) / static_cast<double>(queries), mb,
                    mb * 1048576.0 / static_cast<double>(n));
        std::fflush(stdout);
      }
    }
    std::printf("\n(%d of 256 bits flipped per descriptor, %.0f %% of a view's descriptors from other images; "
                "memory: resident bytes the filled database added)\n",
                bits, 100.0 * new_share);
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "geoyolo_bench_loop: error: %s\n", e.what());
    return 1;
  }
}
