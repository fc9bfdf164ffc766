// SPDX-License-Identifier: GPL-3.0-or-later
// Stateless hash noise: every random value of the generator is a function of
// (seed, frame, pixel, ...), so renders are identical whatever the threading.
#pragma once

#include <cmath>
#include <cstdint>

namespace geoyolo::synth::noise {

inline uint32_t hash(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352dU;
  x ^= x >> 15;
  x *= 0x846ca68bU;
  x ^= x >> 16;
  return x;
}

inline uint32_t hash(uint32_t a, uint32_t b) { return hash(a ^ (hash(b) + 0x9e3779b9U)); }
inline uint32_t hash(uint32_t a, uint32_t b, uint32_t c) { return hash(hash(a, b), c); }
inline uint32_t hash(uint32_t a, uint32_t b, uint32_t c, uint32_t d) {
  return hash(hash(a, b, c), d);
}

/// Uniform in [0, 1).
inline float uniform(uint32_t h) { return static_cast<float>(h >> 8) * (1.0f / 16777216.0f); }

/// Standard normal from two hashes (Box-Muller).
inline float gaussian(uint32_t h1, uint32_t h2) {
  const float u1 = std::max(uniform(h1), 1e-7f);
  const float u2 = uniform(h2);
  return std::sqrt(-2.0f * std::log(u1)) * std::cos(6.2831853f * u2);
}

/// Smooth value noise in [0, 1] on a unit lattice.
inline float valueNoise(float x, float y, uint32_t seed) {
  const float fx = std::floor(x), fy = std::floor(y);
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  float tx = x - fx, ty = y - fy;
  tx = tx * tx * (3 - 2 * tx);
  ty = ty * ty * (3 - 2 * ty);
  auto v = [&](int dx, int dy) {
    return uniform(hash(seed, static_cast<uint32_t>(ix + dx), static_cast<uint32_t>(iy + dy)));
  };
  const float a = v(0, 0) + (v(1, 0) - v(0, 0)) * tx;
  const float b = v(0, 1) + (v(1, 1) - v(0, 1)) * tx;
  return a + (b - a) * ty;
}

}  // namespace geoyolo::synth::noise
