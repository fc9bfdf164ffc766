#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Keyframes per 100 frames of a run, in frames with people in view and in
frames without, from the run's keyframe_trajectory.txt (keyframes kept after
culling) and a masks folder written by `geoyolo_detect --masks-out` (or a
synthetic sequence's masks/ with its objects.json).

usage: scripts/keyframe_rates.py <run-dir> <dataset-folder> <masks-dir> [--min-share 0.10]
"""

import argparse
import json
import os
import sys

import cv2
import numpy as np


def stamps(path):
    with open(path) as f:
        return [float(l.split()[0]) for l in f if l.strip() and not l.startswith("#")]


def person_share(masks_dir, stamp_name):
    png = os.path.join(masks_dir, stamp_name + ".png")
    js = os.path.join(masks_dir, stamp_name + ".json")
    if not os.path.exists(png):
        return None
    labels = cv2.imread(png, cv2.IMREAD_UNCHANGED)
    persons = []
    if os.path.exists(js):
        with open(js) as f:
            persons = [i["id"] for i in json.load(f)["instances"] if i.get("class_name") == "person"]
    if not persons:
        return 0.0
    return float(np.isin(labels, persons).mean())


def main():
    ap = argparse.ArgumentParser(description="keyframes per 100 frames with and without people in view")
    ap.add_argument("run")
    ap.add_argument("dataset")
    ap.add_argument("masks")
    ap.add_argument("--min-share", type=float, default=0.10, help="person pixels for 'people in view'")
    a = ap.parse_args()
    kf_path = os.path.join(a.run, "keyframe_trajectory.txt")
    for p in (kf_path, os.path.join(a.dataset, "rgb.txt"), a.masks):
        if not os.path.exists(p):
            sys.exit(f"keyframe_rates: error: {p} does not exist")
    with open(os.path.join(a.dataset, "rgb.txt")) as f:
        frames = [(float(l.split()[0]), os.path.splitext(os.path.basename(l.split()[1]))[0])
                  for l in f if l.strip() and not l.startswith("#")]
    kfs = stamps(kf_path)
    counts = {True: [0, 0], False: [0, 0]}  # people in view -> [frames, keyframes]
    missing = 0
    for stamp, name in frames:
        share = person_share(a.masks, name)
        if share is None:
            missing += 1
            continue
        people = share >= a.min_share
        counts[people][0] += 1
        counts[people][1] += any(abs(k - stamp) < 1e-4 for k in kfs)
    print(f"{a.run}: {len(kfs)} keyframes kept over {len(frames)} frames")
    for people in (False, True):
        n, k = counts[people]
        rate = 100.0 * k / n if n else float("nan")
        print(f"  {'people in view' if people else 'no people in view':<18} (person pixels {'>=' if people else '<'} "
              f"{a.min_share:.0%}): {n:4d} frames, {k:3d} keyframes, {rate:5.1f} per 100 frames")
    if missing:
        print(f"  ({missing} frames without a mask file left out)")


if __name__ == "__main__":
    main()
