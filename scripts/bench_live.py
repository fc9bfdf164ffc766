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
import re
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time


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


def recording_seconds(dataset):
    """Seconds from the first to the last colour frame (None for a bag)."""
    if dataset.endswith(".bag"):
        return None
    stamps = []
    with open(os.path.join(dataset, "rgb.txt")) as f:
        for line in f:
            if line.strip() and not line.startswith("#"):
                stamps.append(float(line.split()[0]))
    return stamps[-1] - stamps[0] if len(stamps) > 1 else None


def node_cpu(root_pid):
    """CPU seconds (user + system) so far of each ROS node below root_pid,
    by its __name:= argument."""
    tick = os.sysconf("SC_CLK_TCK")
    parent, cpu = {}, {}
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parent[int(d)] = int(fields[1])
        cpu[int(d)] = (int(fields[11]) + int(fields[12])) / tick
    out = {}
    for pid, c in cpu.items():
        p = pid
        while p in parent and p != root_pid and p > 1:
            p = parent[p]
        if p != root_pid or pid == root_pid:
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                args = f.read().split(b"\0")
        except OSError:
            continue
        names = [x[len(b"__name:="):].decode() for x in args if x.startswith(b"__name:=")]
        if names:
            out[names[0]] = c
    return out


def kill_node(root_pid, name):
    """SIGKILLs the node named `name` among root_pid's descendants (as a
    crash would end it); returns its pid or None."""
    parent = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    parent[int(d)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except OSError:
                pass
    for pid in parent:
        p = pid
        while p in parent and p != root_pid and p > 1:
            p = parent[p]
        if p != root_pid:
            continue
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                if f"__name:={name}".encode() in f.read().split(b"\0"):
                    os.kill(pid, signal.SIGKILL)
                    return pid
        except OSError:
            pass
    return None


def run_sampling_cpu(cmd, log_path, env, timeout_s, seconds, kills=()):
    """Runs roslaunch with its output to log_path, sampling its nodes' CPU
    time; returns ({node: CPU seconds while the recording played}, seconds it
    played). The player's log line marks the start of playing (after its
    decoding); it ends `seconds` later (a bag: at the player's last line).
    kills: (node name, seconds into playing) to SIGKILL, as a crash would."""
    # Line-buffered output (stdbuf's setting is inherited by the nodes), so
    # that the player's line shows in the log when it is printed.
    env = dict(env, PYTHONUNBUFFERED="1")
    with open(log_path, "w") as log:
        proc = subprocess.Popen(["stdbuf", "-oL", "-eL"] + cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
    start = stop = None
    end = time.monotonic() + timeout_s
    pending = sorted(kills, key=lambda k: k[1])
    while proc.poll() is None:
        now = time.monotonic()
        while pending and start is not None and now >= start[0] + pending[0][1]:
            name, after = pending.pop(0)
            pid = kill_node(proc.pid, name)
            print(f"  {name} {'(pid %d) killed' % pid if pid else 'not found: not killed'} "
                  f"{after:.0f} s into the run", flush=True)
        if now > end:
            proc.terminate()
            proc.wait()
            raise subprocess.TimeoutExpired(cmd, timeout_s)
        if start is None or stop is None:
            with open(log_path, errors="replace") as f:
                text = f.read()
            if start is None and "(real time)" in text:
                start = (now, node_cpu(proc.pid))
            if start is not None and stop is None and (
                    (seconds is not None and now >= start[0] + seconds) or
                    (seconds is None and "geoyolo player: completed" in text)):
                stop = (now, node_cpu(proc.pid))
        time.sleep(0.1)
    if start is None or stop is None:
        return {}, None
    return {n: c - start[1].get(n, 0.0) for n, c in stop[1].items()}, stop[0] - start[0]


def fmt(count):
    """A count from the node's last line, or '?' when the line is missing."""
    return "?" if count is None else str(count)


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
    ap.add_argument("--kill-local-mapping-after", type=float, default=None, metavar="S",
                    help="SIGKILL the local mapping node S seconds into each run (it respawns and resynchronises)")
    ap.add_argument("--kill-dense-after", type=float, default=None, metavar="S",
                    help="SIGKILL the dense mapping node S seconds into each run (it respawns and is re-fed)")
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
    seconds = recording_seconds(a.dataset)
    for arg in a.launch_args:  # played faster or slower: the window scales
        if arg.startswith("rate:=") and seconds is not None:
            try:
                seconds /= float(arg[len("rate:="):])
            except (ValueError, ZeroDivisionError):
                fail(f"{arg}: the rate must be a positive number")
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
               f"output_dir:={out}",
               # slam.launch (a config not named bonn* / tum*) defaults to lockstep without
               # detection: this bench is the live graph whatever the config's name.
               "lockstep:=false", "detection:=true"] + a.launch_args
        try:
            kills = [(n, t) for n, t in (("geoyolo_local_mapping", a.kill_local_mapping_after),
                                         ("geoyolo_dense_mapping", a.kill_dense_after)) if t is not None]
            cpu, played = run_sampling_cpu(cmd, out + ".log", env, a.timeout_s, seconds, kills)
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
        late = 0  # masks after the dense feed's timeout, applied to tracking only (the node's last line)
        with open(out + ".log", errors="replace") as f:
            log = f.read()
        m = re.search(r"\((\d+) of those masks came later", log)
        late = int(m.group(1)) if m else 0
        m = re.search(r"\((\d+) lost, (\d+) relocalizations, (\d+) new maps\)", log)
        lost, relocs, new_maps = (int(g) for g in m.groups()) if m else (None, None, None)
        m = re.search(r"new maps\); local mapping ([^;]*);", log)
        mapping_health = m.group(1) if m else None
        m = re.search(r"geoyolo dense: (\d+) keyframes received \((\d+) rejected\), (\d+) points saved", log)
        dense = (int(m.group(1)) - int(m.group(2)), int(m.group(3))) if m else None
        rows.append({
            "ate": ate,
            "tracked": count_poses(traj),
            "keyframes": count_poses(os.path.join(out, "keyframe_trajectory.txt")),
            "made": int(made["count"]) if made else 0,
            "masks": int(delay["count"]) if delay else 0,
            "late": late,
            "lost": lost, "relocs": relocs, "new_maps": new_maps, "dense": dense,
            "delay_med": float(delay["median_ms"]) if delay else float("nan"),
            "delay_p90": float(delay["p90_ms"]) if delay else float("nan"),
            "track_med": float(track["median_ms"]) if track else float("nan"),
            "track_p90": float(track["p90_ms"]) if track else float("nan"),
            "cpu": {n: 100 * c / played for n, c in cpu.items()} if played else {},
        })
        r = rows[-1]
        print(f"run {k + 1}: ATE {r['ate'] if r['ate'] is not None else float('nan'):.4f} m, "
              f"{r['tracked']}/{total or '?'} frames tracked, {r['made']} keyframes made ({r['keyframes']} kept), "
              f"{r['masks']} keyframe masks (+{r['late']} after the dense timeout), tracking {r['track_med']:.1f} ms, "
              f"{fmt(r['lost'])} lost, {fmt(r['relocs'])} relocalizations, {fmt(r['new_maps'])} new maps",
              flush=True)
        if dense:
            print(f"  dense map: {dense[0]} keyframes, {dense[1]} points", flush=True)
        if mapping_health and mapping_health != "answering":
            print(f"  local mapping: {mapping_health}", flush=True)
        print("  CPU while playing, % of one core: " + (", ".join(
            f"{n.replace('geoyolo_', '')} {c:.0f}" for n, c in sorted(r["cpu"].items(), key=lambda x: -x[1]))
            or "not measured (the player's start line was not seen)"), flush=True)

    print(f"\n{a.runs} live runs of {a.dataset} at 1x ({launch}, default arguments"
          f"{' + ' + ' '.join(a.launch_args) if a.launch_args else ''}); outputs in {base}\n")
    print("| run | ATE RMSE m | frames tracked | keyframes made / kept | keyframe masks (+ late) | mask delay frames (median / p90) "
          "| tracking ms (median / p90) | lost / relocalized / new maps |")
    print("|---|---|---|---|---|---|---|---|")
    for k, r in enumerate(rows):
        ate = f"{r['ate']:.4f}" if r["ate"] is not None else "-"
        print(f"| {k + 1} | {ate} | {r['tracked']} / {total or '?'} | {r['made']} / {r['keyframes']} | {r['masks']} (+{r['late']}) | "
              f"{r['delay_med']:.0f} / {r['delay_p90']:.0f} | {r['track_med']:.1f} / {r['track_p90']:.1f} | "
              f"{fmt(r['lost'])} / {fmt(r['relocs'])} / {fmt(r['new_maps'])} |")
    nodes = sorted({n for r in rows for n in r["cpu"]}, key=lambda n: -statistics.median(
        r["cpu"].get(n, 0.0) for r in rows))
    if nodes:
        print("\nCPU per node while the recording played (after the player's decoding), % of one core, "
              "median over the runs:\n")
        print("| " + " | ".join(n.replace("geoyolo_", "") for n in nodes) + " | all |")
        print("|" + "---|" * (len(nodes) + 1))
        med = [statistics.median(r["cpu"].get(n, 0.0) for r in rows) for n in nodes]
        print("| " + " | ".join(f"{m:.0f}" for m in med) + f" | {sum(med):.0f} |")
    ates = [r["ate"] for r in rows if r["ate"] is not None]
    if ates:
        print(f"\nATE RMSE median {statistics.median(ates):.4f} m, min {min(ates):.4f}, max {max(ates):.4f}; "
              f"tracking median of medians {statistics.median(r['track_med'] for r in rows):.1f} ms")


if __name__ == "__main__":
    main()
