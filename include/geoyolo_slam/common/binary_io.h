// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <cstdint>
#include <cstring>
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

}  // namespace geoyolo::binary
