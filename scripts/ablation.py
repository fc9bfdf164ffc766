#!/usr/bin/python3
"""Ablation of the dynamic-object handling: no dynamics / semantic-only /
geometry-only / full, on synthetic sequences (oracle masks, motion states
scored against ground truth) and real ones (YOLO masks, computed once and
reused). Prints one table; called by `scripts/geoyolo bench ablation`.
"""
import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, ".ws", "devel", "lib", "geoyolo_slam")


def config_for(seq):
    name = seq.lower()
    if os.path.exists(os.path.join(seq, "info.json")):
        return os.path.join(ROOT, "config", "synthetic.yaml")
    if "bonn" in name:
        return os.path.join(ROOT, "config", "bonn.yaml")
    for fr in ("fr1", "fr2"):
        if fr in name or "freiburg" + fr[-1] in name:
            return os.path.join(ROOT, "config", "tum_%s.yaml" % fr)
    return os.path.join(ROOT, "config", "tum_fr3.yaml")


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("sequences", nargs="+")
    ap.add_argument("--model", default=os.path.join(os.path.dirname(ROOT), "shared", "models", "yolov8n-seg-320.onnx"))
    ap.add_argument("--model-size", default="0", help="0: read from the model")
    ap.add_argument("--out", default=os.path.join(ROOT, "out", "ablation"))
    ap.add_argument("--mapping", default="lockstep")
    a = ap.parse_args()
    rows = []
    for seq in a.sequences:
        seq = os.path.abspath(seq)
        if not os.path.isdir(seq):
            sys.exit("ablation: error: not a dataset folder: %s" % seq)
        name = os.path.basename(seq.rstrip("/"))
        if os.path.exists(os.path.join(seq, "masks.txt")):
            masks = "oracle"
        else:
            masks = os.path.join(a.out, "masks_" + name)
            if not os.path.isdir(masks):
                print("computing YOLO masks of %s once into %s" % (name, masks), flush=True)
                subprocess.run([os.path.join(BIN, "geoyolo_detect"), "--model", a.model, "--size", a.model_size,
                                os.path.join(seq, "rgb"), "--masks-out", masks], check=True, stdout=subprocess.DEVNULL)
        # "realtime": the full system in real-time mode, keyframe masks 3 frames late
        # (precision / recall then count keyframe decisions).
        for mode in ("off", "semantic", "geometry", "full", "realtime"):
            out = os.path.join(a.out, name, mode)
            extra = ["--dynamics", "full", "--mode", "keyframes", "--mask-delay", "3"] if mode == "realtime" \
                else ["--dynamics", mode, "--mode", "every-frame"]
            r = subprocess.run([os.path.join(BIN, "geoyolo_run"), seq, "--config", config_for(seq), "--out", out,
                                "--quiet", "--masks", masks, "--mapping", a.mapping] + extra,
                               capture_output=True, text=True)
            if r.returncode != 0:
                sys.exit("ablation: error: %s %s: %s" % (name, mode, r.stderr.strip().splitlines()[-1:]))
            run = json.load(open(os.path.join(out, "run.json")))
            ate = run["evaluation"]["ate"]["rmse"] if run["evaluation"] else float("nan")
            ms = run["motion_states"]
            pr = "%.3f / %.3f" % (ms["precision"], ms["recall"]) if ms and mode in ("full", "realtime") else "-"
            rows.append((name, mode, ate, run["tracked"], run["frames"], pr))
            print("%-24s %-9s done" % (name, mode), file=sys.stderr, flush=True)
    print("\n%-24s %-9s %12s %10s %22s" % ("sequence", "dynamics", "ATE RMSE m", "tracked", "moving prec / recall"))
    for name, mode, ate, tracked, frames, pr in rows:
        print("%-24s %-9s %12.4f %6d/%-4d %22s" % (name, mode, ate, tracked, frames, pr))
    return 0


if __name__ == "__main__":
    sys.exit(main())
