// SPDX-License-Identifier: GPL-3.0-or-later
// The input size of an ONNX model, read from its protobuf without a protobuf
// library: ModelProto.graph (7) -> GraphProto.input (11) -> ValueInfoProto.type
// (2) -> TypeProto.tensor_type (1) -> shape (2) -> dim (1) -> dim_value (1).
#include <cstdint>
#include <fstream>
#include <iterator>
#include <vector>

#include "geoyolo_slam/detection/yolo_segmenter.h"

namespace geoyolo::detection {

namespace {

// A view of protobuf bytes; every read checks the bounds and fails by
// setting ok = false (a truncated or foreign file gives 0, never a crash).
struct Reader {
  const uint8_t* p;
  const uint8_t* end;
  bool ok = true;

  bool done() const { return !ok || p >= end; }
  uint64_t varint() {
    uint64_t v = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      if (p >= end) break;
      const uint8_t b = *p++;
      v |= static_cast<uint64_t>(b & 0x7f) << shift;
      if (!(b & 0x80)) return v;
    }
    ok = false;
    return 0;
  }
  // Next field: its number, wire type and, for length-delimited ones, the bytes.
  bool field(uint32_t& number, Reader& sub) {
    const uint64_t key = varint();
    if (!ok) return false;
    number = static_cast<uint32_t>(key >> 3);
    sub = Reader{p, p};
    switch (key & 7) {
      case 0: sub.p = p; varint(); sub.end = p; break;  // the varint itself
      case 1: skip(8); break;
      case 5: skip(4); break;
      case 2: {
        const uint64_t n = varint();
        if (!ok || n > static_cast<uint64_t>(end - p)) return ok = false;
        sub = Reader{p, p + n};
        p += n;
        break;
      }
      default: return ok = false;  // groups (3, 4) are not used by ONNX
    }
    return ok;
  }
  void skip(size_t n) {
    if (n > static_cast<size_t>(end - p)) ok = false;
    else p += n;
  }
};

// Dims of one ValueInfoProto; -1 for a symbolic or missing dimension.
std::vector<int64_t> inputDims(Reader value_info) {
  std::vector<int64_t> dims;
  uint32_t f;
  Reader type, tensor, shape, dim, val;
  while (!value_info.done() && value_info.field(f, type)) {
    if (f != 2) continue;
    while (!type.done() && type.field(f, tensor)) {
      if (f != 1) continue;
      while (!tensor.done() && tensor.field(f, shape)) {
        if (f != 2) continue;
        while (!shape.done() && shape.field(f, dim)) {
          if (f != 1) continue;
          int64_t v = -1;
          while (!dim.done() && dim.field(f, val)) {
            if (f == 1) v = static_cast<int64_t>(val.varint());
          }
          dims.push_back(v > 0 ? v : -1);
        }
      }
    }
  }
  return dims;
}

}  // namespace

int onnxSquareInputSize(const std::string& model_path) {
  std::ifstream in(model_path, std::ios::binary);
  if (!in) return 0;
  const std::vector<uint8_t> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  Reader model{bytes.data(), bytes.data() + bytes.size()};
  uint32_t f;
  Reader graph, input;
  while (!model.done() && model.field(f, graph)) {
    if (f != 7) continue;
    while (!graph.done() && graph.field(f, input)) {
      if (f != 11) continue;
      // Older exports list the weights as inputs too: the image is the first 4-D, 3-channel one.
      const std::vector<int64_t> d = inputDims(input);
      if (d.size() == 4 && d[1] == 3) return (d[2] > 0 && d[2] == d[3] && d[2] < 65536) ? static_cast<int>(d[2]) : 0;
    }
    return 0;
  }
  return 0;
}

}  // namespace geoyolo::detection
