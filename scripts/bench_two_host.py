#!/usr/bin/python3
# SPDX-License-Identifier: GPL-3.0-or-later
"""Runs the ROS graph on two hosts made on this machine: two Linux network
namespaces joined by a veth pair, host A (player, tracking, local mapping,
the master) and host B (detection and dense mapping, where a GPU box would
sit), each started with the launch file's host:= argument as on two real
machines. Optionally limits the link with `tc qdisc ... tbf`, and adds a
delay and a loss on every topic that crosses it (the launch files'
link_delay_ms / link_loss: link_relay_node on host B; this kernel has no
netem). Prints ATE,
frames tracked, keyframe masks and their delay, and the bytes per second
that crossed the link each way, beside the same graph on one host.

Called by `scripts/geoyolo bench two-host`, which builds the workspace and
sources it first; needs root (ip netns); runs on Debian's python3."""

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_live as live  # noqa: E402  (its helpers: counts, timing rows, the launch file)

PORT = 11533
ADDR_A, ADDR_B = "10.77.0.1", "10.77.0.2"


def fail(msg):
    print(f"bench two-host: error: {msg}", file=sys.stderr)
    sys.exit(1)


def sh(*cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: {r.stderr.strip()}")
    return r.stdout


class Link:
    """Two namespaces and the veth pair between them; removed on exit."""

    def __init__(self, tag, rate_mbit):
        self.a, self.b = f"gy{tag}a", f"gy{tag}b"
        self.va, self.vb = f"gy{tag}va", f"gy{tag}vb"
        self.rate_mbit = rate_mbit

    def __enter__(self):
        sh("ip", "netns", "add", self.a)
        sh("ip", "netns", "add", self.b)
        sh("ip", "link", "add", self.va, "type", "veth", "peer", "name", self.vb)
        sh("ip", "link", "set", self.va, "netns", self.a)
        sh("ip", "link", "set", self.vb, "netns", self.b)
        for ns, dev, addr in ((self.a, self.va, ADDR_A), (self.b, self.vb, ADDR_B)):
            sh("ip", "-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            sh("ip", "-n", ns, "link", "set", dev, "up")
            sh("ip", "-n", ns, "link", "set", "lo", "up")
            if self.rate_mbit:
                sh("ip", "netns", "exec", ns, "tc", "qdisc", "add", "dev", dev, "root", "tbf", "rate",
                   f"{self.rate_mbit}mbit", "burst", "256kb", "latency", "200ms")
        return self

    def __exit__(self, *exc):
        for ns in (self.a, self.b):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)

    def bytes_a(self):
        """(sent, received) bytes of host A's end of the link."""
        for line in sh("ip", "netns", "exec", self.a, "cat", "/proc/net/dev").splitlines():
            if line.strip().startswith(self.va + ":"):
                f = line.split(":", 1)[1].split()
                return int(f[8]), int(f[0])
        raise RuntimeError(f"no {self.va} in host A's /proc/net/dev")


def link_faults(fault):
    d, p = fault
    return (f", +{d:g} ms" if d else "") + (f", {100 * p:g} % lost" if p else "")


def env_for(addr):
    env = dict(os.environ, ROS_MASTER_URI=f"http://{ADDR_A}:{PORT}", ROS_IP=addr, PYTHONUNBUFFERED="1")
    env.pop("ROS_HOSTNAME", None)
    return env


def run_once(mode, link, images, fault, a, launch, source_arg, out):
    """One run; returns the row of the table."""
    os.makedirs(out, exist_ok=True)
    common = [f"{source_arg}:={os.path.abspath(a.dataset)}", f"config:={os.path.abspath(a.config)}",
              f"model:={os.path.abspath(a.model)}", "rviz:=false", f"lockstep:={'false' if a.live else 'true'}",
              f"keyframe_images:={images}", f"segment_jpeg:={'true' if a.segment_jpeg else 'false'}"]
    procs = []
    log_a = os.path.join(out, "host_a.log")
    if mode == "one host":
        cmd_a = ["ip", "netns", "exec", link.a, "roslaunch", "-p", str(PORT), "geoyolo_slam", launch,
                 f"output_dir:={out}"] + common
    else:
        common += [f"link_delay_ms:={fault[0]:g}", f"link_loss:={fault[1]:g}"]
        cmd_b = ["ip", "netns", "exec", link.b, "stdbuf", "-oL", "-eL", "roslaunch", "--wait", "geoyolo_slam", launch,
                 "host:=compute", f"output_dir:={out}"] + common
        with open(os.path.join(out, "host_b.log"), "w") as log:
            procs.append(subprocess.Popen(cmd_b, stdout=log, stderr=subprocess.STDOUT, env=env_for(ADDR_B),
                                          start_new_session=True))
        cmd_a = ["ip", "netns", "exec", link.a, "roslaunch", "-p", str(PORT), "geoyolo_slam", launch, "host:=camera",
                 f"output_dir:={out}"] + common
    with open(log_a, "w") as log:
        pa = subprocess.Popen(["stdbuf", "-oL", "-eL"] + cmd_a, stdout=log, stderr=subprocess.STDOUT,
                              env=env_for(ADDR_A), start_new_session=True)
    start = stop = None
    deadline = time.monotonic() + a.timeout_s
    while pa.poll() is None:
        if time.monotonic() > deadline:
            os.killpg(pa.pid, signal.SIGINT)
            pa.wait()
            break
        with open(log_a, errors="replace") as f:
            text = f.read()
        if start is None and "geoyolo player:" in text and " frames from " in text:
            start = (time.monotonic(), link.bytes_a())
        if start is not None and stop is None and "geoyolo player: completed" in text:
            stop = (time.monotonic(), link.bytes_a())
        time.sleep(0.1)
    for p in procs:  # host B: Ctrl-C, so that the dense node writes its map
        try:
            os.killpg(p.pid, signal.SIGINT)
            p.wait(timeout=60)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            os.killpg(p.pid, signal.SIGKILL)
    row = {"mode": mode, "rate": link.rate_mbit, "images": images, "fault": fault, "ate": None}
    traj = os.path.join(out, "trajectory.txt")
    gt = os.path.join(a.dataset, "groundtruth.txt")
    if os.path.exists(traj) and os.path.exists(gt):
        js = os.path.join(out, "ate.json")
        ev = [os.path.join(a.bin, "geoyolo_evaluate"), gt, traj, "--json", js] + (["--bonn-gt"] if a.bonn_gt else [])
        if subprocess.run(ev, capture_output=True).returncode == 0:
            import json
            with open(js) as f:
                row["ate"] = json.load(f)["ate"]["rmse"]
    row["tracked"] = live.count_poses(traj)
    delay = live.timing_row(os.path.join(out, "timing.csv"), "detection.mask_delay_frames")
    row["masks"] = int(delay["count"]) if delay else 0
    row["delay"] = float(delay["median_ms"]) if delay else float("nan")
    row["cloud"] = os.path.exists(os.path.join(out, "static_cloud.ply"))
    if start and stop and mode != "one host":
        s = stop[0] - start[0]
        row["a_to_b"] = (stop[1][0] - start[1][0]) / s / 1e6
        row["b_to_a"] = (stop[1][1] - start[1][1]) / s / 1e6
    else:
        row["a_to_b"] = row["b_to_a"] = None
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dataset", help="TUM/Bonn folder")
    ap.add_argument("--config", required=True)
    ap.add_argument("--model", required=True, help="YOLOv8-seg ONNX")
    ap.add_argument("--bin", required=True, help="folder of the geoyolo binaries")
    ap.add_argument("--bonn-gt", action="store_true")
    ap.add_argument("--rates", default="0,100,20",
                    help="link limits in Mbit/s to run, comma-separated; 0: unlimited (default 0,100,20)")
    ap.add_argument("--images", default="compressed,raw",
                    help="keyframe images on the link, comma-separated: compressed, raw (default both)")
    ap.add_argument("--faults", default="0/0",
                    help="delay ms / loss share on the cross-host topics, comma-separated pairs (default 0/0: none; "
                         "e.g. 0/0,20/0.01)")
    ap.add_argument("--segment-jpeg", action="store_true",
                    help="keyframe images to the detection node as JPEG (segment_jpeg:=true)")
    ap.add_argument("--live", action="store_true", help="play at 1x (default: lockstep)")
    ap.add_argument("--out", default="")
    ap.add_argument("--timeout-s", type=float, default=900)
    a = ap.parse_args()
    if os.geteuid() != 0:
        fail("needs root (ip netns, tc)")
    for p in (a.dataset, a.config, a.model):
        if not os.path.exists(p):
            fail(f"{p} does not exist")
    try:
        rates = [int(r) for r in a.rates.split(",")]
    except ValueError:
        fail(f"--rates {a.rates}: whole Mbit/s numbers, comma-separated")
    launch, source_arg = live.launch_for(a.config)
    base = a.out or tempfile.mkdtemp(prefix="geoyolo_two_host_")
    rows = []
    tag = str(os.getpid() % 10000)
    images = a.images.split(",")
    if any(i not in ("raw", "compressed") for i in images):
        fail(f"--images {a.images}: compressed and / or raw")
    try:
        faults = [(float(f.split("/")[0]), float(f.split("/")[1])) for f in a.faults.split(",")]
    except (ValueError, IndexError):
        fail(f"--faults {a.faults}: delay_ms/loss pairs, comma-separated")
    if any(d < 0 or not 0 <= p < 1 for d, p in faults):
        fail(f"--faults {a.faults}: delay 0 ms or more, loss in [0, 1)")
    runs = [("one host", 0, "raw", (0.0, 0.0))] + [("two hosts", r, i, f) for r in rates for f in faults for i in images]
    for k, (mode, rate, im, fault) in enumerate(runs):
        out = os.path.join(base, f"run{k + 1}")
        try:
            with Link(tag, rate) as link:
                rows.append(run_once(mode, link, im, fault, a, launch, source_arg, out))
        except RuntimeError as e:
            fail(str(e))
        r = rows[-1]
        print(f"{mode}{f', {rate} Mbit/s' if rate else ''}{link_faults(fault)}, {im} keyframe images: ATE {r['ate'] if r['ate'] is not None else float('nan'):.4f} m, "
              f"{r['tracked']} frames tracked, {r['masks']} keyframe masks (delay {r['delay']:.0f} frames), "
              f"dense map {'written' if r['cloud'] else 'MISSING'} (logs: {out})", flush=True)
    total = live.count_frames(a.dataset)
    print(f"\n{a.dataset}, {'1x' if a.live else 'lockstep'} ({launch}); host A: player, tracking, local mapping; "
          f"host B: detection, dense mapping; outputs in {base}\n")
    print("| graph | link | keyframe images | ATE RMSE m | frames tracked | keyframe masks | "
          "mask delay frames (median) | A -> B MB/s | B -> A MB/s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ate = f"{r['ate']:.4f}" if r["ate"] is not None else "-"
        mb = lambda v: "-" if v is None else f"{v:.2f}"  # noqa: E731
        link = "-" if r["mode"] == "one host" else (f"{r['rate']} Mbit/s" if r["rate"] else "veth, unlimited")
        link += link_faults(r["fault"])
        print(f"| {r['mode']} | {link} | {r['images']} | {ate} | {r['tracked']} / {total or '?'} | {r['masks']} | {r['delay']:.0f} | "
              f"{mb(r['a_to_b'])} | {mb(r['b_to_a'])} |")


if __name__ == "__main__":
    main()
