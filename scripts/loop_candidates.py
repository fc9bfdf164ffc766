#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Precision and recall of loop candidates against the ground truth.

usage: scripts/loop_candidates.py RUN_DIR GROUNDTRUTH [--max-apart M] [--max-angle DEG] [--min-gap S]

RUN_DIR is a `scripts/geoyolo run` output folder with loop_candidates.csv and
keyframe_trajectory.txt; GROUNDTRUTH a TUM file in the camera convention (the
synthetic sequences). A pair of keyframes is a true revisit when the
ground-truth cameras are at most --max-apart metres apart (0.5), their optical
axes at most --max-angle degrees apart (40) and their stamps at least
--min-gap seconds apart (5: nearer in time, the two views are neighbours,
not a loop). For each stage a candidate reached (the database's candidates,
those consistent over keyframes, those verified) it prints the precision
(true revisits among the candidates that are not neighbouring views) and
the recall (keyframes with a true
revisit among older keyframes for which the stage proposed one)."""
import argparse
import csv
import os
import sys

import numpy as np


def quat_to_axis(qx, qy, qz, qw):
    # Third column of the rotation matrix: the optical axis in the world.
    return np.array([2 * (qx * qz + qy * qw), 2 * (qy * qz - qx * qw), 1 - 2 * (qx * qx + qy * qy)])


def load_tum(path):
    rows = []
    with open(path) as f:
        for line in f:
            if not line.strip() or line.startswith('#'):
                continue
            v = [float(x) for x in line.split()]
            if len(v) != 8:
                sys.exit(f"{path}: a line without 8 numbers: {line.strip()}")
            rows.append((v[0], np.array(v[1:4]), quat_to_axis(*v[4:8])))
    if not rows:
        sys.exit(f"{path}: no poses")
    rows.sort(key=lambda r: r[0])
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('run_dir')
    ap.add_argument('groundtruth')
    ap.add_argument('--max-apart', type=float, default=0.5)
    ap.add_argument('--max-angle', type=float, default=40.0)
    ap.add_argument('--min-gap', type=float, default=5.0)
    a = ap.parse_args()
    cand_path = os.path.join(a.run_dir, 'loop_candidates.csv')
    kf_path = os.path.join(a.run_dir, 'keyframe_trajectory.txt')
    for p in (cand_path, kf_path, a.groundtruth):
        if not os.path.isfile(p):
            sys.exit(f"loop_candidates.py: {p} not found (a run with loop detection writes loop_candidates.csv)")
    gt = load_tum(a.groundtruth)
    gt_stamps = np.array([r[0] for r in gt])

    def truth(stamp):
        i = int(np.argmin(np.abs(gt_stamps - stamp)))
        if abs(gt_stamps[i] - stamp) > 0.02:
            sys.exit(f"no groundtruth within 0.02 s of {stamp:.6f}")
        return gt[i][1], gt[i][2]

    def revisit(s1, s2):
        if abs(s1 - s2) < a.min_gap:
            return False
        (p1, z1), (p2, z2) = truth(s1), truth(s2)
        angle = np.degrees(np.arccos(np.clip(np.dot(z1, z2) / (np.linalg.norm(z1) * np.linalg.norm(z2)), -1, 1)))
        return np.linalg.norm(p1 - p2) <= a.max_apart and angle <= a.max_angle

    stages = ['database', 'consistent', 'verified']
    by_stage = {s: [] for s in stages}
    with open(cand_path) as f:
        for row in csv.DictReader(f):
            rank = stages.index(row['stage'])
            for s in stages[:rank + 1]:  # a verified candidate was also consistent and in the database
                by_stage[s].append((float(row['keyframe_stamp']), float(row['candidate_stamp'])))
    # Every keyframe: the kept ones, and the culled ones that asked for candidates.
    keyframes = sorted({r[0] for r in load_tum(kf_path)} | {k for k, _ in by_stage['database']})
    # Keyframes whose place an older keyframe saw: what a detector should find.
    should = {k for k in keyframes if any(revisit(k, o) for o in keyframes if o < k)}
    print(f"{len(keyframes)} keyframes, {len(should)} with a true revisit among older keyframes "
          f"(apart <= {a.max_apart} m, axes <= {a.max_angle} deg, >= {a.min_gap} s before)")
    # A candidate less than --min-gap before its keyframe is a neighbouring
    # view, not a place come back to: neither a true nor a false loop.
    print("| stage | candidates | true revisits | neighbours | false | precision | keyframes with a true candidate | recall |")
    print("|---|---|---|---|---|---|---|---|")
    for s in stages:
        pairs = by_stage[s]
        true_pairs = [p for p in pairs if revisit(*p)]
        neighbours = [p for p in pairs if abs(p[0] - p[1]) < a.min_gap]
        false = len(pairs) - len(true_pairs) - len(neighbours)
        found = {k for k, _ in true_pairs}
        precision = len(true_pairs) / (len(true_pairs) + false) if true_pairs or false else float('nan')
        recall = len(found & should) / len(should) if should else float('nan')
        print(f"| {s} | {len(pairs)} | {len(true_pairs)} | {len(neighbours)} | {false} | {precision:.3f} | "
              f"{len(found & should)} | {recall:.3f} |")


if __name__ == '__main__':
    main()
