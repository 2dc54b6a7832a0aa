#!/usr/bin/env python3
"""`swarmrt margin`'s benchmark and its disagreements, every figure measured in this run:

1. its cost: wall time and peak memory at N = 10 and N = 100 (the paper's reactive law
   in the `both` reading, and examples/consensus.rs in the delayed reading), with the
   eigenvalue problems it solved;
2. why the prediction and the measured break points disagree where they do: for each
   law and reading, over seeds 0..SEEDS-1 without noise, at which delays the run still
   reaches a steady state (`margin --at-delay TAU` finds one), and the tau_c there.

    cargo build --release --examples
    python3 bench/margin.py > bench/results/margin-$(date +%F).md
"""

import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SWARMRT = os.path.join(ROOT, "target", "release", "swarmrt")
CONSENSUS = os.path.join(ROOT, "target", "release", "examples", "consensus")
SEEDS = 20
DELAYS = [0.1, 0.2, 0.3, 0.4, 0.5, 0.55, 0.6]


def cpu():
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return "unknown"


def margin(exe, args):
    """(json or None, stderr, wall s, peak KiB) of one `margin ... --json`."""
    t = time.monotonic()
    p = subprocess.run(
        ["/usr/bin/time", "-f", "%M", exe, "margin", *args, "--json"],
        capture_output=True,
        text=True,
    )
    wall = time.monotonic() - t
    lines = p.stderr.strip().splitlines()
    peak = int(lines[-1]) if lines and lines[-1].isdigit() else 0
    err = "\n".join(lines[:-1])
    return (json.loads(p.stdout) if p.returncode == 0 else None), err, wall, peak


def cost():
    print("## Cost\n")
    print("| law | reading | N | wall (s) | peak memory (MiB) | eigenvalue problems | law calls | tau_c (s) |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    cases = [
        (SWARMRT, "reactive", "nominal-reactive", ["--set", "reading=both"]),
        (CONSENSUS, "consensus", "nominal-fda", ["--set", "reading.own_state=delayed"]),
    ]
    for exe, law, scenario, flags in cases:
        for n in (10, 100):
            m, err, wall, peak = margin(exe, [scenario, "--agents", str(n), *flags])
            if m is None:
                print(f"| {law} | {' '.join(flags[1::2])} | {n} | {wall:.2f} | {peak / 1024:.0f} | – | – | {err[:80]} |")
                continue
            print(
                f"| {law} | {' '.join(flags[1::2])} | {n} | {wall:.2f} | {peak / 1024:.0f} | "
                f"{m['margin']['solves']} | {m['evaluations']} | {m['tau_c']:.3f} |"
            )
    print()


def steady():
    print(f"## Steady states under delay (no noise, seeds 0..{SEEDS - 1})\n")
    print("Per delay: the seeds whose run reaches a steady state by 4 T (`margin --at-delay TAU`), and the median tau_c linearised there.\n")
    head = " | ".join(f"{t} s" for t in DELAYS)
    print(f"| law | reading | tau_c, no delay | {head} |")
    print("| --- | --- | --- |" + " --- |" * len(DELAYS))
    for scenario, law in (("perturbed-fda", "fda"), ("perturbed-reactive", "reactive")):
        for reading in ("default", "both"):
            row = []
            for tau in [0.0, *DELAYS]:
                found = []
                for seed in range(SEEDS):
                    m, _, _, _ = margin(
                        SWARMRT,
                        [scenario, "--set", f"reading={reading}", "--seed", str(seed), "--at-delay", str(tau)],
                    )
                    if m is not None and m["tau_c"] is not None:
                        found.append(m["tau_c"])
                found.sort()
                med = f"{found[len(found) // 2]:.3f}" if found else "–"
                row.append(f"{len(found)}/{SEEDS}, {med}")
            print(f"| {law} | {reading} | {' | '.join(row)} |")
    print()


def main():
    print(f"# swarmrt margin, {time.strftime('%Y-%m-%d')}\n")
    print(f"CPU: {cpu()}, {os.cpu_count()} vCPU. Command: `python3 bench/margin.py`.\n")
    cost()
    steady()
    sys.stdout.flush()


if __name__ == "__main__":
    main()
