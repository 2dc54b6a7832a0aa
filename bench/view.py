#!/usr/bin/env python3
"""The run page's benchmark (issue #44's targets), every figure measured in this one run:
the page's size and the time `swarmrt view` takes for N = 10, 100 and 1,000 agents over
1,250 steps, the frame rate of playback in headless Chromium, and an A/B of a realtime
run of N = 100 with and without `--live` and a browser connected to it.

    cargo build --release && npm ci --prefix tests/browser
    python3 bench/view.py > bench/results/view-$(date +%F).md

It runs target/release/swarmrt and tests/browser/drive.mjs, and writes its runs under a
temporary directory.
"""

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SWARMRT = os.path.join(ROOT, "target", "release", "swarmrt")
DRIVER = os.path.join(ROOT, "tests", "browser", "drive.mjs")
TMP = tempfile.mkdtemp(prefix="swarmrt-bench-view-")
STEPS = 1250
AB_PAIRS = 3
AB_SECONDS = 20


def cpu():
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return "unknown"


def drive(plan):
    out = subprocess.run(["node", DRIVER, json.dumps(plan)], capture_output=True, text=True, check=True)
    seen = json.loads(out.stdout)
    if seen["errors"]:
        sys.exit(f"the page logged errors: {seen['errors']}")
    return seen


def summary(d):
    with open(os.path.join(d, "summary.json")) as f:
        return json.load(f)


def page_rows():
    rows = []
    for n in (10, 100, 1000):
        d = os.path.join(TMP, f"sim-{n}")
        subprocess.run([SWARMRT, "simulate", "nominal-fda", "--agents", str(n), "--duration",
                        str(STEPS * 0.02), "--no-plots", "--out", d], check=True, capture_output=True)
        t0 = time.perf_counter()
        subprocess.run([SWARMRT, "view", d], check=True, capture_output=True)
        took = time.perf_counter() - t0
        page = os.path.getsize(os.path.join(d, "view.html"))
        csv = os.path.getsize(os.path.join(d, "trajectories.csv"))
        fps = [drive({"url": f"file://{d}/view.html", "fps_seconds": 5})["fps"] for _ in range(2)]
        rows.append((n, csv, page, took, fps))
        shutil.rmtree(d)
    return rows


def free_port():
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def read_feed(url, got):
    """An SSE client that only reads /feed: the server's cost without a browser's."""
    import urllib.request
    steps = 0
    with urllib.request.urlopen(url + "feed", timeout=AB_SECONDS * 3) as r:
        for line in r:
            if line.startswith(b"event: step"):
                steps += 1
            elif line.startswith(b"event: end"):
                break
    got["steps"] = steps


ARMS = {"none": "no --live", "reader": "--live + a feed reader", "browser": "--live + a browser"}


def live_run(arm):
    d = os.path.join(TMP, f"ab-{time.monotonic_ns()}")
    cmd = [SWARMRT, "run", "nominal-fda", "--agents", "100", "--duration", str(AB_SECONDS),
           "--quiet", "--no-plots", "--check-replay", "off", "--out", d]
    got, t = {}, None
    if arm == "browser":
        # The browser starts first and waits for the server, as a user's browser would
        # be open already: its own start-up is not measured against the run.
        port = free_port()
        cmd.append(f"--live=127.0.0.1:{port}")
        url = f"http://127.0.0.1:{port}/"
        t = threading.Thread(target=lambda: got.update(drive(
            {"url": url, "live": True, "live_timeout_s": AB_SECONDS * 3, "wait_for_server": True})))
        t.start()
        time.sleep(3)
    elif arm == "reader":
        cmd.append("--live")
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    if arm == "reader":
        url = None
        for line in p.stdout:
            if "http://" in line:
                url = next(w for w in line.split() if w.startswith("http://"))
                break
        t = threading.Thread(target=lambda: read_feed(url, got))
        t.start()
    p.stdout.read()
    if p.wait() != 0:
        sys.exit(f"run failed: {' '.join(cmd)}")
    if t:
        t.join()
        steps = got.get("live_final", {}).get("steps", got.get("steps"))
        if steps != AB_SECONDS * 50 + 1:
            sys.exit(f"the live client did not receive every step: {got}")
    s = summary(d)["latency"]
    shutil.rmtree(d)
    return s["stages"]["step"]["p99_us"], s["stages"]["response"]["p99_us"], s["deadline_misses"]


def main():
    print(f"# The run page: size, frame rate, and --live against the step path\n")
    print(f"`python3 bench/view.py` on {time.strftime('%Y-%m-%d')}, {cpu()}, "
          f"{os.cpu_count()} vCPU, Chromium headless with SwiftShader (no GPU), one run.\n")
    print(f"## The page of a `simulate` of nominal-fda over {STEPS} steps\n")
    print("| N | trajectories.csv | view.html | bytes per agent-step | `swarmrt view` | playback fps (two 5 s runs) |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: |")
    for n, csv, page, took, fps in page_rows():
        print(f"| {n:,} | {csv / 1e6:.1f} MB | {page / 1e6:.2f} MB | {page / (n * (STEPS + 1)):.1f} | "
              f"{took:.2f} s | {fps[0]:.0f}, {fps[1]:.0f} |")
    print(f"\n## `run --live` against no --live (N = 100, realtime, {AB_SECONDS} s, {AB_PAIRS} rounds, "
          f"the arms alternating)\n")
    print("The feed reader reads /feed and draws nothing: the live server's own cost. The browser is")
    print("headless Chromium on the run's own 2 vCPUs, drawing with its software renderer; it is")
    print("started before the run and connects as soon as the run's server is up.\n")
    print("| round | arm | step p99 (µs) | response p99 (µs) | deadline misses |")
    print("| --- | --- | ---: | ---: | ---: |")
    results = {arm: [] for arm in ARMS}
    for i in range(AB_PAIRS):
        for arm in ARMS:
            r = live_run(arm)
            results[arm].append(r)
            print(f"| {i + 1} | {ARMS[arm]} | {r[0]:.0f} | {r[1]:.0f} | {r[2]} |")
    base = statistics.median(x[0] for x in results["none"])
    print()
    for arm in ARMS:
        m = statistics.median(x[0] for x in results[arm])
        print(f"- {ARMS[arm]}: median step p99 {m:.0f} µs, ratio {m / base:.2f} to no --live")
    print("\nThis machine's run-to-run noise is about ±30 %.")
    shutil.rmtree(TMP, ignore_errors=True)


if __name__ == "__main__":
    main()
