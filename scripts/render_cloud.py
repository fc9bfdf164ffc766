#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Renders binary PLY point clouds to a PNG, headless (numpy + OpenCV, no GPU).

All clouds are drawn from the same virtual camera, side by side with their
titles, so that two maps of one run can be compared (e.g. naive fusion vs
the static map). The map frame is the first camera's optical frame (x right,
y down, z forward); the default eye sits behind and above the first camera.

usage: render_cloud.py OUT.png CLOUD.ply[:TITLE] [CLOUD.ply[:TITLE] ...]
                       [--eye X Y Z] [--target X Y Z] [--size W H] [--fov DEG]
"""
import argparse
import sys

import cv2
import numpy as np

TYPES = {"float": "<f4", "float32": "<f4", "double": "<f8", "uchar": "u1", "uint8": "u1",
         "int": "<i4", "uint": "<u4", "short": "<i2", "ushort": "<u2"}


def read_ply(path):
    with open(path, "rb") as f:
        data = f.read()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply") or end < 0:
        sys.exit(f"render_cloud: {path}: not a PLY file")
    header = data[:end].decode("ascii", "replace").splitlines()
    if "format binary_little_endian 1.0" not in header:
        sys.exit(f"render_cloud: {path}: only binary little-endian PLY is supported")
    count, fields, in_vertex = 0, [], False
    for line in header:
        parts = line.split()
        if parts[:1] == ["element"]:
            in_vertex = parts[1] == "vertex"
            if in_vertex:
                count = int(parts[2])
        elif parts[:1] == ["property"] and in_vertex:
            if parts[1] == "list" or parts[1] not in TYPES:
                sys.exit(f"render_cloud: {path}: unsupported vertex property {line}")
            fields.append((parts[2], TYPES[parts[1]]))
    v = np.frombuffer(data, dtype=np.dtype(fields), count=count, offset=end + len(b"end_header\n"))
    xyz = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
    if "red" in v.dtype.names:
        bgr = np.stack([v["blue"], v["green"], v["red"]], axis=1)
    else:
        bgr = np.full((count, 3), 200, np.uint8)
    return xyz, bgr


def look_at(eye, target):
    """Rotation whose rows are the virtual camera's axes (x right, y down, z forward) in map coordinates."""
    z = target - eye
    z /= np.linalg.norm(z)
    up = np.array([0.0, -1.0, 0.0])  # map y points down
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.stack([x, y, z])


def render(xyz, bgr, eye, target, w, h, fov_deg):
    R = look_at(eye, target)
    p = (xyz - eye) @ R.T
    keep = p[:, 2] > 0.1
    p, c = p[keep], bgr[keep]
    f = 0.5 * w / np.tan(np.radians(fov_deg) / 2)
    u = np.round(f * p[:, 0] / p[:, 2] + w / 2).astype(np.int64)
    v = np.round(f * p[:, 1] / p[:, 2] + h / 2).astype(np.int64)
    image = np.full((h, w, 3), 30, np.uint8)
    zbuf = np.full((h, w), np.inf)
    order = np.argsort(-p[:, 2])  # far first: near points overwrite
    u, v, z, c = u[order], v[order], p[order, 2], c[order]
    for du in (0, 1):
        for dv in (0, 1):
            uu, vv = u + du, v + dv
            ok = (uu >= 0) & (uu < w) & (vv >= 0) & (vv < h)
            # numpy fancy assignment keeps the last write: the nearest point.
            image[vv[ok], uu[ok]] = c[ok]
            zbuf[vv[ok], uu[ok]] = np.minimum(zbuf[vv[ok], uu[ok]], z[ok])
    return image


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out")
    ap.add_argument("clouds", nargs="+", help="PLY[:title]")
    ap.add_argument("--eye", nargs=3, type=float, default=[0.0, -2.0, -2.5])
    ap.add_argument("--target", nargs=3, type=float, default=None, help="default: the first cloud's median point")
    ap.add_argument("--size", nargs=2, type=int, default=[960, 720])
    ap.add_argument("--fov", type=float, default=70.0)
    a = ap.parse_args()
    panels, target = [], None
    for spec in a.clouds:
        path, _, title = spec.partition(":")
        xyz, bgr = read_ply(path)
        if len(xyz) == 0:
            sys.exit(f"render_cloud: {path}: the cloud is empty")
        if target is None:
            target = np.array(a.target) if a.target else np.median(xyz, axis=0)
        img = render(xyz, bgr, np.array(a.eye), target, a.size[0], a.size[1], a.fov)
        label = f"{title or path}  ({len(xyz)} points)"
        cv2.putText(img, label, (16, 36), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (255, 255, 255), 2, cv2.LINE_AA)
        panels.append(img)
    out = np.concatenate(panels, axis=1)
    if not cv2.imwrite(a.out, out):
        sys.exit(f"render_cloud: cannot write {a.out}")
    print(f"wrote {a.out} ({out.shape[1]}x{out.shape[0]})")


if __name__ == "__main__":
    main()
