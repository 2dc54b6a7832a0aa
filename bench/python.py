#!/usr/bin/env python3
"""The Python-law benchmark (issue #41's targets), every figure measured in this one run:
start-up to the first step, private memory per agent, the cost of a call, the per-agent
compute of the example laws against the Rust ones, a realtime run under SCHED_FIFO, and
`simulate` of the paper's law in Python.

    cargo build --release --workspace --examples
    python3 bench/python.py > bench/results/python-$(date +%F).md

It runs the binaries in target/release and writes its runs under a temporary directory.
"""

import json
import os
import re
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.path.join(ROOT, "target", "release")
SWARMRT = os.path.join(BIN, "swarmrt")
PY = os.path.join(BIN, "swarmrt-py")
CONSENSUS_RS = os.path.join(BIN, "examples", "consensus")
LAWS = os.path.join(ROOT, "examples", "python")
TMP = tempfile.mkdtemp(prefix="swarmrt-bench-python-")
ZEROS = os.path.join(TMP, "zeros.py")
with open(ZEROS, "w") as f:
    f.write("class Zeros:\n    def control(self, me, others):\n        return (0.0, 0.0, 0.0)\n")

CLK_TCK = os.sysconf("SC_CLK_TCK")
N_RUN = [0]


def law(name):
    return os.path.join(LAWS, name)


def command(binary, law_file):
    return [binary] if law_file is None else [PY, "--law", law_file]


def out_dir(tag):
    N_RUN[0] += 1
    return os.path.join(TMP, f"{N_RUN[0]:02d}-{tag}")


def summary(d):
    with open(os.path.join(d, "summary.json")) as f:
        return json.load(f)


def private_kib(pid):
    """Private_Clean + Private_Dirty of a process (smaps_rollup), KiB."""
    with open(f"/proc/{pid}/smaps_rollup") as f:
        text = f.read()
    return sum(int(x) for x in re.findall(r"Private_(?:Clean|Dirty):\s+(\d+)", text))


def boot_s():
    return time.clock_gettime(time.CLOCK_BOOTTIME)


def start_s(pid):
    """When process `pid` started, in CLOCK_BOOTTIME seconds (to 1/CLK_TCK)."""
    with open(f"/proc/{pid}/stat") as f:
        rest = f.read().rsplit(")", 1)[1].split()
    return int(rest[19]) / CLK_TCK


def run(binary, law_file, scenario, agents, duration, extra=(), sample_memory=False):
    """One `run`; its summary, the seconds from the command to the first tick, and the
    median private memory of its agents (KiB) sampled mid-run."""
    d = out_dir("run")
    cmd = command(binary, law_file) + [
        "run", scenario, "--agents", str(agents), "--duration", str(duration),
        "--out", d, "--quiet", "--no-plots", *extra,
    ]
    t0 = boot_s()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    clock_start, memory = None, None
    while p.poll() is None:
        try:
            with open(os.path.join(d, "pids.json")) as f:
                pids = json.load(f)
        except (OSError, ValueError):
            time.sleep(0.01)
            continue
        if clock_start is None:
            clock_start = start_s(pids["clock"])
        if sample_memory and memory is None:
            time.sleep(duration / 2)
            kib = sorted(private_kib(pid) for pid in pids["agents"].values())
            memory = (kib[0], kib[len(kib) // 2], kib[-1])
        time.sleep(0.05)
    err = p.stderr.read().decode()
    if p.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed: {err}")
    s = summary(d)
    to_first_tick = clock_start - t0 + s["startup_s"]
    return s, to_first_tick, memory


def simulate(binary, law_file, scenario, agents=None, threads=None):
    d = out_dir("sim")
    cmd = command(binary, law_file) + ["simulate", scenario, "--out", d, "--no-plots"]
    if agents:
        cmd += ["--agents", str(agents)]
    if threads:
        cmd += ["--threads", str(threads)]
    t0 = time.monotonic()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.monotonic() - t0, summary(d)


def stage(s, name, q="p50_us"):
    return s["latency"]["stages"][name][q]


def cpu():
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return "?"


def main():
    print(f"# Python laws (swarmrt-py), {time.strftime('%Y-%m-%d')}\n")
    print(f"One run of `python3 bench/python.py` on {os.cpu_count()} CPUs ({cpu()}), "
          f"kernel {os.uname().release}, {sys.version.split()[0]}. Every figure below is from this run.\n")

    # Start-up and memory.
    print("## Start-up and memory\n")
    print("From the `run` command to the clock's first tick (the clock's start, from /proc, plus "
          "its `startup_s`), and the agents' private memory (smaps_rollup Private_*), sampled mid-run; "
          "realtime, `nominal-fda`, 4 s.\n")
    print("| law | agents | command to first tick (s) | private memory per agent, min / median / max (MiB) |")
    print("| --- | --- | --- | --- |")
    rows = [
        ("consensus.py", PY, law("consensus.py"), 100),
        ("zeros (Python)", PY, ZEROS, 100),
        ("flocking (Rust)", SWARMRT, None, 100),
        ("flocking (Rust)", SWARMRT, None, 500),
    ]
    for name, binary, lf, n in rows:
        _, first, mem = run(binary, lf, "nominal-fda", n, 4, sample_memory=True)
        m = " / ".join(f"{k / 1024:.2f}" for k in mem)
        print(f"| {name} | {n} | {first:.2f} | {m} |")

    # The call.
    print("\n## The call\n")
    print("`simulate nominal-fda --agents 100 --threads 1` (99 neighbours, 1,251 steps): the whole "
          "run's wall time per agent-step, the engine's perception and integration included. The "
          "zeros law's is an upper bound on a call, Rust to Python and back.\n")
    print("| law | wall (s) | per agent-step (µs) |")
    print("| --- | --- | --- |")
    for name, binary, lf in [
        ("zeros (Python)", PY, ZEROS),
        ("consensus.py", PY, law("consensus.py")),
        ("flocking.py", PY, law("flocking.py")),
        ("flocking (Rust)", SWARMRT, None),
    ]:
        wall, s = simulate(binary, lf, "nominal-fda", agents=100, threads=1)
        per = wall / (s["steps"] + 1) / 100 * 1e6
        print(f"| {name} | {wall:.2f} | {per:.1f} |")

    # Compute per agent in real processes.
    print("\n## Per-agent compute in a realtime run\n")
    print("The `compute` stage (perceive, control, integrate, in the agent's process), p50 and p99 "
          "over every agent-step of a 5 s realtime run of `nominal-fda`.\n")
    print("| law | N = 10: p50 / p99 (µs) | N = 100: p50 / p99 (µs) |")
    print("| --- | --- | --- |")
    laws = [
        ("zeros (Python)", PY, ZEROS),
        ("consensus.py", PY, law("consensus.py")),
        ("flocking.py", PY, law("flocking.py")),
        ("consensus (Rust, examples/consensus.rs)", CONSENSUS_RS, None),
        ("flocking (Rust)", SWARMRT, None),
    ]
    for name, binary, lf in laws:
        cells = []
        for n in (10, 100):
            s, _, _ = run(binary, lf, "nominal-fda", n, 5)
            cells.append(f"{stage(s, 'compute'):.1f} / {stage(s, 'compute', 'p99_us'):.1f}")
        print(f"| {name} | {cells[0]} | {cells[1]} |")

    # Realtime under SCHED_FIFO.
    print("\n## Realtime, N = 100, consensus.py, SCHED_FIFO\n")
    print("`swarmrt-py --law examples/python/consensus.py run nominal-fda --agents 100 "
          "--priority 80 --agent-priority 70` (25 s).\n")
    s, first, _ = run(PY, law("consensus.py"), "nominal-fda", 100, 25,
                      extra=["--priority", "80", "--agent-priority", "70"])
    lat = s["latency"]
    by = s["misses"]["steps_by_cause"]
    over = lat["steps_over_budget"]
    stalls = by.get("machine_stall", 0)
    print("| step p50 / p99 / max (ms) | steps over budget | of them machine stalls | pace |")
    print("| --- | --- | --- | --- |")
    print(f"| {stage(s, 'step') / 1e3:.2f} / {stage(s, 'step', 'p99_us') / 1e3:.2f} / "
          f"{stage(s, 'step', 'max_us') / 1e3:.2f} | {over} | {stalls} | {s['realtime_factor']:.2f}x real time |")

    # simulate of the paper's law in Python.
    print("\n## `simulate` of flocking.py\n")
    print("| scenario | flocking.py (s) | Rust law (s) | same trajectory |")
    print("| --- | --- | --- | --- |")
    for scenario in ("nominal-fda", "perturbed-fda"):
        wp, sp = simulate(PY, law("flocking.py"), scenario)
        wr, sr = simulate(SWARMRT, None, scenario)
        same = "yes" if sp["trajectory_sha256"] == sr["trajectory_sha256"] else "NO"
        print(f"| {scenario} | {wp:.2f} | {wr:.2f} | {same} |")


if __name__ == "__main__":
    main()
