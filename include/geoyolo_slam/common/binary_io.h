// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <type_traits>

#include "geoyolo_slam/common/error.h"

/// Little-endian binary payloads of the project's own file formats (the
/// vocabulary, saved maps): values appended to a string, read back with
/// bounds checks, and the FNV-1a checksum over a payload.
namespace geoyolo::binary {

/// 64-bit FNV-1a of `bytes`.
inline uint64_t fnv1a(const std::string& bytes) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : bytes) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

/// Appends the bytes of a trivially copyable value (the machine is
/// little-endian: x86-64, aarch64).
template <class T>
void put(std::string& out, const T& v) {
  static_assert(std::is_trivially_copyable_v<T>);
  out.append(reinterpret_cast<const char*>(&v), sizeof(T));
}

/// Reads values back; running past the end throws geoyolo::Error
/// "<what> is truncated".
class Reader {
 public:
  Reader(const std::string& bytes, size_t pos, std::string what) : b_(bytes), pos_(pos), what_(std::move(what)) {}
  template <class T>
  T get() {
    static_assert(std::is_trivially_copyable_v<T>);
    T v;
    bytes(reinterpret_cast<uint8_t*>(&v), sizeof(T));
    return v;
  }
  /// Throws unless `n` more bytes are left.
  void need(size_t n) const {
    if (n > b_.size() - pos_) throw Error(what_ + " is truncated");
  }
  void bytes(uint8_t* out, size_t n) {
    need(n);
    std::memcpy(out, b_.data() + pos_, n);
    pos_ += n;
  }
  /// A count of elements of `element_bytes` each that must still fit in the
  /// rest of the payload (a corrupt count never allocates gigabytes).
  size_t count(size_t element_bytes) {
    const uint64_t n = get<uint64_t>();
    if (element_bytes > 0 && n > (b_.size() - pos_) / element_bytes) throw Error(what_ + " is truncated");
    return static_cast<size_t>(n);
  }
  size_t pos() const { return pos_; }
  size_t left() const { return b_.size() - pos_; }

 private:
  const std::string& b_;
  size_t pos_;
  std::string what_;
};

/// The frame of the project's binary files: an 8-byte magic, a uint32
/// version, the body's size (uint64), the body, and the body's FNV-1a.
inline std::string framed(const char (&magic)[8], uint32_t version, const std::string& body) {
  std::string file(magic, sizeof(magic));
  put(file, version);
  put(file, static_cast<uint64_t>(body.size()));
  file += body;
  put(file, fnv1a(body));
  return file;
}

/// Reads a framed file and returns its body. Throws geoyolo::Error naming
/// the path when it cannot be opened, is not a `kind` file (`writer` says
/// what writes one), is of another version, truncated, has trailing bytes or
/// a checksum that does not match.
inline std::string readFramed(const std::string& path, const char (&magic)[8], uint32_t version,
                              const std::string& kind, const std::string& writer) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open the " + kind + " file");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string bytes = ss.str();
  if (bytes.size() < sizeof(magic) || std::memcmp(bytes.data(), magic, sizeof(magic)) != 0)
    throw Error(path + ": not a GeoYOLO " + kind + " file (" + writer + " writes one)");
  Reader r(bytes, sizeof(magic), path + ": " + kind + " file");
  const uint32_t found = r.get<uint32_t>();
  if (found != version)
    throw Error(path + ": " + kind + " format version " + std::to_string(found) + ", this build reads " +
                std::to_string(version));
  const uint64_t size = r.get<uint64_t>();
  if (size > bytes.size() || r.pos() + size + sizeof(uint64_t) != bytes.size())
    throw Error(path + ": " + kind + " file is truncated or has trailing bytes");
  std::string body = bytes.substr(r.pos(), size);
  uint64_t stored;
  std::memcpy(&stored, bytes.data() + r.pos() + size, sizeof(stored));
  if (stored != fnv1a(body)) throw Error(path + ": " + kind + " checksum mismatch (the file is corrupt)");
  return body;
}

}  // namespace geoyolo::binary
