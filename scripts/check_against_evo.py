#!/usr/bin/python3
"""Check that geoyolo_evaluate agrees with evo_ape (`evo_ape tum gt est -a
--t_max_diff 0.02`) to 1e-4 m on several perturbed trajectories.

evo is not a project dependency; install it in a venv and point to it:
    /usr/bin/python3 -m venv /tmp/evo && /tmp/evo/bin/pip install evo
    scripts/check_against_evo.py --evo-ape /tmp/evo/bin/evo_ape [groundtruth.txt]
Without evo the script says so and exits 0 (nothing to compare against).
"""
import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
KEYS = ["rmse", "mean", "median", "std", "min", "max"]


def evo_stats(evo_ape, gt, est, max_dt):
    out = subprocess.run([evo_ape, "tum", gt, est, "-a", "--t_max_diff", str(max_dt)],
                         capture_output=True, text=True, check=True).stdout
    stats = {}
    for key in KEYS:
        m = re.search(r"^\s*%s\s+([0-9.eE+-]+)" % key, out, re.M)
        stats[key] = float(m.group(1))
    return stats


def ours(evaluate, gt, est, max_dt, tmp):
    js = os.path.join(tmp, "ours.json")
    subprocess.run([evaluate, gt, est, "--max-dt", str(max_dt), "--json", js],
                   capture_output=True, text=True, check=True)
    with open(js) as f:
        return json.load(f)["ate"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("groundtruth", nargs="?",
                    default=os.path.join(ROOT, "..", "shared", "data", "rgbd_bonn_crowd_300", "groundtruth.txt"))
    ap.add_argument("--evo-ape", default=os.environ.get("EVO_APE") or shutil.which("evo_ape"))
    ap.add_argument("--evaluate", default=os.path.join(ROOT, ".ws", "devel", "lib", "geoyolo_slam", "geoyolo_evaluate"))
    ap.add_argument("--tolerance", type=float, default=1e-4)
    a = ap.parse_args()
    if not a.evo_ape or not os.path.exists(a.evo_ape):
        print("check_against_evo: evo_ape not found (pass --evo-ape or set EVO_APE): nothing compared")
        return 0
    if not os.path.exists(a.evaluate):
        sys.exit("check_against_evo: error: %s not built (run scripts/geoyolo build)" % a.evaluate)
    transform = os.path.join(HERE, "transform_trajectory.py")
    cases = [
        ("rigid copy", ["--translation", "1", "-2", "0.5", "--rpy-deg", "10", "-20", "30"]),
        ("rigid + 2 cm noise", ["--translation", "0.3", "0.1", "-0.2", "--rpy-deg", "5", "3", "10", "--noise-m", "0.02"]),
        ("noise + 7 ms offset", ["--noise-m", "0.05", "--time-offset", "0.007", "--seed", "4"]),
        ("noise + 15 ms offset", ["--noise-m", "0.01", "--time-offset", "0.015", "--seed", "5"]),
        ("every 3rd pose, 12 ms", ["--noise-m", "0.03", "--time-offset", "0.012", "--every", "3", "--seed", "6"]),
    ]
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        print("%-22s %12s %12s %10s" % ("case", "evo rmse", "ours rmse", "max |diff|"))
        for name, args in cases:
            est = os.path.join(tmp, "est.txt")
            subprocess.run(["/usr/bin/python3", transform, a.groundtruth, est] + args, check=True)
            e = evo_stats(a.evo_ape, a.groundtruth, est, 0.02)
            o = ours(a.evaluate, a.groundtruth, est, 0.02, tmp)
            diff = max(abs(e[k] - o[k]) for k in KEYS)
            worst = max(worst, diff)
            print("%-22s %12.6f %12.6f %10.2e" % (name, e["rmse"], o["rmse"], diff))
    ok = worst <= a.tolerance
    print("agreement with evo: %s (worst %.2e m, tolerance %.0e m)" % ("OK" if ok else "FAILED", worst, a.tolerance))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
