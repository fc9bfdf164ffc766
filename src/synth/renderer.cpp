// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/synth/renderer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>

#include "noise.h"

namespace geoyolo::synth {

namespace {

constexpr int kTile = 16;

// Per-frame, per-box constants of the slab test.
struct PreparedBox {
  Eigen::Matrix3f R_bw;      // world -> box
  Eigen::Vector3f origin_b;  // camera centre in box coordinates
  const Box* box;
};

// Texture value of a face at surface coordinates (u, v), metres.
Eigen::Vector3f shadeTexture(const Material& m, uint32_t face, float u, float v) {
  const uint32_t seed = noise::hash(m.seed, face);
  const float tu = u / m.tile_m;
  float tv = v / m.tile_m;
  const int row = static_cast<int>(std::floor(tv));
  const float shifted_u = tu + (row & 1) * 0.5f;  // brick layout: no straight long lines
  const int col = static_cast<int>(std::floor(shifted_u));
  const uint32_t th = noise::hash(seed, static_cast<uint32_t>(col), static_cast<uint32_t>(row));
  const float tile_grey = 0.35f + 0.65f * noise::uniform(th);
  const float fine = noise::valueNoise(u / (m.tile_m * 0.3f), v / (m.tile_m * 0.3f), seed + 7u);
  const float pattern = 0.7f * tile_grey + 0.3f * fine;
  const float k = (1.0f - m.contrast) + m.contrast * pattern;
  // A per-tile hue shift keeps neighbouring tiles distinguishable in colour too.
  const float hue = 0.85f + 0.3f * noise::uniform(noise::hash(th, 3u));
  return Eigen::Vector3f(m.albedo.x() * k * hue, m.albedo.y() * k, m.albedo.z() * k * (2.0f - hue));
}

}  // namespace

RenderedView renderView(const std::vector<Box>& boxes, const Eigen::Isometry3d& T_wc,
                        const camera::Intrinsics& K) {
  const int W = K.width, H = K.height;
  RenderedView out;
  out.bgr.create(H, W, CV_8UC3);
  out.depth_m.create(H, W, CV_32FC1);
  out.labels.create(H, W, CV_16UC1);
  out.normal_dot.create(H, W, CV_32FC1);

  const Eigen::Matrix3f R_wc = T_wc.rotation().cast<float>();
  const Eigen::Vector3f cam = T_wc.translation().cast<float>();
  const Eigen::Matrix3f R_cw = R_wc.transpose();

  std::vector<PreparedBox> prepared;
  prepared.reserve(boxes.size());
  const int tiles_x = (W + kTile - 1) / kTile, tiles_y = (H + kTile - 1) / kTile;
  std::vector<std::vector<int>> tile_boxes(static_cast<size_t>(tiles_x * tiles_y));
  for (const Box& b : boxes) {
    PreparedBox p{b.R_wb.transpose(), b.R_wb.transpose() * (cam - b.center), &b};
    const int idx = static_cast<int>(prepared.size());
    prepared.push_back(p);
    // Conservative screen rectangle from the 8 corners; any corner behind the
    // camera (or the room shell) means the whole image.
    int x0 = 0, y0 = 0, x1 = tiles_x - 1, y1 = tiles_y - 1;
    bool full = b.inside;
    if (!full) {
      float umin = 1e9f, umax = -1e9f, vmin = 1e9f, vmax = -1e9f;
      for (int c = 0; c < 8; ++c) {
        const Eigen::Vector3f corner_b((c & 1 ? 1 : -1) * b.half.x(), (c & 2 ? 1 : -1) * b.half.y(),
                                       (c & 4 ? 1 : -1) * b.half.z());
        const Eigen::Vector3f pc = R_cw * (b.center + b.R_wb * corner_b - cam);
        if (pc.z() < 0.05f) {
          full = true;
          break;
        }
        const float u = static_cast<float>(K.fx) * pc.x() / pc.z() + static_cast<float>(K.cx);
        const float v = static_cast<float>(K.fy) * pc.y() / pc.z() + static_cast<float>(K.cy);
        umin = std::min(umin, u), umax = std::max(umax, u);
        vmin = std::min(vmin, v), vmax = std::max(vmax, v);
      }
      if (!full) {
        if (umax < 0 || vmax < 0 || umin >= W || vmin >= H) continue;
        x0 = std::max(0, static_cast<int>(umin) / kTile);
        y0 = std::max(0, static_cast<int>(vmin) / kTile);
        x1 = std::min(tiles_x - 1, static_cast<int>(umax) / kTile);
        y1 = std::min(tiles_y - 1, static_cast<int>(vmax) / kTile);
      }
    }
    for (int ty = y0; ty <= y1; ++ty) {
      for (int tx = x0; tx <= x1; ++tx) tile_boxes[static_cast<size_t>(ty * tiles_x + tx)].push_back(idx);
    }
  }

  const Eigen::Vector3f light = Eigen::Vector3f(0.35f, -0.55f, 0.75f).normalized();
  const float fx = static_cast<float>(K.fx), fy = static_cast<float>(K.fy);
  const float cx = static_cast<float>(K.cx), cy = static_cast<float>(K.cy);

  cv::parallel_for_(cv::Range(0, H), [&](const cv::Range& rows) {
    for (int r = rows.start; r < rows.end; ++r) {
      cv::Vec3b* bgr = out.bgr.ptr<cv::Vec3b>(r);
      float* depth = out.depth_m.ptr<float>(r);
      uint16_t* label = out.labels.ptr<uint16_t>(r);
      float* ndot = out.normal_dot.ptr<float>(r);
      for (int c = 0; c < W; ++c) {
        // Ray with unit z in the camera frame: the ray parameter is the depth z.
        const Eigen::Vector3f dir_c((c - cx) / fx, (r - cy) / fy, 1.0f);
        const Eigen::Vector3f dir_w = R_wc * dir_c;
        float best_t = std::numeric_limits<float>::infinity();
        const PreparedBox* best = nullptr;
        int best_axis = 0;
        float best_sign = 1;
        for (int idx : tile_boxes[static_cast<size_t>((r / kTile) * tiles_x + c / kTile)]) {
          const PreparedBox& p = prepared[static_cast<size_t>(idx)];
          const Eigen::Vector3f d = p.R_bw * dir_w;
          float tnear = -std::numeric_limits<float>::infinity();
          float tfar = std::numeric_limits<float>::infinity();
          int near_axis = 0, far_axis = 0;
          float near_sign = 1, far_sign = 1;
          bool miss = false;
          for (int a = 0; a < 3; ++a) {
            const float o = p.origin_b[a], h = p.box->half[a];
            if (std::abs(d[a]) < 1e-12f) {
              if (o < -h || o > h) {
                miss = true;
                break;
              }
              continue;
            }
            const float inv = 1.0f / d[a];
            float t1 = (-h - o) * inv, t2 = (h - o) * inv;
            float s1 = -1, s2 = 1;  // outward normal sign of the face hit at t1 / t2
            if (t1 > t2) std::swap(t1, t2), std::swap(s1, s2);
            if (t1 > tnear) tnear = t1, near_axis = a, near_sign = s1;
            if (t2 < tfar) tfar = t2, far_axis = a, far_sign = s2;
          }
          if (miss || tnear > tfar || tfar <= 1e-4f) continue;
          const bool inside = p.box->inside;
          const float t = inside ? tfar : tnear;
          if (t <= 1e-4f || t >= best_t) continue;
          best_t = t;
          best = &p;
          best_axis = inside ? far_axis : near_axis;
          best_sign = inside ? -far_sign : near_sign;  // normal towards the viewer
        }
        if (!best) {
          bgr[c] = cv::Vec3b(0, 0, 0);
          depth[c] = 0;
          label[c] = 0;
          ndot[c] = 0;
          continue;
        }
        const Box& b = *best->box;
        const Eigen::Vector3f hit_b = best->origin_b + best_t * (best->R_bw * dir_w);
        const int ua = (best_axis + 1) % 3, va = (best_axis + 2) % 3;
        const uint32_t face = static_cast<uint32_t>(best_axis * 2 + (best_sign > 0 ? 1 : 0));
        const Eigen::Vector3f albedo = shadeTexture(b.material, face, hit_b[ua] + b.half[ua], hit_b[va] + b.half[va]);
        Eigen::Vector3f n_b = Eigen::Vector3f::Zero();
        n_b[best_axis] = best_sign;
        const Eigen::Vector3f n_w = b.R_wb * n_b;
        const float diffuse = std::max(0.0f, n_w.dot(light));
        const Eigen::Vector3f colour = albedo * (0.45f + 0.55f * diffuse);
        bgr[c] = cv::Vec3b(cv::saturate_cast<uint8_t>(255.f * colour.z()),
                           cv::saturate_cast<uint8_t>(255.f * colour.y()),
                           cv::saturate_cast<uint8_t>(255.f * colour.x()));
        depth[c] = best_t;
        label[c] = b.instance;
        ndot[c] = std::abs(n_w.dot(dir_w.normalized()));
      }
    }
  });
  return out;
}

void applySensorModel(const RenderedView& clean, const SensorModel& model, uint32_t seed,
                      uint32_t frame, cv::Mat& bgr_out, cv::Mat& depth_m_out) {
  const int H = clean.depth_m.rows, W = clean.depth_m.cols;
  cv::Mat blurred;
  cv::GaussianBlur(clean.bgr, blurred, cv::Size(3, 3), 0.6);
  bgr_out.create(H, W, CV_8UC3);
  depth_m_out.create(H, W, CV_32FC1);
  const uint32_t fseed = noise::hash(seed, frame);
  for (int r = 0; r < H; ++r) {
    const cv::Vec3b* in = blurred.ptr<cv::Vec3b>(r);
    cv::Vec3b* o = bgr_out.ptr<cv::Vec3b>(r);
    const float* z = clean.depth_m.ptr<float>(r);
    const float* nd = clean.normal_dot.ptr<float>(r);
    float* dz = depth_m_out.ptr<float>(r);
    for (int c = 0; c < W; ++c) {
      const uint32_t px = static_cast<uint32_t>(r * W + c);
      for (int k = 0; k < 3; ++k) {
        const float g = noise::gaussian(noise::hash(fseed, px, 10u + k), noise::hash(fseed, px, 20u + k));
        o[c][k] = cv::saturate_cast<uint8_t>(in[c][k] + model.colour_noise_sigma * g);
      }
      const float zc = z[c];
      if (zc <= model.min_depth_m || zc > model.max_depth_m) {
        dz[c] = 0;
        continue;
      }
      // Depth discontinuity: the structured-light pattern is shadowed there.
      bool edge = false;
      const int dr[4] = {-1, 1, 0, 0}, dc[4] = {0, 0, -1, 1};
      for (int k = 0; k < 4 && !edge; ++k) {
        const int rr = r + dr[k], cc = c + dc[k];
        if (rr < 0 || rr >= H || cc < 0 || cc >= W) continue;
        const float zn = clean.depth_m.at<float>(rr, cc);
        edge = zn <= 0 || std::abs(zn - zc) > 0.04f * zc;
      }
      const float u = noise::uniform(noise::hash(fseed, px, 1u));
      if ((edge && u < model.edge_hole_probability) || u > 1.0f - model.dropout_probability ||
          (nd[c] < 0.12f && u < 0.5f)) {
        dz[c] = 0;
        continue;
      }
      const float g = noise::gaussian(noise::hash(fseed, px, 2u), noise::hash(fseed, px, 3u));
      dz[c] = zc + static_cast<float>(kinectDepthSigma(zc)) * g;
    }
  }
}

}  // namespace geoyolo::synth
