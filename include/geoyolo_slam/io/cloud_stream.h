// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <fstream>
#include <string>
#include <vector>

namespace geoyolo::io {

/// One coloured point as the clouds of this project store it.
struct CloudPoint {
  float x = 0, y = 0, z = 0;
  uint8_t r = 0, g = 0, b = 0;
};

/// Reads a PLY (binary little-endian or ASCII) or PCD (binary or ASCII)
/// point cloud a block at a time, so that a file larger than memory can be
/// read: x, y, z (float or double) and the colour (PLY red/green/blue, PCD
/// rgb / rgba packed) are taken, every other property is skipped. Throws
/// geoyolo::Error naming the file for what it cannot read (a compressed PCD,
/// a big-endian PLY, a header without x/y/z, a file shorter than its header
/// says).
class CloudReader {
 public:
  explicit CloudReader(const std::string& path);
  uint64_t points() const { return points_; }
  uint64_t remaining() const { return points_ - done_; }
  /// Up to `max` points into `out` (resized); 0 at the end.
  size_t read(std::vector<CloudPoint>& out, size_t max);
  const std::string& path() const { return path_; }
  /// Bytes of the file (for throughput figures).
  uint64_t fileBytes() const { return file_bytes_; }
  bool binary() const { return binary_; }
  /// About `target` points spread evenly over a binary file, read by seeking
  /// (runs of 64 points at evenly spaced places): a preview of a file of any
  /// size without reading it whole. Leaves read() where it was. Throws for
  /// an ASCII file (read it whole instead).
  std::vector<CloudPoint> sample(size_t target);

 private:
  struct Field {
    std::string name;
    char type = 'F';  ///< F float, U unsigned, I signed
    int size = 4;
    int count = 1;
    int offset = 0;   ///< within a binary record
  };
  void decode(const char* records, size_t n, CloudPoint* out) const;
  void parsePly();
  void parsePcd();
  void locate();
  bool readAsciiPoint(CloudPoint& p);
  static double value(const char* at, const Field& f);

  std::string path_;
  std::ifstream in_;
  bool binary_ = true;
  std::vector<Field> fields_;
  int stride_ = 0;
  int ix_ = -1, iy_ = -1, iz_ = -1, ir_ = -1, ig_ = -1, ib_ = -1, irgb_ = -1;
  uint64_t points_ = 0, done_ = 0, file_bytes_ = 0, data_start_ = 0;
  std::vector<char> block_;
  std::string ascii_line_;
  std::vector<double> ascii_values_;
};

/// Writes a binary PLY (x y z float, red green blue uchar, as PCL writes
/// them) or binary PCD (x y z rgb) a block at a time. The point count is
/// given first; the file appears under its name only at finish() (a
/// temporary sibling until then, removed if the writer is destroyed before).
class CloudWriter {
 public:
  CloudWriter(const std::string& path, uint64_t points);
  ~CloudWriter();
  CloudWriter(const CloudWriter&) = delete;
  CloudWriter& operator=(const CloudWriter&) = delete;
  void write(const CloudPoint* p, size_t n);
  /// Throws geoyolo::Error when fewer or more points were written than announced.
  void finish();

 private:
  std::string path_, tmp_;
  bool ply_ = true;
  std::ofstream out_;
  uint64_t points_ = 0, written_ = 0;
  bool finished_ = false;
  std::vector<char> block_;
};

struct ConversionStats {
  uint64_t points = 0;
  uint64_t bytes_in = 0, bytes_out = 0;
  double seconds = 0;
};

/// PLY <-> PCD (or PLY -> PLY, PCD -> PCD, rewritten binary) in blocks of
/// `block_points`: memory stays at a few tens of MB whatever the file size.
ConversionStats convertCloudFile(const std::string& in, const std::string& out, size_t block_points = 1 << 18);

}  // namespace geoyolo::io
