// SPDX-License-Identifier: GPL-3.0-or-later
#include "geoyolo_slam/synth/scene.h"

#include <cmath>

#include "geoyolo_slam/common/error.h"

namespace geoyolo::synth {

namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Matrix3f rotZ(float a) { return Eigen::AngleAxisf(a, Eigen::Vector3f::UnitZ()).matrix(); }
Eigen::Matrix3f rotY(float a) { return Eigen::AngleAxisf(a, Eigen::Vector3f::UnitY()).matrix(); }

Material material(float r, float g, float b, float tile, float contrast, uint32_t seed) {
  Material m;
  m.albedo = Eigen::Vector3f(r, g, b);
  m.tile_m = tile;
  m.contrast = contrast;
  m.seed = seed;
  return m;
}

Box box(const Eigen::Vector3f& center, const Eigen::Vector3f& half, const Material& m,
        uint16_t instance = 0, const Eigen::Matrix3f& R = Eigen::Matrix3f::Identity()) {
  Box b;
  b.center = center;
  b.half = half;
  b.material = m;
  b.instance = instance;
  b.R_wb = R;
  return b;
}

// A table: top plus four legs.
void appendTable(std::vector<Box>& out, const Eigen::Vector3f& top_center, float hx, float hy,
                 const Material& top, const Material& legs, uint16_t instance = 0) {
  out.push_back(box(top_center, {hx, hy, 0.02f}, top, instance));
  const float lh = (top_center.z() - 0.02f) / 2;
  for (int sx : {-1, 1}) {
    for (int sy : {-1, 1}) {
      out.push_back(box({top_center.x() + sx * (hx - 0.05f), top_center.y() + sy * (hy - 0.05f), lh},
                        {0.025f, 0.025f, lh}, legs, instance));
    }
  }
}

// Posture of a person in body coordinates (x forward, y left, z up, origin on
// the floor below the pelvis).
struct Posture {
  float hip_height;
  float thigh[2], shin[2];           // swing angles from vertical (forward > 0)
  float upper_arm[2], forearm[2];
};

struct PersonLook {
  Material shirt, trousers, skin, hair;
};

// A walker's look: shirt, trousers and hair colours (RGB), the walkers' common
// skin; the four materials seeded s + 1 ... s + 4.
PersonLook walkerLook(const Eigen::Vector3f& shirt, const Eigen::Vector3f& trousers, const Eigen::Vector3f& hair,
                      uint32_t& s) {
  PersonLook look;
  look.shirt = material(shirt.x(), shirt.y(), shirt.z(), 0.05f, 0.75f, ++s);
  look.trousers = material(trousers.x(), trousers.y(), trousers.z(), 0.05f, 0.6f, ++s);
  look.skin = material(0.88f, 0.7f, 0.58f, 0.04f, 0.35f, ++s);
  look.hair = material(hair.x(), hair.y(), hair.z(), 0.03f, 0.5f, ++s);
  return look;
}

// One limb segment hanging from `pivot` (body frame), swung forward by `angle`.
Eigen::Vector3f appendLimb(std::vector<Box>& out, const Eigen::Vector3f& pivot, float angle,
                           float length, float half_w, const Material& m, uint16_t id,
                           const Eigen::Matrix3f& R_wb, const Eigen::Vector3f& root) {
  const Eigen::Matrix3f R = rotY(-angle);  // -angle: positive swings the limb towards +x
  const Eigen::Vector3f center = pivot + R * Eigen::Vector3f(0, 0, -length / 2);
  out.push_back(box(root + R_wb * center, {half_w, half_w, length / 2}, m, id, R_wb * R));
  return pivot + R * Eigen::Vector3f(0, 0, -length);
}

void appendPerson(std::vector<Box>& out, const Posture& p, const PersonLook& look,
                  const Eigen::Vector3f& root, float heading, uint16_t id) {
  const Eigen::Matrix3f R = rotZ(heading);
  const float h = p.hip_height;
  out.push_back(box(root + R * Eigen::Vector3f(0, 0, h + 0.28f), {0.11f, 0.19f, 0.28f},
                    look.shirt, id, R));
  out.push_back(box(root + R * Eigen::Vector3f(0, 0, h + 0.69f), {0.10f, 0.085f, 0.11f},
                    look.skin, id, R));
  out.push_back(box(root + R * Eigen::Vector3f(-0.02f, 0, h + 0.79f), {0.11f, 0.09f, 0.03f},
                    look.hair, id, R));
  for (int side = 0; side < 2; ++side) {
    const float y = side == 0 ? 0.1f : -0.1f;
    const Eigen::Vector3f knee =
        appendLimb(out, {0, y, h}, p.thigh[side], 0.46f, 0.065f, look.trousers, id, R, root);
    appendLimb(out, knee, p.shin[side], 0.44f, 0.055f, look.trousers, id, R, root);
    const float ys = side == 0 ? 0.25f : -0.25f;
    const Eigen::Vector3f elbow = appendLimb(out, {0, ys, h + 0.52f}, p.upper_arm[side], 0.30f,
                                             0.05f, look.shirt, id, R, root);
    appendLimb(out, elbow, p.forearm[side], 0.27f, 0.04f, look.skin, id, R, root);
  }
}

Posture walkingPosture(float phase) {
  Posture p;
  const float s = std::sin(phase);
  p.hip_height = 0.92f + 0.015f * std::abs(std::cos(phase));
  for (int side = 0; side < 2; ++side) {
    const float sgn = side == 0 ? 1.0f : -1.0f;
    const float swing = 0.42f * sgn * s;
    const float knee = 0.55f * std::max(0.0f, sgn * std::sin(phase + 1.2f));
    p.thigh[side] = swing;
    p.shin[side] = swing - knee;
    p.upper_arm[side] = -0.35f * sgn * s;
    p.forearm[side] = p.upper_arm[side] + 0.35f;
  }
  return p;
}

Posture seatedPosture() {
  Posture p;
  p.hip_height = 0.48f;
  for (int side = 0; side < 2; ++side) {
    p.thigh[side] = 1.5f;
    p.shin[side] = 0.1f;
    p.upper_arm[side] = 0.45f;
    p.forearm[side] = 1.45f;
  }
  return p;
}

// Triangle wave in [0, 1] with the given period.
double triangle(double t, double period) {
  const double u = std::fmod(t / period, 1.0);
  return u < 0.5 ? 2 * u : 2 - 2 * u;
}

Eigen::Isometry3d lookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - eye).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = eye;
  return T;
}

// Walking person: back and forth along x at y = 1.75 m, 0.7 m/s.
constexpr double kWalkSpeed = 0.7, kWalkX0 = -1.0, kWalkX1 = 1.3, kWalkY = 0.8;
// Crowd: three walkers cross the view at 0.75, 1.15 and 1.9 m from the camera's
// base (y = -1.4), each on its own speed and phase, turning outside the view.
struct CrowdWalker {
  uint16_t id;
  double y, x0, x1, speed, phase_s;
};
constexpr CrowdWalker kCrowdWalkers[] = {{1, -0.65, -2.2, 2.2, 0.8, 0.0},
                                         {5, -0.25, -2.3, 2.3, 0.6, 4.0},
                                         {6, 0.5, -2.4, 2.4, 0.9, 1.5}};
// Carried box: rests 3 s on the floor, is carried 3 s to the cabinet, rests
// 3 s, is carried back (period 12 s).
constexpr double kBoxPeriod = 12.0;
// The companion's circle: 0.8 m beyond the loop camera's (0.5 m).
constexpr double kCompanionRadius = 1.3;

}  // namespace

std::vector<std::string> scenarioNames() {
  std::vector<std::string> names;
  for (const char* c : {"walking", "sitting", "empty", "crowd"}) {
    for (const char* m : {"static", "xyz", "rpy", "halfsphere", "loop"}) {
      if (std::string(c) == "crowd" && std::string(m) == "loop") continue;  // its walkers cross the circle
      names.push_back(std::string(c) + "_" + m);
    }
  }
  names.push_back("companion_loop");  // walks ahead of the loop camera: no other motion
  return names;
}

void parseScenario(const std::string& name, SceneContent& content, CameraMotion& motion) {
  const auto sep = name.find('_');
  const std::string c = name.substr(0, sep);
  const std::string m = sep == std::string::npos ? "" : name.substr(sep + 1);
  bool ok = true;
  if (c == "walking") content = SceneContent::kWalking;
  else if (c == "sitting") content = SceneContent::kSitting;
  else if (c == "empty") content = SceneContent::kEmpty;
  else if (c == "crowd") content = SceneContent::kCrowd;
  else if (c == "companion" && m == "loop") content = SceneContent::kCompanion;
  else ok = false;
  if (m == "static") motion = CameraMotion::kStatic;
  else if (m == "xyz") motion = CameraMotion::kXyz;
  else if (m == "rpy") motion = CameraMotion::kRpy;
  else if (m == "halfsphere") motion = CameraMotion::kHalfsphere;
  else if (m == "loop" && c != "crowd") motion = CameraMotion::kLoop;
  else ok = false;
  if (!ok) {
    std::string list;
    for (const auto& n : scenarioNames()) list += (list.empty() ? "" : ", ") + n;
    throw Error("unknown scenario '" + name + "' (valid: " + list + ")");
  }
}

SyntheticScene::SyntheticScene(SceneContent content, CameraMotion motion, uint32_t seed)
    : content_(content), motion_(motion), seed_(seed) {
  uint32_t s = seed * 1000u;
  auto& b = static_boxes_;
  // Room shell (seen from inside): floor tiles, plastered walls.
  Box room = box({0, 0.4f, 1.35f}, {2.6f, 2.6f, 1.35f}, material(0.78f, 0.74f, 0.68f, 0.30f, 0.55f, ++s));
  room.inside = true;
  b.push_back(room);
  b.push_back(box({0, 0.6f, 0.003f}, {1.1f, 0.8f, 0.003f}, material(0.6f, 0.25f, 0.2f, 0.09f, 0.8f, ++s)));  // rug
  // Posters on the back wall (y = 3.0) and the side walls (x = +-2.6).
  b.push_back(box({-1.2f, 2.99f, 1.6f}, {0.45f, 0.01f, 0.35f}, material(0.3f, 0.5f, 0.8f, 0.07f, 0.9f, ++s)));
  b.push_back(box({1.4f, 2.99f, 1.7f}, {0.35f, 0.01f, 0.45f}, material(0.8f, 0.7f, 0.3f, 0.06f, 0.9f, ++s)));
  b.push_back(box({-2.59f, 0.2f, 1.5f}, {0.01f, 0.5f, 0.4f}, material(0.4f, 0.7f, 0.4f, 0.08f, 0.9f, ++s)));
  b.push_back(box({2.59f, 0.0f, 1.4f}, {0.01f, 0.6f, 0.35f}, material(0.7f, 0.4f, 0.6f, 0.07f, 0.9f, ++s)));
  b.push_back(box({2.59f, -1.4f, 1.6f}, {0.01f, 0.4f, 0.4f}, material(0.5f, 0.5f, 0.8f, 0.08f, 0.9f, ++s)));
  b.push_back(box({-2.59f, -1.3f, 1.3f}, {0.01f, 0.45f, 0.5f}, material(0.8f, 0.5f, 0.3f, 0.07f, 0.9f, ++s)));
  // Shelf with books against the back wall, a cabinet, a pillar.
  b.push_back(box({0.0f, 2.84f, 0.9f}, {0.55f, 0.15f, 0.9f}, material(0.55f, 0.4f, 0.25f, 0.05f, 0.85f, ++s)));
  b.push_back(box({1.9f, 1.2f, 0.425f}, {0.3f, 0.3f, 0.425f}, material(0.85f, 0.85f, 0.8f, 0.1f, 0.6f, ++s)));
  b.push_back(box({-0.95f, 2.6f, 0.6f}, {0.15f, 0.15f, 0.6f}, material(0.3f, 0.55f, 0.3f, 0.05f, 0.8f, ++s)));
  // Desk A against the left wall (the seated person works there), desk B with
  // a monitor and books in front of the back wall.
  const Material wood = material(0.65f, 0.5f, 0.35f, 0.08f, 0.6f, ++s);
  const Material metal = material(0.35f, 0.35f, 0.38f, 0.05f, 0.5f, ++s);
  appendTable(b, {-2.1f, 1.2f, 0.74f}, 0.45f, 0.7f, wood, metal);
  appendTable(b, {1.3f, 2.45f, 0.74f}, 0.7f, 0.35f, wood, metal);
  b.push_back(box({1.3f, 2.55f, 1.0f}, {0.27f, 0.03f, 0.18f}, material(0.2f, 0.2f, 0.25f, 0.04f, 0.9f, ++s)));
  b.push_back(box({0.85f, 2.35f, 0.82f}, {0.12f, 0.09f, 0.06f}, material(0.8f, 0.2f, 0.2f, 0.03f, 0.9f, ++s)));
  b.push_back(box({-2.1f, 1.5f, 0.86f}, {0.18f, 0.12f, 0.1f}, material(0.2f, 0.3f, 0.7f, 0.03f, 0.9f, ++s)));

  if (content_ != SceneContent::kEmpty) {
    instances_.push_back({kSeatedPerson, "person", 0, "prior_dynamic", "still"});
    instances_.push_back({kChair, "chair", 56, "movable", "still"});
    // Chair under the seated person (facing -x, towards desk A).
    const Material chair = material(0.25f, 0.3f, 0.45f, 0.06f, 0.7f, ++s);
    appendTable(b, {-1.35f, 1.2f, 0.45f}, 0.22f, 0.22f, chair, metal, kChair);
    b.push_back(box({-1.12f, 1.2f, 0.72f}, {0.02f, 0.22f, 0.25f}, chair, kChair));
    PersonLook look{material(0.85f, 0.3f, 0.25f, 0.05f, 0.7f, ++s),
                    material(0.2f, 0.25f, 0.4f, 0.05f, 0.6f, ++s),
                    material(0.9f, 0.72f, 0.6f, 0.04f, 0.35f, ++s),
                    material(0.15f, 0.1f, 0.08f, 0.03f, 0.5f, ++s)};
    appendPerson(b, seatedPosture(), look, {-1.38f, 1.2f, 0.0f}, static_cast<float>(kPi), kSeatedPerson);
  }
  if (content_ == SceneContent::kWalking) {
    instances_.insert(instances_.begin(), {kWalkingPerson, "person", 0, "prior_dynamic", "walking"});
    instances_.insert(instances_.begin() + 1, {kCarriedBox, "box", -1, "static", "carried"});
  }
  if (content_ == SceneContent::kCrowd) {
    for (const CrowdWalker& w : kCrowdWalkers) instances_.push_back({w.id, "person", 0, "prior_dynamic", "walking"});
  }
  if (content_ == SceneContent::kCompanion) {
    instances_.insert(instances_.begin(), {kWalkingPerson, "person", 0, "prior_dynamic", "walking"});
  }
}

Eigen::Vector3d SyntheticScene::carriedBoxPosition(double t) const {
  const Eigen::Vector3d floor(-0.3, 0.3, 0.15), cabinet(1.9, 1.2, 1.0);
  const double u = std::fmod(t, kBoxPeriod);
  auto carry = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b, double s) {
    const double e = 0.5 - 0.5 * std::cos(kPi * s);  // eased: starts and stops smoothly
    Eigen::Vector3d p = a + (b - a) * e;
    p.z() += 0.55 * std::sin(kPi * s);  // lifted while carried
    return p;
  };
  if (u < 3) return floor;
  if (u < 6) return carry(floor, cabinet, (u - 3) / 3);
  if (u < 9) return cabinet;
  return carry(cabinet, floor, (u - 9) / 3);
}

void SyntheticScene::appendCrowd(double t, std::vector<Box>& boxes) const {
  uint32_t s = seed_ * 1000u + 700u;
  for (const CrowdWalker& w : kCrowdWalkers) {
    const double span = w.x1 - w.x0, period = 2 * span / w.speed, u = t + w.phase_s;
    const double x = w.x0 + span * triangle(u, period);
    const bool forward = std::fmod(u / period, 1.0) < 0.5;
    const float phase = static_cast<float>(2 * kPi * w.speed * u / 1.3);
    const float tint = 0.15f * static_cast<float>(w.id % 3);
    const PersonLook look = walkerLook({0.3f + tint, 0.45f, 0.6f - tint}, {0.25f, 0.22f + tint, 0.3f},
                                       {0.2f + tint, 0.15f, 0.1f}, s);
    appendPerson(boxes, walkingPosture(phase), look,
                 Eigen::Vector3f(static_cast<float>(x), static_cast<float>(w.y), 0.0f),
                 forward ? 0.0f : static_cast<float>(kPi), w.id);
  }
}

void SyntheticScene::appendCompanion(double t, std::vector<Box>& boxes) const {
  // On a circle of radius kCompanionRadius about the loop camera's centre,
  // at the camera's own angle: always ahead of it, 0.8 m, walking
  // counter-clockwise with it (0.58 m/s), in front of each wall in turn.
  const double a = kPi / 2 + 2 * kPi * t / kLoopPeriodSeconds;
  const double x = kCompanionRadius * std::cos(a), y = 0.4 + kCompanionRadius * std::sin(a);
  const double speed = 2 * kPi * kCompanionRadius / kLoopPeriodSeconds;
  const float phase = static_cast<float>(2 * kPi * speed * t / 1.3);  // 1.3 m stride
  uint32_t s = seed_ * 1000u + 800u;
  const PersonLook look = walkerLook({0.75f, 0.2f, 0.3f}, {0.2f, 0.22f, 0.3f}, {0.25f, 0.15f, 0.1f}, s);
  appendPerson(boxes, walkingPosture(phase), look, Eigen::Vector3f(static_cast<float>(x), static_cast<float>(y), 0.0f),
               static_cast<float>(a + kPi / 2), kWalkingPerson);
}

void SyntheticScene::appendDynamic(double t, std::vector<Box>& boxes) const {
  if (content_ == SceneContent::kCrowd) return appendCrowd(t, boxes);
  if (content_ == SceneContent::kCompanion) return appendCompanion(t, boxes);
  if (content_ != SceneContent::kWalking) return;
  const double span = kWalkX1 - kWalkX0;
  const double period = 2 * span / kWalkSpeed;
  const double x = kWalkX0 + span * triangle(t, period);
  const bool forward = std::fmod(t / period, 1.0) < 0.5;
  const float phase = static_cast<float>(2 * kPi * kWalkSpeed * t / 1.3);  // 1.3 m stride
  uint32_t s = seed_ * 1000u + 500u;
  const PersonLook look = walkerLook({0.2f, 0.55f, 0.35f}, {0.3f, 0.28f, 0.25f}, {0.3f, 0.2f, 0.1f}, s);
  appendPerson(boxes, walkingPosture(phase), look,
               Eigen::Vector3f(static_cast<float>(x), static_cast<float>(kWalkY), 0.0f),
               forward ? 0.0f : static_cast<float>(kPi), kWalkingPerson);
  const Eigen::Vector3d p = carriedBoxPosition(t);
  const float yaw = static_cast<float>(0.6 * (p.z() - 0.15));
  boxes.push_back(box(p.cast<float>(), {0.15f, 0.15f, 0.15f},
                      material(0.75f, 0.6f, 0.35f, 0.05f, 0.85f, ++s), kCarriedBox, rotZ(yaw)));
}

std::vector<Box> SyntheticScene::boxesAt(double t) const {
  std::vector<Box> boxes = static_boxes_;
  appendDynamic(t, boxes);
  return boxes;
}

std::vector<Box> SyntheticScene::instanceBoxesAt(uint16_t id, double t) const {
  std::vector<Box> out;
  for (const Box& b : boxesAt(t)) {
    if (b.instance == id) out.push_back(b);
  }
  return out;
}

bool SyntheticScene::isMoving(uint16_t id, double t) const {
  if (content_ == SceneContent::kCrowd) return id == kWalkingPerson || id == kCrowdPerson2 || id == kCrowdPerson3;
  if (content_ == SceneContent::kCompanion) return id == kWalkingPerson;
  if (content_ != SceneContent::kWalking) return false;
  if (id == kWalkingPerson) return true;  // walks without pause, turns on the spot
  if (id == kCarriedBox) {
    // Causal, as a camera can see it: moving at t when it moved during the
    // last 10 ms. (A central difference would flag the frame at a carry's start
    // moving while its image still shows the box exactly at rest.)
    const double dt = 0.01;
    return (carriedBoxPosition(t) - carriedBoxPosition(t - dt)).norm() / dt > 0.05;
  }
  return false;
}

Eigen::Isometry3d SyntheticScene::cameraPose(double t) const {
  const Eigen::Vector3d base(0.0, -1.4, 1.3);
  const double w = 2 * kPi;
  switch (motion_) {
    case CameraMotion::kStatic: {
      // A hand-held-still camera: millimetre tremor, as in TUM *_static.
      const Eigen::Vector3d eye =
          base + 0.002 * Eigen::Vector3d(std::sin(w * t / 3), std::sin(w * t / 4.1), std::sin(w * t / 5.3));
      return lookAt(eye, eye + Eigen::Vector3d(0, 1, -0.12));
    }
    case CameraMotion::kXyz: {
      const Eigen::Vector3d eye =
          base + Eigen::Vector3d(0.4 * std::sin(w * t / 7), 0.25 * std::sin(w * t / 5 + 0.7),
                                 0.15 * std::sin(w * t / 6));
      return lookAt(eye, eye + Eigen::Vector3d(0, 1, -0.12));
    }
    case CameraMotion::kRpy: {
      Eigen::Isometry3d T = lookAt(base, base + Eigen::Vector3d(0, 1, -0.12));
      const double roll = 0.26 * std::sin(w * t / 7), pitch = 0.2 * std::sin(w * t / 5),
                   yaw = 0.35 * std::sin(w * t / 6);
      // Rotations about the camera's own axes: z (roll), x (pitch), y (yaw).
      T.linear() = T.linear() * Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) *
                   Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()) *
                   Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ());
      return T;
    }
    case CameraMotion::kHalfsphere: {
      const Eigen::Vector3d center(0.2, 1.6, 0.9);
      const double r = 2.9;
      const double az = -kPi / 2 + 0.6 * std::sin(w * t / 10);
      const double el = 0.12 + 0.25 * (0.5 - 0.5 * std::cos(w * t / 7));
      const Eigen::Vector3d eye =
          center + r * Eigen::Vector3d(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az), std::sin(el));
      return lookAt(eye, center);
    }
    case CameraMotion::kLoop: {
      // Around the room's centre, facing outward: at t = 0 towards +y (the
      // walking person's path at y = 1.75 m), turning counter-clockwise.
      const Eigen::Vector3d center(0.0, 0.4, 1.3);
      const double a = kPi / 2 + w * t / kLoopPeriodSeconds;
      const Eigen::Vector3d out(std::cos(a), std::sin(a), 0.0);
      const Eigen::Vector3d eye = center + 0.5 * out + Eigen::Vector3d(0, 0, 0.08 * std::sin(w * t / 7));
      return lookAt(eye, eye + out + Eigen::Vector3d(0, 0, -0.12));
    }
  }
  return Eigen::Isometry3d::Identity();
}

}  // namespace geoyolo::synth
