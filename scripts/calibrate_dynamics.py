#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Thresholds of the joint motion check from measured residual distributions.

Reads the CSV files that `geoyolo_run --motion-log FILE` writes (one row per
correspondence of every object decision, with the ground truth of synthetic
sequences) and prints:
  1. each residual term (epipolar, depth, reprojection; in sigmas) on truly
     static objects and on truly moving ones: percentiles, and the share of
     correspondences over a grid of thresholds;
  2. the per-decision outlier ratio (with the given per-term thresholds) of
     static and moving objects, and the instance threshold that separates
     them best (balanced accuracy), next to the configured one.
"""
import argparse
import csv
import sys

import numpy as np


def load(paths):
    rows = []
    for p in paths:
        try:
            with open(p) as f:
                rows += [dict(r, source=p) for r in csv.DictReader(f)]
        except OSError as e:
            sys.exit(f"calibrate_dynamics: cannot read {p}: {e}")
    rows = [r for r in rows if r["truth_moving"] in ("0", "1")]
    if not rows:
        sys.exit("calibrate_dynamics: no rows with ground truth (run with oracle masks on a synthetic sequence)")
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("logs", nargs="+", help="CSV files from geoyolo_run --motion-log")
    ap.add_argument("--epipolar", type=float, default=3.0, help="epipolar threshold in sigmas (config)")
    ap.add_argument("--depth", type=float, default=6.0, help="depth threshold in sigmas (config)")
    ap.add_argument("--reprojection", type=float, default=6.0, help="reprojection threshold in sigmas (config)")
    ap.add_argument("--ratio", type=float, default=0.35, help="instance outlier ratio (config)")
    a = ap.parse_args()
    rows = load(a.logs)
    truth = np.array([int(r["truth_moving"]) for r in rows])
    terms = {k: np.array([float(r[k + "_sigma"]) for r in rows]) for k in ("epipolar", "depth", "reprojection")}
    grid = [1.5, 2, 3, 4, 6, 8, 10, 15]
    print(f"{len(rows)} correspondences from {len(a.logs)} logs: {np.sum(truth == 0)} on static objects, "
          f"{np.sum(truth == 1)} on moving ones\n")
    print("1. residuals in sigmas (static: what noise and wrong matches give; moving: what motion gives)\n")
    print("| term | objects | n | p50 | p90 | p95 | p99 | " + " | ".join(f"> {g:g}" for g in grid) + " |")
    print("|---|---|---|---|---|---|---|" + "---|" * len(grid))
    for name, v in terms.items():
        for t, label in ((0, "static"), (1, "moving")):
            x = v[(truth == t) & (v >= 0)]
            if x.size == 0:
                continue
            pct = np.percentile(x, [50, 90, 95, 99])
            over = " | ".join(f"{100 * np.mean(x > g):.1f} %" for g in grid)
            print(f"| {name} | {label} | {x.size} | " + " | ".join(f"{p:.2f}" for p in pct) + f" | {over} |")
    outlier = ((terms["epipolar"] > a.epipolar) | (terms["depth"] > a.depth) |
               (terms["reprojection"] > a.reprojection))
    print(f"\njoint outlier (epipolar > {a.epipolar:g} or depth > {a.depth:g} or reprojection > {a.reprojection:g}):"
          f" {100 * np.mean(outlier[truth == 0]):.1f} % of static correspondences,"
          f" {100 * np.mean(outlier[truth == 1]):.1f} % of moving ones")
    # Per decision: the configured terms' outlier ratio.
    decisions = {}
    for r, o in zip(rows, outlier):
        key = (r["source"], r["frame"], r["label"])
        d = decisions.setdefault(key, [int(r["truth_moving"]), 0, 0])
        d[1] += int(o)
        d[2] += 1
    ratios = np.array([d[1] / d[2] for d in decisions.values()])
    dtruth = np.array([d[0] for d in decisions.values()])
    print(f"\n2. outlier ratio per object decision ({len(ratios)} decisions: {np.sum(dtruth == 0)} static, "
          f"{np.sum(dtruth == 1)} moving)\n")
    print("| objects | p5 | p50 | p95 | p99 | max |")
    print("|---|---|---|---|---|---|")
    for t, label in ((0, "static"), (1, "moving")):
        x = ratios[dtruth == t]
        if x.size:
            print(f"| {label} | " + " | ".join(f"{p:.2f}" for p in np.percentile(x, [5, 50, 95, 99])) + f" | {x.max():.2f} |")
    best, best_acc = None, -1
    print("\n| ratio threshold | static judged moving | moving judged static | balanced accuracy |")
    print("|---|---|---|---|")
    for th in np.arange(0.10, 0.85, 0.05):
        fp = np.mean(ratios[dtruth == 0] > th) if np.any(dtruth == 0) else 0
        fn = np.mean(ratios[dtruth == 1] <= th) if np.any(dtruth == 1) else 0
        acc = 1 - (fp + fn) / 2
        mark = " (configured)" if abs(th - a.ratio) < 1e-6 else ""
        print(f"| {th:.2f}{mark} | {100 * fp:.1f} % | {100 * fn:.1f} % | {acc:.3f} |")
        if acc > best_acc + 1e-9:
            best, best_acc = th, acc
    print(f"\nbest separating ratio: {best:.2f} (balanced accuracy {best_acc:.3f}); configured {a.ratio:.2f}")


if __name__ == "__main__":
    main()
