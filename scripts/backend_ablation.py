#!/usr/bin/python3
"""Ablation of the back-end factors (DESIGN.md 7, docs/backend.md): local BA
with reprojection only, + rigid segments, + epipolar, both; on synthetic
sequences (oracle masks) and real ones (YOLO masks, computed once and
reused). Each run is `geoyolo_run` with the dataset's config and a
`backend:` overlay; the default mode of `scripts/geoyolo run` (lockstep
mapping, keyframe masks). Prints ATE RMSE, keyframes, local BA ms per
keyframe (median, p90) and the factors per BA; called by
`scripts/geoyolo bench backend`. With --paired, each variant with a factor
also solves every window with reprojection only, from the same start and
without writing it back, and prints the factors' cost on those identical
windows (the ratio of the medians, of the p90s, and the per-keyframe ratio's
median and p90).
"""
import argparse
import csv
import json
import os
import re
import statistics
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ablation import BIN, ROOT, config_for  # noqa: E402

# (label, rigid segments, epipolar, segments on people too)
VARIANTS = (("reprojection", False, False, False), ("+rigid", True, False, False), ("+epipolar", False, True, False),
            ("both", True, True, False), ("+rigid-people", True, False, True))
DEFAULT_VARIANTS = "reprojection,+rigid,+epipolar,both"
BACKEND_LINE = re.compile(r"per BA ([0-9.]+) rigid-segment factors .*?, ([0-9.]+) epipolar")


def overlay(path, base, rigid, epipolar, people, init_features, paired=False):
    with open(path, "w") as f:
        f.write("base: %s\nbackend:\n  rigid_segments: %s\n  epipolar: %s\n  rigid_prior_dynamic: %s\n" %
                (base, str(rigid).lower(), str(epipolar).lower(), str(people).lower()))
        f.write("  time_reprojection_only: %s\n" % str(paired).lower())
        if init_features:
            f.write("tracking:\n  min_init_features: %d\n" % init_features)


def stage_ms(timing_csv, stage="mapping.local_ba"):
    with open(timing_csv) as f:
        for row in csv.DictReader(f):
            if row["stage"] == stage:
                return float(row["median_ms"]), float(row["p90_ms"])
    return float("nan"), float("nan")


def paired_cost(timing_csv):
    """(median ratio, p90 ratio, per-keyframe ratio median, p90) or None."""
    w = stage_ms(timing_csv, "mapping.local_ba_paired_with_factors")
    r = stage_ms(timing_csv, "mapping.local_ba_paired_reprojection_only")
    k = stage_ms(timing_csv, "mapping.local_ba_paired_ratio")
    if any(v != v for v in w + r):
        return None
    return w[0] / r[0], w[1] / r[1], k[0], k[1], w, r


def masks_for(seq, out, model):
    if os.path.exists(os.path.join(seq, "masks.txt")):
        return "oracle"
    masks = os.path.join(out, "masks_" + os.path.basename(seq.rstrip("/")))
    if not os.path.isdir(masks):
        print("computing YOLO masks of %s once into %s" % (seq, masks), file=sys.stderr, flush=True)
        subprocess.run([os.path.join(BIN, "geoyolo_detect"), "--model", model, "--quiet", seq, "--masks-out", masks],
                       check=True, stdout=subprocess.DEVNULL)
    return masks


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("sequences", nargs="+")
    ap.add_argument("--model", default=os.path.join(os.path.dirname(ROOT), "shared", "models", "yolov8n-seg-320.onnx"))
    ap.add_argument("--out", default=os.path.join(ROOT, "out", "backend_ablation"))
    ap.add_argument("--variants", default=DEFAULT_VARIANTS,
                    help="comma-separated subset of: " + ", ".join(v[0] for v in VARIANTS))
    ap.add_argument("--paired", action="store_true",
                    help="also time every window of a variant with factors without them (identical problems)")
    a = ap.parse_args()
    paired = []
    wanted = a.variants.split(",")
    for w in wanted:
        if w not in [v[0] for v in VARIANTS]:
            sys.exit("backend ablation: error: unknown variant %s" % w)
    model = os.path.abspath(a.model)
    rows = []
    for seq in a.sequences:
        seq = os.path.abspath(seq)
        if not os.path.isdir(seq):
            sys.exit("backend ablation: error: not a dataset folder: %s" % seq)
        name = os.path.basename(seq.rstrip("/"))
        masks = masks_for(seq, a.out, model)
        # A sequence with its depth cut short (geoyolo_synth --max-depth) has
        # too few features with depth for the default start (300).
        init = 0
        info = os.path.join(seq, "info.json")
        if os.path.exists(info) and json.load(open(info)).get("max_depth_m", 4.5) < 4.0:
            init = 100
        for label, rigid, epipolar, people in VARIANTS:
            if label not in wanted:
                continue
            out = os.path.join(a.out, name, label.strip("+"))
            os.makedirs(out, exist_ok=True)
            cfg = os.path.join(out, "config.yaml")
            overlay(cfg, config_for(seq), rigid, epipolar, people, init, a.paired)
            r = subprocess.run([os.path.join(BIN, "geoyolo_run"), seq, "--config", cfg, "--out", out, "--quiet",
                                "--masks", masks], capture_output=True, text=True)
            if r.returncode != 0:
                sys.exit("backend ablation: error: %s %s: %s" % (name, label, r.stderr.strip().splitlines()[-1:]))
            run = json.load(open(os.path.join(out, "run.json")))
            ate = run["evaluation"]["ate"]["rmse"] if run["evaluation"] else float("nan")
            med, p90 = stage_ms(os.path.join(out, "timing.csv"))
            if a.paired and (rigid or epipolar):
                paired.append((name, label, paired_cost(os.path.join(out, "timing.csv"))))
            m = BACKEND_LINE.search(r.stderr)
            factors = "%s / %s" % (m.group(1), m.group(2)) if m else "-"
            rows.append((name, label, ate, run["tracked"], run["frames"], run["keyframes"], med, p90, factors))
            print("%-28s %-13s ATE %.4f" % (name, label, ate), file=sys.stderr, flush=True)
    print("\n%-28s %-13s %10s %9s %5s %17s %18s" % ("sequence", "back-end", "ATE m", "tracked", "KFs",
                                                    "local BA ms med/p90", "rigid / epi per BA"))
    for name, label, ate, tracked, frames, kfs, med, p90, factors in rows:
        print("%-28s %-13s %10.4f %4d/%-4d %5d %9.1f / %-7.1f %18s" % (name, label, ate, tracked, frames, kfs, med, p90,
                                                                       factors))
    if paired:
        print("\nthe same windows with and without the factors (ms median / p90; ratio of the medians, of the p90s;"
              " per-keyframe ratio median / p90)")
        print("%-28s %-13s %17s %17s %13s %17s" % ("sequence", "back-end", "with factors", "reprojection", "ratio med/p90",
                                                   "per-KF med/p90"))
        for name, label, c in paired:
            if c is None:
                print("%-28s %-13s (no paired rows: no local BA with factors)" % (name, label))
                continue
            rm, rp, km, kp, w, r = c
            print("%-28s %-13s %7.1f / %-7.1f %7.1f / %-7.1f %5.2f / %-5.2f %7.2f / %-7.2f" %
                  (name, label, w[0], w[1], r[0], r[1], rm, rp, km, kp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
