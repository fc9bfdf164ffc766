#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Plays a dataset at 1x through the whole ROS graph N times (the launch
file's defaults, as a user runs it) and prints ATE (median, min, max), frames
tracked, mask delay, keyframes and tracking ms per frame.

Called by `scripts/geoyolo bench live`, which builds the workspace and sources
it first; runs on Debian's python3."""

import argparse
import csv
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile


def fail(msg):
    print(f"bench live: error: {msg}", file=sys.stderr)
    sys.exit(1)


def count_frames(dataset):
    if dataset.endswith(".bag"):
        return None
    path = os.path.join(dataset, "rgb.txt")
    with open(path) as f:
        return sum(1 for line in f if line.strip() and not line.startswith("#"))


def count_poses(path):
    if not os.path.exists(path):
        return 0
    with open(path) as f:
        return sum(1 for line in f if line.strip() and not line.startswith("#"))


def timing_row(path, stage):
    if not os.path.exists(path):
        return None
    with open(path) as f:
        for row in csv.DictReader(f):
            if row["stage"] == stage:
                return row
    return None


def launch_for(config):
    name = os.path.basename(config)
    if name.startswith("bonn"):
        return "bonn.launch", "dataset"
    if name.startswith("tum"):
        return "tum.launch", "dataset"
    return "slam.launch", "source"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", help="TUM/Bonn folder or TUM-layout bag")
    ap.add_argument("--config", required=True)
    ap.add_argument("--model", required=True, help="YOLOv8-seg ONNX")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--bin", required=True, help="folder of the geoyolo binaries")
    ap.add_argument("--bonn-gt", action="store_true", help="groundtruth holds Bonn marker poses")
    ap.add_argument("--out", default="", help="keep each run's outputs here (default: a temporary folder)")
    ap.add_argument("--timeout-s", type=float, default=600)
    ap.add_argument("--arg", action="append", default=[], dest="launch_args",
                    help="an extra name:=value launch argument (repeatable; default: none)")
    a = ap.parse_args()
    if a.runs < 1:
        fail("--runs must be at least 1")
    for p in (a.dataset, a.config, a.model):
        if not os.path.exists(p):
            fail(f"{p} does not exist")
    gt = None if a.dataset.endswith(".bag") else os.path.join(a.dataset, "groundtruth.txt")
    total = count_frames(a.dataset)
    launch, source_arg = launch_for(a.config)
    base = a.out or tempfile.mkdtemp(prefix="geoyolo_bench_live_")
    os.makedirs(base, exist_ok=True)
    env = dict(os.environ)
    env["ROS_MASTER_URI"] = "http://localhost:11499"  # our own master: never a user's graph
    rows = []
    for k in range(a.runs):
        out = os.path.join(base, f"run{k + 1}")
        shutil.rmtree(out, ignore_errors=True)
        cmd = ["roslaunch", "-p", "11499", "geoyolo_slam", launch, f"{source_arg}:={os.path.abspath(a.dataset)}",
               f"config:={os.path.abspath(a.config)}", f"model:={os.path.abspath(a.model)}", "rviz:=false",
               f"output_dir:={out}"] + a.launch_args
        with open(out + ".log", "w") as log:
            try:
                subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, timeout=a.timeout_s, check=False)
            except subprocess.TimeoutExpired:
                fail(f"run {k + 1} took longer than {a.timeout_s} s (log: {out}.log)")
        traj = os.path.join(out, "trajectory.txt")
        if not os.path.exists(traj):
            fail(f"run {k + 1} wrote no trajectory (log: {out}.log)")
        ate = None
        if gt and os.path.exists(gt):
            js = os.path.join(out, "ate.json")
            ev = [os.path.join(a.bin, "geoyolo_evaluate"), gt, traj, "--json", js] + (["--bonn-gt"] if a.bonn_gt else [])
            r = subprocess.run(ev, capture_output=True, text=True)
            if r.returncode == 0:
                with open(js) as f:
                    ate = json.load(f)["ate"]["rmse"]
            else:
                print(f"run {k + 1}: no ATE: {r.stderr.strip()}", file=sys.stderr)
        timing = os.path.join(out, "timing.csv")
        track = timing_row(timing, "tracking.total")
        delay = timing_row(timing, "detection.mask_delay_frames")
        made = timing_row(timing, "tracking.keyframe_creation")
        rows.append({
            "ate": ate,
            "tracked": count_poses(traj),
            "keyframes": count_poses(os.path.join(out, "keyframe_trajectory.txt")),
            "made": int(made["count"]) if made else 0,
            "masks": int(delay["count"]) if delay else 0,
            "delay_med": float(delay["median_ms"]) if delay else float("nan"),
            "delay_p90": float(delay["p90_ms"]) if delay else float("nan"),
            "track_med": float(track["median_ms"]) if track else float("nan"),
            "track_p90": float(track["p90_ms"]) if track else float("nan"),
        })
        r = rows[-1]
        print(f"run {k + 1}: ATE {r['ate'] if r['ate'] is not None else float('nan'):.4f} m, "
              f"{r['tracked']}/{total or '?'} frames tracked, {r['made']} keyframes made ({r['keyframes']} kept), "
              f"{r['masks']} keyframe masks, tracking {r['track_med']:.1f} ms", flush=True)

    print(f"\n{a.runs} live runs of {a.dataset} at 1x ({launch}, default arguments"
          f"{' + ' + ' '.join(a.launch_args) if a.launch_args else ''}); outputs in {base}\n")
    print("| run | ATE RMSE m | frames tracked | keyframes made / kept | keyframe masks | mask delay frames (median / p90) "
          "| tracking ms (median / p90) |")
    print("|---|---|---|---|---|---|---|")
    for k, r in enumerate(rows):
        ate = f"{r['ate']:.4f}" if r["ate"] is not None else "-"
        print(f"| {k + 1} | {ate} | {r['tracked']} / {total or '?'} | {r['made']} / {r['keyframes']} | {r['masks']} | "
              f"{r['delay_med']:.0f} / {r['delay_p90']:.0f} | {r['track_med']:.1f} / {r['track_p90']:.1f} |")
    ates = [r["ate"] for r in rows if r["ate"] is not None]
    if ates:
        print(f"\nATE RMSE median {statistics.median(ates):.4f} m, min {min(ates):.4f}, max {max(ates):.4f}; "
              f"tracking median of medians {statistics.median(r['track_med'] for r in rows):.1f} ms")


if __name__ == "__main__":
    main()
