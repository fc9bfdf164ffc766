#!/usr/bin/python3
"""Loop closing's costs (issue 17, docs/loop_closing.md), called by
`scripts/geoyolo bench loop`:

1. place recognition, `geoyolo_bench_loop`: vocabulary training time, BoW
   vector time, and the keyframe database's insertion, query time and
   memory at 100, 1 000 and 10 000 generated keyframes;
2. loop correction: `geoyolo_run` (lockstep) over synthetic loop sequences
   (rendered once by geoyolo_synth into --out when not given), with the
   correction's and the global BA's time and what they moved.
"""
import argparse
import csv
import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from ablation import BIN, ROOT  # noqa: E402

SHARED = os.path.join(os.path.dirname(ROOT), "shared", "data")
DEFAULT_DIRS = [os.path.join(SHARED, d) for d in ("rgbd_bonn_crowd_300", "rgbd_bonn_crowd_300_499",
                                                  "tum_fr3_sitting_xyz_rgb20")]


def stage(timing_csv, name):
    with open(timing_csv) as f:
        for row in csv.DictReader(f):
            if row["stage"] == name:
                return float(row["median_ms"])
    return float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dirs", nargs="*", help="image folders for the vocabulary (default: the three in ../shared/data)")
    ap.add_argument("--sizes", default="100 1000 10000")
    ap.add_argument("--queries", type=int, default=200)
    ap.add_argument("--loops", default="sitting_loop:450,walking_loop:900",
                    help="synthetic loop scenarios to time the correction on, NAME:FRAMES,... ('' for none)")
    ap.add_argument("--out", default=os.path.join(ROOT, "out", "bench_loop"))
    a = ap.parse_args()
    dirs = a.dirs or [d for d in DEFAULT_DIRS if os.path.isdir(d)]
    if not dirs:
        sys.exit("bench loop: error: no image folder (give DIR..., or ../shared/data must exist)")
    for d in dirs:
        if not os.path.isdir(d):
            sys.exit("bench loop: error: not a folder: %s" % d)
    print("== place recognition (generated keyframes from %s)" % ", ".join(os.path.basename(d.rstrip("/")) for d in dirs),
          flush=True)
    r = subprocess.run([os.path.join(BIN, "geoyolo_bench_loop")] + dirs + ["--sizes", a.sizes, "--queries",
                                                                          str(a.queries)])
    if r.returncode != 0:
        sys.exit("bench loop: error: geoyolo_bench_loop failed (%d)" % r.returncode)
    loops = [x for x in a.loops.split(",") if x]
    if not loops:
        return 0
    os.makedirs(a.out, exist_ok=True)
    rows = []
    for spec in loops:
        name, _, frames = spec.partition(":")
        seq = os.path.join(a.out, name)
        if not os.path.exists(os.path.join(seq, "groundtruth.txt")):
            print("rendering %s (%s frames) into %s once" % (name, frames or "300", seq), file=sys.stderr, flush=True)
            cmd = [os.path.join(BIN, "geoyolo_synth"), "--out", seq, "--scenario", name]
            if frames:
                cmd += ["--frames", frames]
            subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        out = os.path.join(a.out, "run_" + name)
        p = subprocess.run([os.path.join(BIN, "geoyolo_run"), seq, "--config", os.path.join(ROOT, "config", "synthetic.yaml"),
                            "--out", out, "--quiet"], capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit("bench loop: error: %s: %s" % (name, p.stderr.strip().splitlines()[-1:]))
        run = json.load(open(os.path.join(out, "run.json")))
        timing = os.path.join(out, "timing.csv")
        accepted = run.get("loops") or []
        moved = max([l.get("max_keyframe_move_m", 0) for l in accepted] or [0])
        ate = run["evaluation"]["ate"]["rmse"] if run["evaluation"] else float("nan")
        rows.append((name, run["frames"], run["keyframes"], len(accepted), stage(timing, "loop.detect"),
                     stage(timing, "loop.correction"), stage(timing, "loop.global_ba"), moved, ate))
    print("\n== loop correction (geoyolo_run, lockstep, oracle masks)")
    print("%-16s %7s %5s %6s %15s %16s %16s %12s %9s" % ("sequence", "frames", "KFs", "loops", "detect ms/KF med",
                                                       "correction ms", "global BA ms", "max move m", "ATE m"))
    for row in rows:
        print("%-16s %7d %5d %6d %15.2f %16.1f %16.1f %12.3f %9.4f" % row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
