#!/bin/bash
# A/B of the journal's cost to the step loop: realtime runs of perturbed-fda under
# SCHED_FIFO (the scale benchmark's `--priority 80 --agent-priority 70`) for 25 s, with
# the build before the journal (OLD, default /tmp/old/target/release/swarmrt: a worktree
# of 7d433f5) against this one, alternating, twice per N; this build's runs skip their
# replay check (--check-replay off) so that only the run is timed.
# Usage: [ROUNDS="1 2 3"] bench/ab-journal.sh [OLD_BINARY] [N...]
set -u
here=$(cd "$(dirname "$0")/.." && pwd)
old=${1:-/tmp/old/target/release/swarmrt}
shift || true
agents=${*:-100 500}
work=$(mktemp -d)
cd "$work"
for n in $agents; do
  for round in ${ROUNDS:-1 2}; do
    for v in old new; do
      case $v in
        old) bin=$old; extra=() ;;
        new) bin=$here/target/release/swarmrt; extra=(--check-replay off) ;;
      esac
      out=$work/$v-$n-$round
      $bin run perturbed-fda --agents "$n" --duration 25 --priority 80 --agent-priority 70 --quiet --no-plots --out "$out" "${extra[@]}" > "$out.log" 2>&1
      python3 - "$v" "$n" "$round" "$out" <<'PY'
import json, os, sys
v, n, r, d = sys.argv[1:5]
s = json.load(open(d + '/summary.json'))
l = s['latency']; st = l['stages']['step']; c = l['stages']['collect']
j = os.path.getsize(d + '/journal.txt') if os.path.exists(d + '/journal.txt') else 0
c2 = {k: n for k, n in s.get('misses', {}).get('states_by_cause', {}).items() if n}
p = s.get('probe') or {}
print(f"N={n} {v} {r}: step p50 {st['p50_us']/1e3:.2f} p99 {st['p99_us']/1e3:.2f} p99.9 {st['p999_us']/1e3:.2f} max {st['max_us']/1e3:.2f} ms; "
      f"collect p50 {c['p50_us']/1e3:.2f} ms; {s['steps_per_s']:.1f} steps/s; misses {l['deadline_misses']} stale {l['stale_samples']} {c2}; probe max {p.get('max_ms', '-')} ms; journal {j} B")
PY
      rm -rf "$out" "$out.log"
    done
  done
done
rm -rf "$work"
