#!/bin/bash
# A/B of the step path: a realtime run at N = 100 under SCHED_FIFO for 25 s, with the
# build before the miss records (OLD, default /tmp/old/target/release/swarmrt: a
# worktree of 8fda478) against this one with the probe off and on, alternating, twice.
# Usage: bench/ab-miss-records.sh [OLD_BINARY]
set -u
here=$(cd "$(dirname "$0")/.." && pwd)
old=${1:-/tmp/old/target/release/swarmrt}
work=$(mktemp -d)
cd "$work"
for round in 1 2; do
  for v in old new-off new-on; do
    case $v in
      old) bin=$old; extra=() ;;
      new-off) bin=$here/target/release/swarmrt; extra=(--probe off) ;;
      new-on) bin=$here/target/release/swarmrt; extra=(--probe on) ;;
    esac
    out=$work/$v-$round
    rm -rf $out
    $bin run perturbed-fda --agents 100 --duration 25 --priority 80 --agent-priority 70 --quiet --no-plots --out $out "${extra[@]}" > $out.log 2>&1
    python3 - "$v" "$round" "$out" <<'PY'
import json,sys
v,r,d=sys.argv[1:4]
s=json.load(open(d+'/summary.json'))
l=s['latency']; st=l['stages']['step']
c=s.get('misses',{}).get('states_by_cause',{})
c={k:n for k,n in c.items() if n}
print(f"{v} {r}: step p50 {st['p50_us']/1e3:.2f} p99 {st['p99_us']/1e3:.2f} p99.9 {st['p999_us']/1e3:.2f} max {st['max_us']/1e3:.2f} ms; misses {l['deadline_misses']} over {l['steps_over_budget']} causes {c} probe {s.get('probe',{}) and s['probe'].get('max_ms')}")
PY
    rm -rf $out
  done
done
rm -rf "$work"
