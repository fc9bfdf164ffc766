#!/usr/bin/python3
"""Apply a known rigid transform (and optional noise / time offset) to a TUM
trajectory: the evaluation's self-check and test-data tool.

    transform_trajectory.py in.txt out.txt --translation X Y Z --rpy-deg R P Y
                            [--noise-m SIGMA] [--time-offset S] [--seed N]
"""
import argparse
import os
import sys

import numpy as np


def rot_rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def quat_to_rot(q):  # x y z w
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def rot_to_quat(m):
    w = np.sqrt(max(0.0, 1 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = np.copysign(np.sqrt(max(0.0, 1 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    return np.array([x, y, z, w])


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--translation", nargs=3, type=float, default=[0, 0, 0], metavar=("X", "Y", "Z"))
    ap.add_argument("--rpy-deg", nargs=3, type=float, default=[0, 0, 0], metavar=("R", "P", "Y"))
    ap.add_argument("--noise-m", type=float, default=0.0, help="Gaussian noise per axis on positions")
    ap.add_argument("--time-offset", type=float, default=0.0, help="added to every timestamp (s)")
    ap.add_argument("--every", type=int, default=1, help="keep every N-th pose (tracking gaps)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    try:
        data = np.loadtxt(a.input, comments="#", ndmin=2)
    except (OSError, ValueError) as e:
        sys.exit(f"transform_trajectory: error: cannot read {a.input}: {e}")
    if data.shape[1] != 8 or len(data) == 0:
        sys.exit(f"transform_trajectory: error: {a.input} is not a TUM trajectory")
    data = data[:: max(1, a.every)]
    R = rot_rpy(*np.radians(a.rpy_deg))
    t = np.array(a.translation)
    rng = np.random.default_rng(a.seed)
    lines = []
    for row in data:
        p = R @ row[1:4] + t + rng.normal(0.0, a.noise_m, 3) if a.noise_m > 0 else R @ row[1:4] + t
        q = rot_to_quat(R @ quat_to_rot(row[4:8]))
        lines.append("%.6f %.9f %.9f %.9f %.9f %.9f %.9f %.9f" % (row[0] + a.time_offset, *p, *q))
    tmp = a.output + ".tmp"
    with open(tmp, "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(tmp, a.output)


if __name__ == "__main__":
    main()
