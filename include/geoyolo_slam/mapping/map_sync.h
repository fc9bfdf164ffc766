// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <string>
#include <cstdint>
#include <unordered_map>
#include <unordered_set>
#include <utility>
#include <vector>

#include "geoyolo_slam/camera/pinhole_camera.h"
#include "geoyolo_slam/features/feature_set.h"
#include "geoyolo_slam/map/map.h"
#include "geoyolo_slam/map/tracked_object.h"
#include "geoyolo_slam/mapping/replica_protocol.h"

/// The operations on the two replicas (the packet types and who owns what:
/// mapping/replica_protocol.h).
namespace geoyolo::mapping {

/// Re-weighs the covisibility of every active keyframe from its points, in
/// keyframe order (a loop correction's fusion changed associations all over
/// the map). Both replicas call it at the same point. Under the map lock.
void refreshAllConnections(map::Map& map);

/// Tracking side: the snapshot of `map`. Under the map lock.
MapSnapshot takeMapSnapshot(const map::Map& map);

/// Local-mapping side: rebuilds the snapshot's map in `map`, which must be
/// empty. Throws geoyolo::Error on an inconsistent snapshot (`map` is then
/// left partly built: throw it away). Under the map lock.
void loadMapSnapshot(const MapSnapshot& snapshot, map::Map& map, const camera::PinholeCamera& cam);

/// Adds `kf` as an observation to the points its features match (points it
/// created itself excepted), refreshes their descriptor, normal and range,
/// and links it into the covisibility graph. Returns the points the keyframe
/// created (already observed by it). Local mapping's first step, and the
/// tracking replica's own insertion. Under the map lock.
std::vector<map::MapPointPtr> connectKeyFrame(const map::KeyFramePtr& kf, const features::ScaleInfo& scales);

/// Tracking side: the packet for a keyframe just made. Statuses cover the
/// keyframe's points and every point tracking looked for since frame
/// `since_frame` (its local map) or in `also` (keyframes that got late
/// masks). Under the map lock.
KeyFramePacket packKeyFrame(const map::KeyFrame& kf, const map::Map& map, uint64_t since_frame,
                            const std::vector<uint64_t>& also = {});

/// Local-mapping side: applies the statuses and builds the keyframe in `map`
/// (points it names that local mapping has erased are followed through
/// `replaced`, erased id -> survivor id, or dropped). The caller then runs LocalMapper on it. Under the
/// map lock. Throws geoyolo::Error on an inconsistent packet.
map::KeyFramePtr unpackKeyFrame(const KeyFramePacket& packet, map::Map& map, const camera::PinholeCamera& cam,
                                const features::ScaleInfo& scales,
                                const std::unordered_map<uint64_t, uint64_t>& replaced);

/// Local-mapping side, after processing `kf`: poses of all keyframes, the
/// keyframes local mapping touched (the new one, its local BA window, fusion
/// targets, culled ones) with their points, and the erased points.
/// `reported_bad` remembers which culled keyframes were already sent.
/// `whole_map`: every active keyframe counts as touched, with all its points
/// (after a loop correction, which moves them all).
MapUpdatePacket collectMapUpdate(const map::Map& map, const map::KeyFrame& kf, std::vector<ErasedPoint> erased,
                                 std::unordered_set<uint64_t>& reported_bad, bool whole_map = false);

/// Tracking side: applies an update to the replica. Keyframes it does not
/// know are skipped; points named in associations but absent are created.
/// Under the map lock. Returns the number of keyframes whose associations
/// were replaced.
size_t applyMapUpdate(const MapUpdatePacket& update, map::Map& map);

}  // namespace geoyolo::mapping

namespace geoyolo::mapping {

/// The first difference between two replicas of a map (keyframes: pose,
/// culled flag, associations, spanning-tree parent, covisibility; points:
/// position, descriptor, normal, range, tracking counters, belief,
/// observations), or "" when they agree. Tracking's replica holds the
/// keyframes local mapping has not answered yet: keyframes above
/// `up_to_keyframe` and the points only they observe are not compared.
/// `counters`: compare the tracking counters too. For tests and diagnostics;
/// under both maps' locks.
std::string replicaDifference(const map::Map& a, const map::Map& b, uint64_t up_to_keyframe, bool counters = true);

}  // namespace geoyolo::mapping
