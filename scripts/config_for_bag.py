#!/usr/bin/python3
"""Prints the config/*.yaml whose camera matches a bag's camera_info.

usage: config_for_bag.py BAG CONFIG_DIR [--topic /camera/rgb/camera_info]

scripts/geoyolo guesses a config from the data's name (bonn, fr1, ...); a
renamed bag ran with the wrong camera. The camera_info the bag carries says
which camera it is: the config whose image size matches and whose fx, fy,
cx, cy lie within 1 px of it is printed. Nothing is printed (exit 0) when the
bag has no camera_info, when it holds the uncalibrated OpenNI defaults (fx
525, cx 319.5, as in the official TUM bags: the name decides then) or when no
config matches. Exit 2 on a bag that cannot be read.
"""
import argparse
import glob
import os
import sys

import rosbag
import yaml

OPENNI_DEFAULT = (640, 480, 525.0, 525.0, 319.5, 239.5)


def recorded_camera(bag_path, topic):
    with rosbag.Bag(bag_path) as bag:
        for _, msg, _ in bag.read_messages(topics=[topic]):
            k = list(msg.K)
            if k[0] <= 0:
                return None  # an all-zero K: uncalibrated
            return (int(msg.width), int(msg.height), k[0], k[4], k[2], k[5]), list(msg.D)
    return None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag")
    ap.add_argument("config_dir")
    ap.add_argument("--topic", default="/camera/rgb/camera_info")
    a = ap.parse_args()
    try:
        found = recorded_camera(a.bag, a.topic)
    except Exception as e:  # rosbag raises several types for a corrupt file
        print("config_for_bag: cannot read %s: %s" % (a.bag, e), file=sys.stderr)
        return 2
    if found is None:
        return 0
    cam, dist = found
    if cam == OPENNI_DEFAULT and not any(dist):
        return 0
    best, best_d = None, 1.0
    for path in sorted(glob.glob(os.path.join(a.config_dir, "*.yaml"))):
        with open(path) as f:
            c = (yaml.safe_load(f) or {}).get("camera")
        if not isinstance(c, dict) or (c.get("width"), c.get("height")) != cam[:2]:
            continue
        d = max(abs(float(c[k]) - v) for k, v in zip(("fx", "fy", "cx", "cy"), cam[2:]))
        if d <= best_d:
            best, best_d = path, d
    if best:
        print(best)
    return 0


if __name__ == "__main__":
    sys.exit(main())
