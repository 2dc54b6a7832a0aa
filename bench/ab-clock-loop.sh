#!/usr/bin/env bash
# The clock's loop, build A against build B, alternating: a realtime perturbed-fda run of
# 500 agents each, twice. Usage: bench/ab-clock-loop.sh A/swarmrt B/swarmrt [seconds]
set -euo pipefail
a=${1:?the swarmrt binary of build A}
b=${2:?the swarmrt binary of build B}
secs=${3:-15}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT
grep -m1 "model name" /proc/cpuinfo
for round in 1 2; do
  for v in A B; do
    bin=$a; [ "$v" = B ] && bin=$b
    out=$dir/$v-$round
    "$bin" run perturbed-fda --agents 500 --duration "$secs" --out "$out" \
      --run "ab-clock-$v-$round-$$" > "$out.log" 2>&1
    python3 - "$v" "$round" "$out" <<'PY'
import json, sys
v, r, d = sys.argv[1:]
s = json.load(open(d + "/summary.json"))
l = s["latency"]; st = l["stages"]["step"]
print(f"| {v} | {r} | {s['realtime_factor']:.3f} | {st['p50_us']:.0f} | {st['p99_us']:.0f} "
      f"| {st['p999_us']:.0f} | {l['deadline_misses']} |")
PY
  done
done
