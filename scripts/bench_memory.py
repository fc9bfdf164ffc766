#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Peak memory of the runner (dense mapping on) over synthetic recordings of growing length.

Generates each length once with geoyolo_synth (kept under --work), runs
geoyolo_run on it in lockstep with its ground-truth masks and prints, per
length: frames, keyframes (made / kept by local mapping / in the dense map,
frozen), peak RSS, and the final fusion's time. Run by
`scripts/geoyolo bench memory`.
"""
import argparse
import csv
import json
import os
import re
import subprocess
import sys
import time


def fail(msg):
    print(f"bench memory: error: {msg}", file=sys.stderr)
    sys.exit(2)


def frames_in(folder):
    path = os.path.join(folder, "rgb.txt")
    if not os.path.exists(path):
        return 0
    with open(path) as f:
        return sum(1 for line in f if line.strip() and not line.startswith("#"))


def timing_median(path, stage):
    if not os.path.exists(path):
        return float("nan")
    with open(path) as f:
        for row in csv.DictReader(f):
            if row["stage"] == stage:
                return float(row["median_ms"])
    return float("nan")


def run_measured(cmd, log_path):
    """Runs cmd; returns (exit code, peak RSS in MB, seconds) of that process alone."""
    t0 = time.monotonic()
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, usage.ru_maxrss / 1024.0, time.monotonic() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bin", required=True, help="folder of the geoyolo binaries")
    ap.add_argument("--config", required=True)
    ap.add_argument("--frames", default="300 900 1800", help="lengths to measure (default: '300 900 1800')")
    ap.add_argument("--scenario", default="walking_halfsphere")
    ap.add_argument("--work", required=True, help="where the sequences and run outputs are kept")
    ap.add_argument("--no-dense", action="store_true", help="the sparse SLAM alone (dense mapping off)")
    a = ap.parse_args()
    try:
        lengths = [int(x) for x in a.frames.split()]
    except ValueError:
        fail(f"--frames '{a.frames}': whole numbers separated by spaces")
    if not lengths or min(lengths) < 10:
        fail("--frames: at least one length, each of at least 10 frames")
    if not os.path.exists(a.config):
        fail(f"{a.config} does not exist")
    os.makedirs(a.work, exist_ok=True)
    rows = []
    for n in lengths:
        seq = os.path.join(a.work, f"{a.scenario}_{n}")
        if frames_in(seq) != n:
            print(f"generating {n} frames of {a.scenario} in {seq} ...", flush=True)
            r = subprocess.run([os.path.join(a.bin, "geoyolo_synth"), "--out", seq, "--scenario", a.scenario,
                                "--frames", str(n)], capture_output=True, text=True)
            if r.returncode != 0:
                fail(f"geoyolo_synth failed: {r.stderr.strip()}")
        out = seq + ("_sparse_run" if a.no_dense else "_run")
        code, peak, seconds = run_measured([os.path.join(a.bin, "geoyolo_run"), seq, "--config", a.config,
                                            "--masks", "oracle", "--mode", "every-frame", "--out", out, "--quiet"]
                                           + ([] if a.no_dense else ["--dense"]), out + ".log")
        if code != 0:
            fail(f"geoyolo_run on {seq} exited with {code} (log: {out}.log)")
        with open(os.path.join(out, "run.json")) as f:
            run = json.load(f)
        with open(out + ".log", errors="replace") as f:
            log = f.read()
        dense_kfs = frozen = None
        m = re.search(r"^dense static map: \d+ points from (\d+) keyframes, (\d+) of them frozen", log, re.M)
        if m:
            dense_kfs, frozen = int(m.group(1)), int(m.group(2))
        made = 0
        with open(os.path.join(out, "timing.csv")) as f:
            for row in csv.DictReader(f):
                if row["stage"] == "tracking.keyframe_creation":
                    made = int(row["count"])
        rows.append({"frames": n, "made": made, "kept": run["keyframes"], "dense": dense_kfs, "frozen": frozen,
                     "peak": peak, "seconds": seconds,
                     "fuse_ms": timing_median(os.path.join(out, "timing.csv"), "dense.final_fuse_and_save"),
                     "ate": (run.get("evaluation") or {}).get("ate", {}).get("rmse")})
        r = rows[-1]
        print(f"{n} frames: peak RSS {peak:.0f} MB, {made} keyframes made, {r['kept']} kept, final fusion "
              f"{r['fuse_ms']:.0f} ms, {seconds:.0f} s", flush=True)

    print(f"\n{a.scenario}, `geoyolo_run --masks oracle --mode every-frame` (lockstep, dense {'off' if a.no_dense else 'on'}), config "
          f"{os.path.basename(a.config)}\n")
    print("| frames | keyframes made / kept | dense keyframes (frozen) | peak RSS MB | MB per 100 frames since the previous row "
          "| final fusion + save ms | ATE m |")
    print("|---|---|---|---|---|---|---|")
    prev = None
    for r in rows:
        slope = "-" if prev is None else f"{100 * (r['peak'] - prev['peak']) / (r['frames'] - prev['frames']):.1f}"
        ate = f"{r['ate']:.4f}" if r["ate"] is not None else "-"
        dense = "-" if r["dense"] is None else f"{r['dense']} ({r['frozen'] if r['frozen'] is not None else '?'})"
        print(f"| {r['frames']} | {r['made']} / {r['kept']} | {dense} | {r['peak']:.0f} | {slope} | "
              f"{r['fuse_ms']:.0f} | {ate} |")
        prev = r


if __name__ == "__main__":
    main()
