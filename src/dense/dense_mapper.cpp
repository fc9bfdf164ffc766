// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/dense/dense_mapper.h"

#include <octomap/OcTree.h>
#include <pcl/common/io.h>
#include <pcl/common/transforms.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>

#include <opencv2/imgproc.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <unordered_map>

#include "geoyolo_slam/common/error.h"
#include "geoyolo_slam/io/atomic_file.h"
#include "geoyolo_slam/io/cloud_stream.h"

namespace geoyolo::dense {

namespace fs = std::filesystem;

namespace {

double msSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

bool finitePose(const Eigen::Isometry3d& T) { return T.matrix().allFinite(); }

Cloud::Ptr voxelize(const Cloud::Ptr& in, double leaf) {
  auto out = std::make_shared<Cloud>();
  if (in->empty()) return out;
  pcl::VoxelGrid<pcl::PointXYZRGB> grid;
  grid.setInputCloud(in);
  const float l = static_cast<float>(leaf);
  grid.setLeafSize(l, l, l);
  grid.filter(*out);
  return out;
}

// The voxel grid of `voxelize` for the frozen cloud, whose points carry the
// keyframe they came from: a voxel averages its points' position and colour
// and keeps the label of its first point (PCL's VoxelGrid would average the
// labels too).
pcl::PointCloud<pcl::PointXYZRGBL>::Ptr voxelizeLabelled(const pcl::PointCloud<pcl::PointXYZRGBL>& in, double leaf) {
  struct Sum {
    double x = 0, y = 0, z = 0, r = 0, g = 0, b = 0;
    uint32_t n = 0, label = 0;
  };
  std::unordered_map<uint64_t, Sum> voxels;
  std::vector<uint64_t> order;  // first seen first: the same cloud in every run
  voxels.reserve(in.size());
  const double inv = 1.0 / leaf;
  for (const auto& p : in.points) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z)) continue;
    // 21 bits a coordinate: +-1 million voxels around the origin.
    auto cell = [&](float v) { return static_cast<uint64_t>(static_cast<int64_t>(std::floor(v * inv)) + (1 << 20)) & 0x1FFFFF; };
    const uint64_t key = cell(p.x) << 42 | cell(p.y) << 21 | cell(p.z);
    auto [it, fresh] = voxels.try_emplace(key);
    Sum& s = it->second;
    if (fresh) {
      order.push_back(key);
      s.label = p.label;
    }
    s.x += p.x, s.y += p.y, s.z += p.z, s.r += p.r, s.g += p.g, s.b += p.b;
    ++s.n;
  }
  auto out = std::make_shared<pcl::PointCloud<pcl::PointXYZRGBL>>();
  out->reserve(order.size());
  for (const uint64_t key : order) {
    const Sum& s = voxels.at(key);
    pcl::PointXYZRGBL q;
    q.x = static_cast<float>(s.x / s.n), q.y = static_cast<float>(s.y / s.n), q.z = static_cast<float>(s.z / s.n);
    q.r = static_cast<uint8_t>(std::lround(s.r / s.n));
    q.g = static_cast<uint8_t>(std::lround(s.g / s.n));
    q.b = static_cast<uint8_t>(std::lround(s.b / s.n));
    q.label = s.label;
    out->push_back(q);
  }
  return out;
}

// Appends `cloud` to the frozen cloud, every point labelled `label`.
void appendLabelled(const Cloud& cloud, uint32_t label, pcl::PointCloud<pcl::PointXYZRGBL>& out) {
  out.reserve(out.size() + cloud.size());
  for (const auto& p : cloud.points) {
    pcl::PointXYZRGBL q;
    q.x = p.x, q.y = p.y, q.z = p.z, q.r = p.r, q.g = p.g, q.b = p.b;
    q.label = label;
    out.push_back(q);
  }
}

// The frozen cloud's label of a keyframe id: id + 1 (0 is the loaded
// cloud's, and an id beyond 32 bits gets 0 too: its points stay).
uint32_t frozenLabel(uint64_t id) { return id < 0xFFFFFFFFull ? static_cast<uint32_t>(id + 1) : 0; }

std::string tempSibling(const std::string& path) {
  const fs::path p(path);
  return (p.parent_path() / ("." + p.filename().string() + ".tmp")).string();
}

void commit(const std::string& tmp, const std::string& path) {
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw Error("cannot write " + path + ": rename failed");
  }
}

}  // namespace

DenseMapper::DenseMapper(const camera::Intrinsics& K, const DenseParams& params)
    : K_(K),
      params_(params),
      frozen_(std::make_shared<pcl::PointCloud<pcl::PointXYZRGBL>>()),
      cached_(std::make_shared<Cloud>()) {
  if (params_.voxel_m <= 0 || params_.octomap_resolution_m <= 0 || params_.pixel_step < 1)
    throw Error("dense mapping: voxel_m, octomap_resolution_m and pixel_step must be positive");
  if (params_.octomap) octree_ = std::make_unique<octomap::OcTree>(params_.octomap_resolution_m);
}

DenseMapper::~DenseMapper() = default;

KeyFrameReport DenseMapper::addKeyFrame(const DenseKeyFrameInput& kf) {
  const auto t0 = std::chrono::steady_clock::now();
  KeyFrameReport rep;
  const std::string name = "keyframe " + std::to_string(kf.id);
  if (kf.bgr.empty() || kf.bgr.type() != CV_8UC3) {
    rep.message = name + ": colour image missing or not bgr8: skipped";
    return rep;
  }
  if (kf.depth_m.type() != CV_32FC1 || kf.depth_m.size() != kf.bgr.size()) {
    rep.message = name + ": depth is not 32FC1 metres of the colour image's size: skipped";
    return rep;
  }
  if (kf.bgr.cols != K_.width || kf.bgr.rows != K_.height) {
    rep.message = name + ": image is " + std::to_string(kf.bgr.cols) + "x" + std::to_string(kf.bgr.rows) +
                  ", the camera is " + std::to_string(K_.width) + "x" + std::to_string(K_.height) + ": skipped";
    return rep;
  }
  if (!kf.labels.empty() && (kf.labels.type() != CV_16UC1 || kf.labels.size() != kf.bgr.size())) {
    rep.message = name + ": instance labels are not 16UC1 of the image's size: skipped";
    return rep;
  }
  if (!finitePose(kf.T_wc)) {
    rep.message = name + ": pose is not finite: skipped";
    return rep;
  }
  cv::Mat depth = kf.depth_m.clone();
  cv::patchNaNs(depth, 0.0);
  const double min_d = params_.restoration.min_depth_m, max_d = params_.restoration.max_depth_m;
  depth.setTo(0, (depth < min_d) | (depth > max_d));
  if (cv::countNonZero(depth) == 0) {
    rep.message = name + ": no valid depth in [" + std::to_string(min_d) + ", " + std::to_string(max_d) +
                  "] m: skipped";
    return rep;
  }

  std::lock_guard<std::mutex> lock(mutex_);
  if (entries_.count(kf.id)) {
    rep.message = name + ": received twice: the second copy is ignored";
    return rep;
  }
  cv::Mat removed;
  bool new_mover = false;
  if (params_.remove_moving) {
    for (const map::TrackedObject& o : kf.objects)
      if (o.state == map::MotionState::kMoving && o.track_id >= 0) new_mover |= moved_tracks_.insert(o.track_id).second;
    if (!kf.labels.empty())
      removed = removedMask(kf.labels, kf.objects, params_.drop_undecided_prior_dynamic, params_.mask_dilation_px,
                            &moved_tracks_);
  }
  if (new_mover) cached_.reset();  // its earlier points leave the map

  // Sources: the newest earlier keyframes that still hold images. Objects
  // that have moved since are not background there either.
  std::vector<RestorationSource> sources;
  std::vector<cv::Mat> source_masks;
  source_masks.reserve(params_.source_keyframes);
  for (auto it = entries_.rbegin(); it != entries_.rend() && static_cast<int>(sources.size()) < params_.source_keyframes;
       ++it) {
    const Entry& s = it->second;
    if (s.bgr.empty()) continue;
    const cv::Mat* mask = s.removed.empty() ? nullptr : &s.removed;
    if (!s.labels.empty() && params_.remove_moving) {
      cv::Mat moved = removedMask(s.labels, s.tracked, false, params_.mask_dilation_px, &moved_tracks_);
      if (cv::countNonZero(moved) > 0) {
        source_masks.push_back(mask ? (moved | *mask) : moved);
        mask = &source_masks.back();
      }
    }
    sources.push_back({&s.bgr, &s.depth_m, mask, s.T_wc});
  }
  RestorationParams rp = params_.restoration;
  if (!params_.restore) rp.multi_view = rp.interpolate = false;
  RestoredImage r = restoreKeyFrame(kf.bgr, depth, removed, kf.T_wc, sources, K_, rp);
  rep.removed_pixels = r.removed;
  rep.warped = r.warped;
  rep.interpolated = r.interpolated;
  rep.unfilled = r.unfilled;
  rep.restore_ms = msSince(t0);

  const auto t1 = std::chrono::steady_clock::now();
  // Interpolation restores the image; for geometry only pixels near known
  // depth are trusted (a wide hole's interpolated surface is a guess).
  cv::Mat in_cloud = r.depth_m > 0;
  if (r.interpolated > 0) {
    cv::Mat known = (r.fill != kInterpolated) & (r.depth_m > 0), dist;
    cv::distanceTransform(~known, dist, cv::DIST_L2, 3);
    in_cloud &= (r.fill != kInterpolated) | (dist <= params_.restoration.cloud_interpolation_reach_px);
  }
  auto raw = std::make_shared<Cloud>();
  raw->reserve((r.depth_m.total() / (params_.pixel_step * params_.pixel_step)));
  // Points of kept objects go to per-track clouds, so that an object which
  // moves later takes its earlier points with it.
  std::vector<int> track_of(65536, -1);
  std::map<int, Cloud::Ptr> object_raw;
  const bool split = !kf.labels.empty();
  for (const map::TrackedObject& o : kf.objects)
    if (o.label != 0 && o.track_id >= 0) track_of[o.label] = o.track_id;
  const int step = params_.pixel_step;
  for (int v = 0; v < r.depth_m.rows; v += step) {
    const float* d = r.depth_m.ptr<float>(v);
    const cv::Vec3b* c = r.bgr.ptr<cv::Vec3b>(v);
    const uint8_t* keep = in_cloud.ptr<uint8_t>(v);
    const uint16_t* lab = split ? kf.labels.ptr<uint16_t>(v) : nullptr;
    const uint8_t* fk = r.fill.ptr<uint8_t>(v);
    for (int u = 0; u < r.depth_m.cols; u += step) {
      const float z = d[u];
      if (!keep[u] || !(z >= min_d && z <= max_d)) continue;
      pcl::PointXYZRGB p;
      p.x = static_cast<float>((u - K_.cx) / K_.fx * z);
      p.y = static_cast<float>((v - K_.cy) / K_.fy * z);
      p.z = z;
      p.b = c[u][0];
      p.g = c[u][1];
      p.r = c[u][2];
      const int track = (lab && fk[u] == kOriginal) ? track_of[lab[u]] : -1;
      if (track < 0) {
        raw->push_back(p);
      } else {
        Cloud::Ptr& oc = object_raw[track];
        if (!oc) oc = std::make_shared<Cloud>();
        oc->push_back(p);
      }
    }
  }
  Entry e;
  e.id = kf.id;
  e.stamp = kf.stamp;
  e.T_wc = e.T_wc_fused = kf.T_wc;
  e.local = voxelize(raw, params_.voxel_m);
  rep.points = e.local->size();
  for (auto& [track, oc] : object_raw) {
    e.objects[track] = voxelize(oc, params_.voxel_m);
    rep.points += e.objects[track]->size();
  }
  e.labels = kf.labels;
  e.tracked = kf.objects;
  e.bgr = r.bgr;
  e.depth_m = r.depth_m;
  // Restored pixels may lend to later keyframes; pixels still unknown may not.
  e.removed = r.fill == kUnfilled;
  if (params_.octomap && !octree_stale_) insertIntoOctree(e);
  entries_.emplace(e.id, std::move(e));
  // Bounded memory: only the newest keyframes keep their images.
  int with_images = 0;
  for (auto it = entries_.rbegin(); it != entries_.rend(); ++it) {
    if (it->second.bgr.empty()) continue;
    if (++with_images > params_.max_image_keyframes) {
      it->second.bgr.release();
      it->second.depth_m.release();
      it->second.removed.release();
      it->second.labels.release();
    }
  }
  freezeOldClouds();
  cached_.reset();
  last_ = std::move(r);
  rep.fuse_ms = msSince(t1);
  rep.accepted = true;
  return rep;
}

PoseUpdateReport DenseMapper::updatePoses(const std::map<uint64_t, Eigen::Isometry3d>& T_wc) {
  PoseUpdateReport rep;
  std::lock_guard<std::mutex> lock(mutex_);
  const double max_angle = params_.repose_rotation_deg * M_PI / 180.0;
  auto below = [](const Eigen::Isometry3d& d, double metres, double radians) {
    return d.translation().norm() < metres && Eigen::AngleAxisd(d.linear()).angle() < radians;
  };
  // The OctoMap is rebuilt once a keyframe moved past the repose bound
  // since it went in.
  auto markIfReposed = [&](const Entry& e) {
    if (!below(e.T_wc_fused.inverse() * e.T_wc, params_.repose_translation_m, max_angle)) octree_stale_ = true;
  };
  std::unordered_map<uint32_t, Eigen::Affine3f> frozen_moves;  // by label: world-frame correction
  for (const auto& [id, T] : T_wc) {
    auto it = entries_.find(id);
    if (it == entries_.end()) {
      rep.unknown_ids.push_back(id);
      continue;
    }
    if (!finitePose(T)) {
      rep.unknown_ids.push_back(id);
      continue;
    }
    Entry& e = it->second;
    const Eigen::Isometry3d delta = e.T_wc.inverse() * T;
    if (e.frozen) {
      // Its points in the frozen cloud move with it, once the move is worth
      // a pass over that cloud (0.1 mm, 0.1 mrad); they are always where
      // e.T_wc puts them.
      ++rep.frozen;
      if (below(delta, 1e-4, 1e-4)) continue;
      const uint32_t label = frozenLabel(id);
      if (label == 0) continue;
      frozen_moves[label] = Eigen::Affine3f((T * e.T_wc.inverse()).cast<float>().matrix());
      e.T_wc = T;
      ++rep.frozen_moved;
      markIfReposed(e);
      continue;
    }
    if (below(delta, 1e-9, 1e-9)) {
      ++rep.unchanged;
      continue;
    }
    e.T_wc = T;
    ++rep.updated;
    markIfReposed(e);
  }
  if (!frozen_moves.empty()) {
    for (auto& p : frozen_->points) {
      const auto m = frozen_moves.find(p.label);
      if (m == frozen_moves.end()) continue;
      p.getVector3fMap() = m->second * p.getVector3fMap();
    }
  }
  if (rep.updated || rep.frozen_moved) cached_.reset();
  return rep;
}

size_t DenseMapper::removeKeyFrames(const std::vector<uint64_t>& ids) {
  std::lock_guard<std::mutex> lock(mutex_);
  size_t n = 0;
  for (uint64_t id : ids) {  // a frozen keyframe's points stay in the frozen cloud
    const auto it = entries_.find(id);
    if (it == entries_.end()) continue;
    frozen_count_ -= it->second.frozen;
    entries_.erase(it);
    ++n;
  }
  if (n) {
    cached_.reset();
    octree_stale_ = true;
  }
  return n;
}

void DenseMapper::appendInMapFrame(const Entry& e, Cloud& out) const {
  if (e.frozen) return;
  Cloud local = *e.local;
  for (const auto& [track, oc] : e.objects)
    if (!moved_tracks_.count(track)) local += *oc;
  Cloud moved;
  pcl::transformPointCloud(local, moved, Eigen::Affine3f(e.T_wc.cast<float>().matrix()));
  out += moved;
}

size_t DenseMapper::loadStaticCloud(const Cloud& cloud) {
  std::lock_guard<std::mutex> lock(mutex_);
  appendLabelled(cloud, 0, *frozen_);
  frozen_ = voxelizeLabelled(*frozen_, params_.voxel_m);
  octree_stale_ = true;
  cached_.reset();
  return frozen_->size();
}

std::string staticCloudBeside(const std::string& map_file) { return map_file + ".static_cloud.pcd"; }

void DenseMapper::freezeOldClouds() {
  if (params_.max_cloud_keyframes <= 0) return;
  const size_t keep = static_cast<size_t>(params_.max_cloud_keyframes);
  // In batches of a tenth, so that the frozen cloud is voxelized again
  // once per batch, not once per keyframe.
  const size_t batch = std::max<size_t>(1, keep / 10);
  if (entries_.size() - frozen_count_ < keep + batch) return;
  size_t to_freeze = entries_.size() - frozen_count_ - keep;
  for (auto& [id, e] : entries_) {
    if (to_freeze == 0) break;
    if (e.frozen) continue;
    Cloud in_map;
    appendInMapFrame(e, in_map);
    appendLabelled(in_map, frozenLabel(id), *frozen_);
    e.T_wc_fused = e.T_wc;  // where the OctoMap will have its points
    e.frozen = true;
    e.local.reset();
    e.objects.clear();
    e.tracked.clear();
    e.bgr.release();
    e.depth_m.release();
    e.removed.release();
    e.labels.release();
    ++frozen_count_;
    --to_freeze;
  }
  frozen_ = voxelizeLabelled(*frozen_, params_.voxel_m);
}

void DenseMapper::insertIntoOctree(const Entry& e) {
  // Rays are cast at the OctoMap's own resolution: a coarser copy of the
  // keyframe cloud gives the same carving for a fraction of the rays.
  auto seen = std::make_shared<Cloud>(*e.local);
  for (const auto& [track, oc] : e.objects) *seen += *oc;
  Cloud::Ptr coarse = voxelize(seen, params_.octomap_resolution_m);
  octomap::Pointcloud pc;
  pc.reserve(coarse->size());
  const Eigen::Isometry3f T = e.T_wc.cast<float>();
  for (const auto& p : coarse->points) {
    const Eigen::Vector3f w = T * Eigen::Vector3f(p.x, p.y, p.z);
    pc.push_back(w.x(), w.y(), w.z());
  }
  const Eigen::Vector3d o = e.T_wc.translation();
  octree_->insertPointCloud(pc, octomap::point3d(o.x(), o.y(), o.z()), params_.restoration.max_depth_m + 0.5,
                            false, true);
}

void DenseMapper::rebuildOctreeIfStale() {
  if (!params_.octomap || !octree_stale_) return;
  octree_ = std::make_unique<octomap::OcTree>(params_.octomap_resolution_m);
  // Frozen keyframes cast no rays any more: their points are occupied.
  for (const auto& p : voxelizeLabelled(*frozen_, params_.octomap_resolution_m)->points) {
    octree_->updateNode(p.x, p.y, p.z, true);
  }
  for (auto& [id, e] : entries_) {
    if (e.frozen) {
      e.T_wc_fused = e.T_wc;
      continue;
    }
    insertIntoOctree(e);
    e.T_wc_fused = e.T_wc;
  }
  octree_stale_ = false;
  cached_.reset();
}

Cloud::Ptr DenseMapper::fuseLocked() {
  rebuildOctreeIfStale();
  if (cached_) return cached_;
  // Voxelized every few keyframes on the way (the grid is absolute, so a
  // voxel's points stay together): the union of every cloud is never held
  // at once.
  auto all = std::make_shared<Cloud>();
  pcl::copyPointCloud(*frozen_, *all);
  size_t since = 0;
  for (const auto& [id, e] : entries_) {
    appendInMapFrame(e, *all);
    if (++since == 8) {
      all = voxelize(all, params_.voxel_m);
      since = 0;
    }
  }
  Cloud::Ptr fused = voxelize(all, params_.voxel_m);
  if (params_.sor_k > 0 && fused->size() > static_cast<size_t>(params_.sor_k)) {
    auto filtered = std::make_shared<Cloud>();
    pcl::StatisticalOutlierRemoval<pcl::PointXYZRGB> sor;
    sor.setInputCloud(fused);
    sor.setMeanK(params_.sor_k);
    sor.setStddevMulThresh(params_.sor_std);
    sor.filter(*filtered);
    fused = filtered;
  }
  if (params_.octomap && params_.carve_cloud && octree_) {
    auto kept = std::make_shared<Cloud>();
    kept->reserve(fused->size());
    for (const auto& p : fused->points) {
      const octomap::OcTreeNode* n = octree_->search(p.x, p.y, p.z);
      if (!n || octree_->isNodeOccupied(n)) kept->push_back(p);
    }
    fused = kept;
  }
  fused->width = static_cast<uint32_t>(fused->size());
  fused->height = 1;
  fused->is_dense = true;
  cached_ = fused;
  return cached_;
}

Cloud::Ptr DenseMapper::cloud() {
  std::lock_guard<std::mutex> lock(mutex_);
  return fuseLocked();
}

const octomap::OcTree* DenseMapper::octree() {
  std::lock_guard<std::mutex> lock(mutex_);
  rebuildOctreeIfStale();
  return octree_.get();
}

void DenseMapper::save(const std::string& dir) {
  io::ensureDirectory(dir);
  std::lock_guard<std::mutex> lock(mutex_);
  Cloud::Ptr c = fuseLocked();
  saveCloud(*c, (fs::path(dir) / "static_cloud.ply").string());
  saveCloud(*c, (fs::path(dir) / "static_cloud.pcd").string());
  if (octree_) {
    const std::string path = (fs::path(dir) / "static_map.bt").string();
    const std::string tmp = tempSibling(path);
    if (!octree_->writeBinary(tmp)) throw Error("cannot write " + path);
    commit(tmp, path);
  }
}

size_t DenseMapper::keyframes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return entries_.size();
}

size_t DenseMapper::keyframesWithImages() const {
  std::lock_guard<std::mutex> lock(mutex_);
  size_t n = 0;
  for (const auto& [id, e] : entries_) n += !e.bgr.empty();
  return n;
}

size_t DenseMapper::keyframesFrozen() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return frozen_count_;
}

RestoredImage DenseMapper::lastRestored() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return last_;
}

void saveCloud(const Cloud& cloud, const std::string& path) {
  // The block-wise writer of io (PCL's layout, fsync then rename; an empty
  // map is a valid file too, which PCL refuses to write).
  const fs::path parent = fs::path(path).parent_path();
  if (!parent.empty()) io::ensureDirectory(parent.string());
  io::CloudWriter writer(path, cloud.size());
  std::vector<io::CloudPoint> block;
  constexpr size_t kBlock = 1 << 16;
  for (size_t first = 0; first < cloud.size(); first += kBlock) {
    const size_t n = std::min(kBlock, cloud.size() - first);
    block.resize(n);
    for (size_t i = 0; i < n; ++i) {
      const pcl::PointXYZRGB& p = cloud.points[first + i];
      block[i] = {p.x, p.y, p.z, p.r, p.g, p.b};
    }
    writer.write(block.data(), n);
  }
  writer.finish();
}

namespace {

// PCL's readers trust their input (a PCD file with a garbage header crashes
// PCDReader 1.13): the header is checked here first.
void checkCloudHeader(const std::string& path, const std::string& ext) {
  std::ifstream f(path, std::ios::binary);
  std::string head(8192, '\0');
  f.read(&head[0], static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<size_t>(f.gcount()));
  const std::string bad = "cannot read " + path + ": not a valid " + ext.substr(1) + " point cloud";
  if (ext == ".ply") {
    if (head.rfind("ply", 0) != 0 || head.find("end_header") == std::string::npos ||
        head.find("element vertex") == std::string::npos)
      throw Error(bad + " (no ply header)");
    return;
  }
  std::istringstream lines(head);
  std::string line;
  bool fields = false, xyz = false, points = false, data = false;
  while (std::getline(lines, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream words(line);
    std::string key;
    words >> key;
    if (key == "FIELDS") {
      fields = true;
      std::set<std::string> names;
      for (std::string w; words >> w;) names.insert(w);
      xyz = names.count("x") && names.count("y") && names.count("z");
    } else if (key == "POINTS") {
      long n = -1;
      words >> n;
      points = n >= 0;
    } else if (key == "DATA") {
      data = true;
      break;
    } else if (key != "VERSION" && key != "SIZE" && key != "TYPE" && key != "COUNT" && key != "WIDTH" &&
               key != "HEIGHT" && key != "VIEWPOINT") {
      throw Error(bad + " (unexpected header line '" + line.substr(0, 40) + "')");
    }
  }
  if (!fields || !points || !data) throw Error(bad + " (header lacks FIELDS, POINTS or DATA)");
  if (!xyz) throw Error(bad + " (no x y z fields)");
}

}  // namespace

Cloud::Ptr loadCloud(const std::string& path) {
  const std::string ext = fs::path(path).extension().string();
  if (ext != ".ply" && ext != ".pcd") throw Error("cannot read " + path + ": the extension must be .ply or .pcd");
  if (!fs::is_regular_file(path)) throw Error("cannot read " + path + ": no such file");
  checkCloudHeader(path, ext);
  auto cloud = std::make_shared<Cloud>();
  const int rc = ext == ".ply" ? pcl::io::loadPLYFile(path, *cloud) : pcl::io::loadPCDFile(path, *cloud);
  if (rc < 0) throw Error("cannot read " + path + ": not a valid " + ext.substr(1) + " point cloud");
  return cloud;
}

}  // namespace geoyolo::dense
