// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

namespace geoyolo::synth {

/// Procedural surface texture: random-grey tiles in a brick layout plus value
/// noise, both in surface coordinates (metres), so the pattern is glued to the
/// surface and ORB corners are stable across viewpoints.
struct Material {
  Eigen::Vector3f albedo{0.7f, 0.7f, 0.7f};  ///< RGB in [0, 1]
  float tile_m = 0.12f;                       ///< tile size on the surface
  float contrast = 0.6f;                      ///< 0 = flat colour, 1 = full pattern
  uint32_t seed = 1;
};

/// An oriented box, the only primitive of the synthetic world.
struct Box {
  Eigen::Matrix3f R_wb = Eigen::Matrix3f::Identity();  ///< box axes in world
  Eigen::Vector3f center = Eigen::Vector3f::Zero();     ///< world, metres
  Eigen::Vector3f half = Eigen::Vector3f::Constant(0.5f);  ///< half extents, metres
  Material material;
  uint16_t instance = 0;  ///< 0 = background; otherwise the object instance id
  bool inside = false;    ///< seen from inside (the room shell)
};

/// An object instance the ground-truth masks refer to.
struct InstanceInfo {
  uint16_t id = 0;
  std::string class_name;  ///< "person", "box", "chair"
  int coco_class_id = -1;  ///< COCO index as YOLO reports it, -1 when COCO has none
  std::string group;       ///< prior_dynamic / movable / static (docs/architecture.md 4.1)
  std::string motion;      ///< scripted behaviour, e.g. "walking", "carried", "still"
};

/// kLoop: the camera circles the room's centre (radius 0.5 m, one turn in
/// kLoopPeriodSeconds) looking outward at the walls, so each place is seen
/// again one turn later (loop closing, place recognition).
enum class CameraMotion { kStatic, kXyz, kRpy, kHalfsphere, kLoop };
/// One turn of the kLoop camera.
constexpr double kLoopPeriodSeconds = 14.0;
enum class SceneContent {
  kWalking,  ///< a walking person, a carried box, a seated person, a chair
  kSitting,  ///< the seated person and the chair only: nothing moves
  kEmpty,    ///< furniture only
  kCrowd,    ///< three people walking across close to the camera (0.75-1.9 m, together
             ///< 30-60 % of the view at times), a seated person, a chair
  kCompanion ///< loop camera only: a person who walks 0.8 m ahead of the camera around the
             ///< circle, so the same person is seen in front of every wall; a seated person, a chair
};

/// Parses "<content>_<motion>", e.g. walking_xyz, sitting_rpy, empty_halfsphere, crowd_xyz,
/// walking_loop, companion_loop (crowd_loop does not exist: its walkers cross
/// the loop's path; companion exists with the loop camera only).
/// Throws geoyolo::Error listing the valid names otherwise.
void parseScenario(const std::string& name, SceneContent& content, CameraMotion& motion);
std::vector<std::string> scenarioNames();

/// The synthetic indoor room: a 5.2 x 5.2 x 2.7 m room (world z up, floor at
/// z = 0) with desks, a shelf, a cabinet, posters and a rug, plus scripted
/// objects. Everything is a pure function of time, so any frame can be
/// re-created exactly (the tests and later benchmarks use that as an oracle).
class SyntheticScene {
 public:
  SyntheticScene(SceneContent content, CameraMotion motion, uint32_t seed);

  /// All boxes at time t (seconds from the sequence start).
  std::vector<Box> boxesAt(double t) const;
  /// Only the boxes of one instance at time t (empty if absent).
  std::vector<Box> instanceBoxesAt(uint16_t id, double t) const;
  const std::vector<InstanceInfo>& instances() const { return instances_; }

  /// Whether instance `id` is moving at t: its speed over the 10 ms before t
  /// exceeds 0.05 m/s (a backward difference: at rest in the frame where a
  /// carry starts, moving in the frame where it ends).
  bool isMoving(uint16_t id, double t) const;
  /// Camera-to-world pose of the camera's optical frame (x right, y down,
  /// z forward) at time t.
  Eigen::Isometry3d cameraPose(double t) const;

  static constexpr uint16_t kWalkingPerson = 1;
  static constexpr uint16_t kSeatedPerson = 2;
  static constexpr uint16_t kCarriedBox = 3;
  static constexpr uint16_t kChair = 4;
  static constexpr uint16_t kCrowdPerson2 = 5;  ///< kCrowd: the walkers are 1, 5 and 6
  static constexpr uint16_t kCrowdPerson3 = 6;

 private:
  Eigen::Vector3d carriedBoxPosition(double t) const;
  void appendDynamic(double t, std::vector<Box>& boxes) const;
  void appendCrowd(double t, std::vector<Box>& boxes) const;
  void appendCompanion(double t, std::vector<Box>& boxes) const;

  SceneContent content_;
  CameraMotion motion_;
  uint32_t seed_;
  std::vector<Box> static_boxes_;
  std::vector<InstanceInfo> instances_;
};

}  // namespace geoyolo::synth
