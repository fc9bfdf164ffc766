// SPDX-License-Identifier: GPL-3.0-or-later
// Block-wise PLY / PCD reading and writing (docs/archive.md, maps of any size).
#include "geoyolo_slam/io/cloud_stream.h"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::io {

namespace fs = std::filesystem;

namespace {

std::string extensionOf(const std::string& path) {
  std::string e = fs::path(path).extension().string();
  for (char& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

/// A PLY scalar type: its PCD-style letter and size; false for an unknown name.
bool plyType(const std::string& t, char& type, int& size) {
  static const struct {
    const char* name;
    char type;
    int size;
  } kTypes[] = {{"char", 'I', 1},   {"int8", 'I', 1},    {"uchar", 'U', 1},   {"uint8", 'U', 1},  {"short", 'I', 2},
                {"int16", 'I', 2},  {"ushort", 'U', 2},  {"uint16", 'U', 2},  {"int", 'I', 4},    {"int32", 'I', 4},
                {"uint", 'U', 4},   {"uint32", 'U', 4},  {"float", 'F', 4},   {"float32", 'F', 4}, {"double", 'F', 8},
                {"float64", 'F', 8}};
  for (const auto& k : kTypes) {
    if (t == k.name) {
      type = k.type, size = k.size;
      return true;
    }
  }
  return false;
}

}  // namespace

CloudReader::CloudReader(const std::string& path) : path_(path) {
  if (!fs::is_regular_file(path)) throw Error("cannot read " + path + ": no such file");
  file_bytes_ = fs::file_size(path);
  in_.open(path, std::ios::binary);
  if (!in_) throw Error("cannot read " + path);
  const std::string ext = extensionOf(path);
  if (ext == ".ply") {
    parsePly();
  } else if (ext == ".pcd") {
    parsePcd();
  } else {
    throw Error("cannot read " + path + ": the extension must be .ply or .pcd");
  }
  locate();
  if (binary_) {
    const uint64_t data_start = static_cast<uint64_t>(in_.tellg());
    data_start_ = data_start;
    if (file_bytes_ < data_start + points_ * static_cast<uint64_t>(stride_)) {
      throw Error("cannot read " + path + ": the file is shorter than its header says (" + std::to_string(points_) +
                  " points of " + std::to_string(stride_) + " bytes)");
    }
  }
}

void CloudReader::parsePly() {
  std::string line;
  if (!std::getline(in_, line) || line.rfind("ply", 0) != 0) throw Error("cannot read " + path_ + ": not a PLY file");
  bool in_vertex = false, seen_vertex = false;
  for (int n = 0; std::getline(in_, line); ++n) {
    if (n > 10000) throw Error("cannot read " + path_ + ": no end_header in the first 10000 lines");
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream s(line);
    std::string word;
    s >> word;
    if (word == "end_header") {
      if (!seen_vertex) throw Error("cannot read " + path_ + ": no vertex element");
      return;
    }
    if (word == "format") {
      std::string f;
      s >> f;
      if (f == "ascii") {
        binary_ = false;
      } else if (f != "binary_little_endian") {
        throw Error("cannot read " + path_ + ": PLY format '" + f + "' (binary_little_endian or ascii)");
      }
    } else if (word == "element") {
      std::string name;
      uint64_t count = 0;
      s >> name >> count;
      in_vertex = name == "vertex";
      if (in_vertex) {
        seen_vertex = true;
        points_ = count;
      } else if (!seen_vertex && count > 0) {
        throw Error("cannot read " + path_ + ": element '" + name + "' before the vertices");
      }
    } else if (word == "property" && in_vertex) {
      std::string type, name;
      s >> type;
      if (type == "list") throw Error("cannot read " + path_ + ": a list property in the vertex element");
      s >> name;
      Field f;
      f.name = name;
      if (!plyType(type, f.type, f.size)) throw Error("cannot read " + path_ + ": PLY type '" + type + "'");
      f.offset = stride_;
      stride_ += f.size;
      fields_.push_back(f);
    }
  }
  throw Error("cannot read " + path_ + ": the header has no end_header");
}

void CloudReader::parsePcd() {
  std::string line;
  std::vector<std::string> names;
  std::vector<int> sizes, counts;
  std::vector<char> types;
  uint64_t width = 0, height = 1;
  bool have_points = false;
  for (int n = 0; std::getline(in_, line); ++n) {
    if (n > 1000) throw Error("cannot read " + path_ + ": no DATA line in the first 1000 lines");
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    std::string key, v;
    s >> key;
    if (key == "FIELDS") {
      while (s >> v) names.push_back(v);
    } else if (key == "SIZE") {
      while (s >> v) sizes.push_back(std::atoi(v.c_str()));
    } else if (key == "TYPE") {
      while (s >> v) types.push_back(v.empty() ? '?' : v[0]);
    } else if (key == "COUNT") {
      while (s >> v) counts.push_back(std::atoi(v.c_str()));
    } else if (key == "WIDTH") {
      s >> width;
    } else if (key == "HEIGHT") {
      s >> height;
    } else if (key == "POINTS") {
      s >> points_;
      have_points = true;
    } else if (key == "DATA") {
      s >> v;
      if (v == "ascii") {
        binary_ = false;
      } else if (v != "binary") {
        throw Error("cannot read " + path_ + ": PCD DATA " + v +
                    " cannot be read a block at a time (binary or ascii; scripts/geoyolo convert rewrites it)");
      }
      if (!have_points) points_ = width * height;
      if (counts.empty()) counts.assign(names.size(), 1);
      if (names.empty() || sizes.size() != names.size() || types.size() != names.size() ||
          counts.size() != names.size()) {
        throw Error("cannot read " + path_ + ": FIELDS, SIZE, TYPE and COUNT do not match");
      }
      for (size_t i = 0; i < names.size(); ++i) {
        Field f{names[i], types[i], sizes[i], counts[i], stride_};
        if (f.size != 1 && f.size != 2 && f.size != 4 && f.size != 8) throw Error("cannot read " + path_ + ": SIZE " + std::to_string(f.size));
        stride_ += f.size * f.count;
        fields_.push_back(f);
      }
      return;
    }
  }
  throw Error("cannot read " + path_ + ": not a PCD file (no DATA line)");
}

void CloudReader::locate() {
  for (size_t i = 0; i < fields_.size(); ++i) {
    const std::string& n = fields_[i].name;
    const int k = static_cast<int>(i);
    if (n == "x") ix_ = k;
    if (n == "y") iy_ = k;
    if (n == "z") iz_ = k;
    if (n == "red" || n == "r") ir_ = k;
    if (n == "green" || n == "g") ig_ = k;
    if (n == "blue" || n == "b") ib_ = k;
    if (n == "rgb" || n == "rgba") irgb_ = k;
  }
  if (ix_ < 0 || iy_ < 0 || iz_ < 0) throw Error("cannot read " + path_ + ": the points have no x, y, z");
}

double CloudReader::value(const char* at, const Field& f) {
  switch (f.type == 'F' ? 10 + f.size : (f.type == 'U' ? 20 : 30) + f.size) {
    case 14: { float v; std::memcpy(&v, at, 4); return v; }
    case 18: { double v; std::memcpy(&v, at, 8); return v; }
    case 21: return static_cast<uint8_t>(*at);
    case 22: { uint16_t v; std::memcpy(&v, at, 2); return v; }
    case 24: { uint32_t v; std::memcpy(&v, at, 4); return v; }
    case 31: return static_cast<int8_t>(*at);
    case 32: { int16_t v; std::memcpy(&v, at, 2); return v; }
    case 34: { int32_t v; std::memcpy(&v, at, 4); return v; }
    default: return 0.0;
  }
}

bool CloudReader::readAsciiPoint(CloudPoint& p) {
  std::string& line = ascii_line_;
  do {
    if (!std::getline(in_, line)) return false;
  } while (line.find_first_not_of(" \t\r") == std::string::npos);
  const char* c = line.c_str();
  std::vector<double>& v = ascii_values_;  // one buffer for every line
  v.clear();
  uint32_t packed = 0;
  for (size_t i = 0; i < fields_.size(); ++i) {
    for (int k = 0; k < fields_[i].count; ++k) {
      char* end = nullptr;
      const double d = std::strtod(c, &end);
      if (end == c) throw Error("cannot read " + path_ + ": a point line has too few values: " + line.substr(0, 80));
      if (static_cast<int>(i) == irgb_ && k == 0) {
        if (fields_[i].type == 'F') {
          const float f = static_cast<float>(d);
          std::memcpy(&packed, &f, 4);
        } else {
          packed = static_cast<uint32_t>(d);
        }
      }
      if (k == 0) v.push_back(d);
      c = end;
    }
  }
  p.x = static_cast<float>(v[ix_]), p.y = static_cast<float>(v[iy_]), p.z = static_cast<float>(v[iz_]);
  if (ir_ >= 0 && ig_ >= 0 && ib_ >= 0) {
    p.r = static_cast<uint8_t>(v[ir_]), p.g = static_cast<uint8_t>(v[ig_]), p.b = static_cast<uint8_t>(v[ib_]);
  } else if (irgb_ >= 0) {
    p.r = (packed >> 16) & 0xff, p.g = (packed >> 8) & 0xff, p.b = packed & 0xff;
  }
  return true;
}

void CloudReader::decode(const char* records, size_t n, CloudPoint* out) const {
  const Field fx = fields_[ix_], fy = fields_[iy_], fz = fields_[iz_];
  const bool float_xyz = fx.type == 'F' && fx.size == 4 && fy.type == 'F' && fy.size == 4 && fz.type == 'F' && fz.size == 4;
  const bool channels = ir_ >= 0 && ig_ >= 0 && ib_ >= 0;
  for (size_t i = 0; i < n; ++i) {
    const char* rec = records + i * static_cast<size_t>(stride_);
    CloudPoint& p = out[i];
    if (float_xyz) {  // the common case without the per-type switch
      std::memcpy(&p.x, rec + fx.offset, 4);
      std::memcpy(&p.y, rec + fy.offset, 4);
      std::memcpy(&p.z, rec + fz.offset, 4);
    } else {
      p.x = static_cast<float>(value(rec + fx.offset, fx));
      p.y = static_cast<float>(value(rec + fy.offset, fy));
      p.z = static_cast<float>(value(rec + fz.offset, fz));
    }
    if (channels) {
      p.r = static_cast<uint8_t>(value(rec + fields_[ir_].offset, fields_[ir_]));
      p.g = static_cast<uint8_t>(value(rec + fields_[ig_].offset, fields_[ig_]));
      p.b = static_cast<uint8_t>(value(rec + fields_[ib_].offset, fields_[ib_]));
    } else if (irgb_ >= 0) {
      uint32_t packed = 0;
      std::memcpy(&packed, rec + fields_[irgb_].offset, 4);  // float or uint: the bits are the colour
      p.r = (packed >> 16) & 0xff, p.g = (packed >> 8) & 0xff, p.b = packed & 0xff;
    } else {
      p.r = p.g = p.b = 0;
    }
  }
}

std::vector<CloudPoint> CloudReader::sample(size_t target) {
  if (!binary_) throw Error("cannot sample " + path_ + ": an ASCII cloud has no fixed record size");
  constexpr uint64_t kRun = 64;
  std::vector<CloudPoint> out;
  if (points_ == 0 || target == 0) return out;
  if (target >= points_ || points_ <= 2 * kRun) {
    std::ifstream f(path_, std::ios::binary);
    f.seekg(static_cast<std::streamoff>(data_start_));
    std::vector<char> buf(points_ * static_cast<size_t>(stride_));
    f.read(buf.data(), static_cast<std::streamsize>(buf.size()));
    out.resize(points_);
    decode(buf.data(), points_, out.data());
    return out;
  }
  const uint64_t runs = std::max<uint64_t>(1, target / kRun);
  std::ifstream f(path_, std::ios::binary);
  std::vector<char> buf(kRun * static_cast<size_t>(stride_));
  out.reserve(runs * kRun);
  std::vector<CloudPoint> run(kRun);
  for (uint64_t k = 0; k < runs; ++k) {
    const uint64_t first = std::min(points_ - kRun, k * (points_ / runs));
    const uint64_t n = std::min(kRun, points_ - first);
    f.seekg(static_cast<std::streamoff>(data_start_ + first * static_cast<uint64_t>(stride_)));
    f.read(buf.data(), static_cast<std::streamsize>(n * static_cast<uint64_t>(stride_)));
    if (static_cast<uint64_t>(f.gcount()) != n * static_cast<uint64_t>(stride_)) throw Error("cannot sample " + path_ + ": read error");
    decode(buf.data(), n, run.data());
    out.insert(out.end(), run.begin(), run.begin() + static_cast<std::ptrdiff_t>(n));
  }
  return out;
}

size_t CloudReader::read(std::vector<CloudPoint>& out, size_t max) {
  const size_t n = static_cast<size_t>(std::min<uint64_t>(max, remaining()));
  out.resize(n);
  if (n == 0) return 0;
  if (!binary_) {
    for (size_t i = 0; i < n; ++i) {
      if (!readAsciiPoint(out[i])) throw Error("cannot read " + path_ + ": the file ends after " + std::to_string(done_ + i) + " of " + std::to_string(points_) + " points");
    }
    done_ += n;
    return n;
  }
  block_.resize(n * static_cast<size_t>(stride_));
  in_.read(block_.data(), static_cast<std::streamsize>(block_.size()));
  if (static_cast<size_t>(in_.gcount()) != block_.size()) {
    throw Error("cannot read " + path_ + ": the file ends after " + std::to_string(done_) + " of " + std::to_string(points_) + " points");
  }
  decode(block_.data(), n, out.data());
  done_ += n;
  return n;
}

// ---------------------------------------------------------------------------
CloudWriter::CloudWriter(const std::string& path, uint64_t points) : path_(path), points_(points) {
  const std::string ext = extensionOf(path);
  if (ext != ".ply" && ext != ".pcd") throw Error("cannot write " + path + ": the extension must be .ply or .pcd");
  ply_ = ext == ".ply";
  const fs::path parent = fs::path(path).parent_path();
  if (!parent.empty()) fs::create_directories(parent);
  tmp_ = path + ".tmp-" + std::to_string(::getpid());
  out_.open(tmp_, std::ios::binary | std::ios::trunc);
  if (!out_) throw Error("cannot write " + path + ": the folder is not writable");
  std::string header;
  if (ply_) {
    header = "ply\nformat binary_little_endian 1.0\ncomment GeoYOLO-SLAM\nelement vertex " + std::to_string(points) +
             "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\n"
             "property uchar blue\nend_header\n";
  } else {
    header = "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\n"
             "COUNT 1 1 1 1\nWIDTH " + std::to_string(points) + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " +
             std::to_string(points) + "\nDATA binary\n";
  }
  out_.write(header.data(), static_cast<std::streamsize>(header.size()));
}

CloudWriter::~CloudWriter() {
  if (!finished_) {
    out_.close();
    std::error_code ec;
    fs::remove(tmp_, ec);
  }
}

void CloudWriter::write(const CloudPoint* p, size_t n) {
  const size_t stride = ply_ ? 15 : 16;
  block_.resize(n * stride);
  char* o = block_.data();
  for (size_t i = 0; i < n; ++i, o += stride) {
    std::memcpy(o, &p[i].x, 4);
    std::memcpy(o + 4, &p[i].y, 4);
    std::memcpy(o + 8, &p[i].z, 4);
    if (ply_) {
      o[12] = static_cast<char>(p[i].r), o[13] = static_cast<char>(p[i].g), o[14] = static_cast<char>(p[i].b);
    } else {
      const uint32_t packed = (uint32_t{p[i].r} << 16) | (uint32_t{p[i].g} << 8) | p[i].b;
      std::memcpy(o + 12, &packed, 4);
    }
  }
  out_.write(block_.data(), static_cast<std::streamsize>(block_.size()));
  if (!out_) throw Error("cannot write " + path_ + ": " + std::strerror(errno) + " (disk full?)");
  written_ += n;
}

void CloudWriter::finish() {
  if (written_ != points_) {
    throw Error("cannot write " + path_ + ": " + std::to_string(written_) + " points written, " +
                std::to_string(points_) + " announced");
  }
  out_.flush();
  out_.close();
  if (!out_) throw Error("cannot write " + path_ + ": " + std::strerror(errno));
  // Durable before it replaces the old file: a crash leaves one or the other.
  if (std::FILE* f = std::fopen(tmp_.c_str(), "rb")) {
    ::fsync(::fileno(f));
    std::fclose(f);
  }
  fs::rename(tmp_, path_);
  finished_ = true;
}

ConversionStats convertCloudFile(const std::string& in, const std::string& out, size_t block_points) {
  const auto t0 = std::chrono::steady_clock::now();
  if (fs::exists(out) && fs::equivalent(in, out)) throw Error("cannot convert " + in + " onto itself");
  CloudReader reader(in);
  CloudWriter writer(out, reader.points());
  std::vector<CloudPoint> block;
  while (reader.read(block, block_points) > 0) writer.write(block.data(), block.size());
  writer.finish();
  ConversionStats s;
  s.points = reader.points();
  s.bytes_in = reader.fileBytes();
  s.bytes_out = fs::file_size(out);
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return s;
}

}  // namespace geoyolo::io
