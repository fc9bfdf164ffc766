// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/dense/restoration.h"

#include <limits>
#include <opencv2/imgproc.hpp>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/detection/segmentation.h"

namespace geoyolo::dense {

cv::Mat removedMask(const cv::Mat& labels, const std::vector<map::TrackedObject>& objects,
                    bool drop_undecided_prior_dynamic, int dilation_px, const std::set<int>* moved_tracks) {
  if (labels.empty()) return {};
  if (labels.type() != CV_16UC1) throw Error("dense mapping: instance labels must be 16UC1");
  std::vector<uint8_t> drop(65536, 0);
  bool any = false;
  for (const map::TrackedObject& o : objects) {
    const bool moving = o.state == map::MotionState::kMoving;
    const bool undecided = o.state == map::MotionState::kUnknown &&
                           o.group == static_cast<uint8_t>(detection::ClassGroup::kPriorDynamic);
    const bool moved_later = moved_tracks && o.track_id >= 0 && moved_tracks->count(o.track_id);
    if (o.label != 0 && (moving || moved_later || (drop_undecided_prior_dynamic && undecided))) {
      drop[o.label] = 255;
      any = true;
    }
  }
  cv::Mat mask(labels.size(), CV_8UC1, cv::Scalar(0));
  if (!any) return mask;
  for (int y = 0; y < labels.rows; ++y) {
    const uint16_t* l = labels.ptr<uint16_t>(y);
    uint8_t* m = mask.ptr<uint8_t>(y);
    for (int x = 0; x < labels.cols; ++x) m[x] = drop[l[x]];
  }
  if (dilation_px > 0) {
    const cv::Mat kernel =
        cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * dilation_px + 1, 2 * dilation_px + 1));
    cv::dilate(mask, mask, kernel);
  }
  return mask;
}

namespace {

// Index of the nearest valid pixel in each of the four directions (-1: none
// within reach), computed in O(pixels) by running scans.
struct NearestValid {
  std::vector<int> left, right, up, down;
};

NearestValid nearestValid(const cv::Mat& valid, int reach) {
  const int w = valid.cols, h = valid.rows;
  NearestValid n;
  n.left.assign(w * h, -1);
  n.right.assign(w * h, -1);
  n.up.assign(w * h, -1);
  n.down.assign(w * h, -1);
  for (int y = 0; y < h; ++y) {
    const uint8_t* v = valid.ptr<uint8_t>(y);
    int last = -1;
    for (int x = 0; x < w; ++x) {
      n.left[y * w + x] = (last >= 0 && x - last <= reach) ? last : -1;
      if (v[x]) last = x;
    }
    last = -1;
    for (int x = w - 1; x >= 0; --x) {
      n.right[y * w + x] = (last >= 0 && last - x <= reach) ? last : -1;
      if (v[x]) last = x;
    }
  }
  for (int x = 0; x < w; ++x) {
    int last = -1;
    for (int y = 0; y < h; ++y) {
      n.up[y * w + x] = (last >= 0 && y - last <= reach) ? last : -1;
      if (valid.at<uint8_t>(y, x)) last = y;
    }
    last = -1;
    for (int y = h - 1; y >= 0; --y) {
      n.down[y * w + x] = (last >= 0 && last - y <= reach) ? last : -1;
      if (valid.at<uint8_t>(y, x)) last = y;
    }
  }
  return n;
}

// One interpolation pass over the hole pixels. The weights of the colour and
// depth neighbours are scaled by W = 1 / (1 + lambda G) read from g_colour /
// g_depth (null: W = 1).
size_t interpolationPass(const cv::Mat& src_bgr, const cv::Mat& src_depth, const cv::Mat& hole,
                         const NearestValid& n, const cv::Mat* g_colour, const cv::Mat* g_depth,
                         double lambda_colour, double lambda_depth, cv::Mat& out_bgr, cv::Mat& out_depth) {
  const int w = hole.cols, h = hole.rows;
  size_t filled = 0;
  for (int y = 0; y < h; ++y) {
    const uint8_t* hr = hole.ptr<uint8_t>(y);
    for (int x = 0; x < w; ++x) {
      if (!hr[x]) continue;
      const int i = y * w + x;
      // Candidates (px, py, bilinear weight).
      int cx[4], cy[4];
      double cw[4];
      int k = 0;
      const int x1 = n.left[i], x2 = n.right[i], y1 = n.up[i], y2 = n.down[i];
      // Each pair is weighted by 1 / span, so the tighter bracket dominates.
      if (x1 >= 0 && x2 >= 0) {
        const double span = x2 - x1;
        cx[k] = x1, cy[k] = y, cw[k++] = (x2 - x) / span / span;
        cx[k] = x2, cy[k] = y, cw[k++] = (x - x1) / span / span;
      } else if (x1 >= 0 || x2 >= 0) {
        const int xs = x1 >= 0 ? x1 : x2;
        cx[k] = xs, cy[k] = y, cw[k++] = 1.0 / (2.0 * std::abs(x - xs));
      }
      if (y1 >= 0 && y2 >= 0) {
        const double span = y2 - y1;
        cx[k] = x, cy[k] = y1, cw[k++] = (y2 - y) / span / span;
        cx[k] = x, cy[k] = y2, cw[k++] = (y - y1) / span / span;
      } else if (y1 >= 0 || y2 >= 0) {
        const int ys = y1 >= 0 ? y1 : y2;
        cx[k] = x, cy[k] = ys, cw[k++] = 1.0 / (2.0 * std::abs(y - ys));
      }
      if (k == 0) continue;
      double sc[3] = {0, 0, 0}, swc = 0, sd = 0, swd = 0;
      for (int j = 0; j < k; ++j) {
        double wc = cw[j], wd = cw[j];
        if (g_colour) wc /= 1.0 + lambda_colour * g_colour->at<float>(cy[j], cx[j]);
        if (g_depth) wd /= 1.0 + lambda_depth * g_depth->at<float>(cy[j], cx[j]);
        const cv::Vec3b c = src_bgr.at<cv::Vec3b>(cy[j], cx[j]);
        for (int ch = 0; ch < 3; ++ch) sc[ch] += wc * c[ch];
        swc += wc;
        sd += wd * src_depth.at<float>(cy[j], cx[j]);
        swd += wd;
      }
      cv::Vec3b& o = out_bgr.at<cv::Vec3b>(y, x);
      for (int ch = 0; ch < 3; ++ch) o[ch] = cv::saturate_cast<uint8_t>(sc[ch] / swc);
      out_depth.at<float>(y, x) = static_cast<float>(sd / swd);
      ++filled;
    }
  }
  return filled;
}

cv::Mat sobelMagnitude(const cv::Mat& image32f) {
  cv::Mat gx, gy, mag;
  cv::Sobel(image32f, gx, CV_32F, 1, 0, 3);
  cv::Sobel(image32f, gy, CV_32F, 0, 1, 3);
  cv::magnitude(gx, gy, mag);
  return mag;
}

void checkImages(const cv::Mat& bgr, const cv::Mat& depth_m, const cv::Mat& mask, const char* what) {
  if (bgr.type() != CV_8UC3) throw Error(std::string("dense mapping: ") + what + " colour must be bgr8");
  if (depth_m.type() != CV_32FC1 || depth_m.size() != bgr.size())
    throw Error(std::string("dense mapping: ") + what + " depth must be 32FC1 metres of the colour image's size");
  if (!mask.empty() && (mask.type() != CV_8UC1 || mask.size() != bgr.size()))
    throw Error(std::string("dense mapping: ") + what + " removed mask must be 8UC1 of the image's size");
}

}  // namespace

size_t interpolateHoles(cv::Mat& bgr, cv::Mat& depth_m, const cv::Mat& hole, double lambda_colour,
                        double lambda_depth, int max_search_px) {
  checkImages(bgr, depth_m, hole, "interpolation");
  cv::Mat valid = (depth_m > 0) & (hole == 0);
  const NearestValid n = nearestValid(valid, max_search_px);
  const bool edge_aware = lambda_colour > 0 || lambda_depth > 0;
  if (!edge_aware) return interpolationPass(bgr, depth_m, hole, n, nullptr, nullptr, 0, 0, bgr, depth_m);
  // Depth edges are read from inverse depth: 1/z is linear in the image on
  // any plane, and so is its plain fill (bilinear weights reproduce linear
  // functions), so its Sobel magnitude is the same at every pixel of one plane
  // and jumps at occlusions. (The gradient of depth grows with z^2 on a
  // slanted floor and would take its far side for an edge.)
  cv::Mat inv_depth(depth_m.size(), CV_32FC1);
  for (int y = 0; y < depth_m.rows; ++y) {
    const float* z = depth_m.ptr<float>(y);
    float* iz = inv_depth.ptr<float>(y);
    for (int x = 0; x < depth_m.cols; ++x) iz[x] = z[x] > 0 ? 1.0f / z[x] : 0.0f;  // 0: no depth
  }
  // Provisional plain fill: its gradients see the background's edges, not the
  // border of the hole.
  cv::Mat pre_bgr = bgr.clone(), pre_inv = inv_depth.clone();
  interpolationPass(bgr, inv_depth, hole, n, nullptr, nullptr, 0, 0, pre_bgr, pre_inv);
  cv::Mat grey, grey32;
  cv::cvtColor(pre_bgr, grey, cv::COLOR_BGR2GRAY);
  grey.convertTo(grey32, CV_32F);
  const cv::Mat g_colour = sobelMagnitude(grey32);
  cv::Mat g_depth = sobelMagnitude(pre_inv) / 8.0;  // 1/m per pixel
  // Invalid depth reads as 0: its jump is not an edge of the surface.
  g_depth.setTo(0, pre_inv <= 0);
  return interpolationPass(bgr, depth_m, hole, n, &g_colour, &g_depth, lambda_colour, lambda_depth, bgr,
                           depth_m);
}

RestoredImage restoreKeyFrame(const cv::Mat& bgr, const cv::Mat& depth_m, const cv::Mat& removed,
                              const Eigen::Isometry3d& T_wc, const std::vector<RestorationSource>& sources,
                              const camera::Intrinsics& K, const RestorationParams& params) {
  checkImages(bgr, depth_m, removed, "keyframe");
  RestoredImage r;
  r.bgr = bgr.clone();
  r.depth_m = depth_m.clone();
  r.fill = cv::Mat(bgr.size(), CV_8UC1, cv::Scalar(kOriginal));
  if (removed.empty()) return r;
  r.fill.setTo(kUnfilled, removed);
  r.depth_m.setTo(0, removed);
  r.bgr.setTo(cv::Scalar(0, 0, 0), removed);
  r.removed = static_cast<size_t>(cv::countNonZero(removed));
  if (r.removed == 0) return r;

  if (params.multi_view) {
    const float fx = K.fx, fy = K.fy, cx = K.cx, cy = K.cy;
    const float min_d = params.min_depth_m, max_d = params.max_depth_m;
    const Eigen::Isometry3d T_cw = T_wc.inverse();
    for (const RestorationSource& s : sources) {
      checkImages(*s.bgr, *s.depth_m, s.removed ? *s.removed : cv::Mat(), "source keyframe");
      const Eigen::Isometry3f T_ts = (T_cw * s.T_wc).cast<float>();
      const Eigen::Matrix3f R = T_ts.linear();
      const Eigen::Vector3f t = T_ts.translation();
      for (int v = 0; v < s.depth_m->rows; ++v) {
        const float* d = s.depth_m->ptr<float>(v);
        const uint8_t* rm = s.removed ? s.removed->ptr<uint8_t>(v) : nullptr;
        const cv::Vec3b* c = s.bgr->ptr<cv::Vec3b>(v);
        const float yn = (v - cy) / fy;
        for (int u = 0; u < s.depth_m->cols; ++u) {
          const float z = d[u];
          if (!(z > min_d && z < max_d) || (rm && rm[u])) continue;
          const Eigen::Vector3f p = R * Eigen::Vector3f((u - cx) / fx * z, yn * z, z) + t;
          if (p.z() <= min_d) continue;
          const int ut = static_cast<int>(fx * p.x() / p.z() + cx + 0.5f);
          const int vt = static_cast<int>(fy * p.y() / p.z() + cy + 0.5f);
          if (ut < 0 || vt < 0 || ut >= r.fill.cols || vt >= r.fill.rows) continue;
          uint8_t& f = r.fill.at<uint8_t>(vt, ut);
          float& zt = r.depth_m.at<float>(vt, ut);
          if (f == kUnfilled || (f == kWarped && p.z() < zt)) {  // z-buffer: nearest surface wins
            f = kWarped;
            zt = p.z();
            r.bgr.at<cv::Vec3b>(vt, ut) = c[u];
          }
        }
      }
    }
  }
  if (params.multi_view) {
    // Forward warping leaves cracks in near surfaces through which farther
    // ones show: a warped pixel well behind a warped neighbour is dropped.
    cv::Mat warped_depth = r.depth_m.clone();
    warped_depth.setTo(std::numeric_limits<float>::max(), r.fill != kWarped);
    cv::Mat nearest;
    cv::erode(warped_depth, nearest, cv::Mat::ones(5, 5, CV_8U));
    const double ratio = 1.0 + params.bleed_through_ratio;
    for (int y = 0; y < r.fill.rows; ++y) {
      uint8_t* f = r.fill.ptr<uint8_t>(y);
      const float* z = r.depth_m.ptr<float>(y);
      const float* zn = nearest.ptr<float>(y);
      for (int x = 0; x < r.fill.cols; ++x) {
        if (f[x] == kWarped && z[x] > ratio * zn[x]) {
          f[x] = kUnfilled;
          r.depth_m.at<float>(y, x) = 0;
        }
      }
    }
  }
  if (params.interpolate) {
    const cv::Mat hole = r.fill == kUnfilled;
    interpolateHoles(r.bgr, r.depth_m, hole, params.lambda_colour, params.lambda_depth, params.max_search_px);
    r.fill.setTo(kInterpolated, hole & (r.depth_m > 0));
  }
  for (int y = 0; y < r.fill.rows; ++y) {
    const uint8_t* f = r.fill.ptr<uint8_t>(y);
    for (int x = 0; x < r.fill.cols; ++x) {
      r.warped += f[x] == kWarped;
      r.interpolated += f[x] == kInterpolated;
      r.unfilled += f[x] == kUnfilled;
    }
  }
  return r;
}

}  // namespace geoyolo::dense
