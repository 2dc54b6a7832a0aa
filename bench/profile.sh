#!/usr/bin/env bash
# Where the CPU goes in a run of N agent processes: `perf record -a` for a few seconds in
# the middle of the run, every sample put in one bucket by its thread (the clock, its
# recorder thread, the agents, idle) and by its symbol.
#
#   bench/profile.sh [N] [SECONDS] [runtime|baseline] [fast|realtime]
#
# runtime (the default): `swarmrt run perturbed-fda`; baseline: the bare iceoryx2 pattern
# of `swarmrt-bench scale` (same processes, same wake-ups, no model and no recording).
# fast (the default) steps as fast as the agents answer; realtime steps every 20 ms, as
# a real run does, so each agent sleeps between its steps. Defaults: 100 agents,
# 3 s. Needs perf, and root for `perf record -a`; run it from the repository after
# `cargo build --release --workspace`.
#
# Prints a markdown table: each bucket's share of the CPUs, and its CPU time per step
# and per agent step at the run's own pace. bench/results/profile.md holds both modes.
# With PERF_DATA=FILE the samples are kept there, for `perf report -i FILE --tid ...`
# (the clock's thread id is printed on stderr).
set -euo pipefail
n=${1:-100}
secs=${2:-3}
mode=${3:-runtime}
pace_mode=${4:-fast}
release=${RELEASE:-target/release}
command -v perf >/dev/null || { echo "bench/profile.sh: perf is not installed" >&2; exit 2; }
[ -x "$release/swarmrt" ] && [ -x "$release/swarmrt-bench" ] || {
    echo "bench/profile.sh: no $release/swarmrt or swarmrt-bench (cargo build --release --workspace)" >&2
    exit 2
}
[[ "$n" =~ ^[0-9]+$ ]] && [ "$n" -ge 2 ] || { echo "bench/profile.sh: N must be an integer >= 2, not \`$n\`" >&2; exit 2; }
[[ "$secs" =~ ^[0-9]+$ ]] && [ "$secs" -ge 1 ] || { echo "bench/profile.sh: SECONDS must be an integer >= 1, not \`$secs\`" >&2; exit 2; }
case "$pace_mode" in
fast) run_flags=(--mode fast) bench_flags=() ;;
realtime) run_flags=(--mode realtime) bench_flags=(--realtime) ;;
*)
    echo "bench/profile.sh: the pace must be fast or realtime, not \`$pace_mode\`" >&2
    exit 2
    ;;
esac
run="profile-$mode-$$"
work=$(mktemp -d)
pids=()
cleanup() {
    # The baseline's processes have no orderly stop (iceoryx2 takes SIGINT for its
    # own): they are killed, and `swarmrt clean` removes what they leave.
    # (bash reports each killed job on its own stderr: nothing to report.)
    exec 2>/dev/null
    for p in "${pids[@]}"; do kill -KILL "$p" || true; done
    wait || true
    "$release/swarmrt" clean >/dev/null 2>&1 || true
    rm -rf "$work"
}
trap cleanup EXIT

case "$mode" in
runtime)
    "$release/swarmrt" run perturbed-fda --agents "$n" "${run_flags[@]}" --duration 2000 \
        --out "$work/run" --run "$run" --quiet >"$work/log" 2>&1 &
    pids+=($!)
    ;;
baseline)
    # Long enough to outlast the profile; stopped below once it is taken.
    "$release/swarmrt-bench" baseline-clock --run "$run" --agents "$n" --steps 100000000 \
        "${bench_flags[@]}" --out "$work/base.json" &
    pids+=($!)
    for ((id = 0; id < n; id++)); do
        "$release/swarmrt-bench" baseline-agent --run "$run" --agents "$n" --id "$id" &
        pids+=($!)
    done
    ;;
*)
    echo "bench/profile.sh: mode must be runtime or baseline, not \`$mode\`" >&2
    exit 2
    ;;
esac
# Past the start-up: the clock is stepping.
sleep 4
# (the runtime's clock runs as `swarmrt launched clock RUN`, the baseline's with --run)
clock=$(pgrep -f "(swarmrt launched clock|baseline-clock .*--run) $run( |$)" | head -1 || true)
if [ -z "$clock" ]; then
    echo "bench/profile.sh: the run's clock is not running 4 s after the start" >&2
    tail -5 "$work/log" >&2 2>/dev/null || true
    exit 1
fi
perf record -a -g -o "$work/perf.data" -- sleep "$secs" 2>/dev/null
if [ -n "${PERF_DATA:-}" ]; then
    cp "$work/perf.data" "$PERF_DATA"
    echo "bench/profile.sh: samples in $PERF_DATA; the clock's thread is $clock" >&2
fi
# The pace over the profile: the run's own summary line (runtime), or the clock's
# steps counted by its progress file (baseline: it writes its result only at the end).
if [ "$mode" = runtime ]; then
    sleep 1
    kill -INT "${pids[0]}"
    wait "${pids[0]}" || true
    pace=$(grep -o 'pace *[0-9]* steps/s' "$work/log" | grep -o '[0-9]*')
else
    # The baseline clock prints nothing while it steps: its pace is counted from the
    # tick word of the run's wake-up page, sampled over one second.
    page=$(ls /dev/shm | grep "^iox2_swarmrt_$run.*wake\$" | head -1)
    t0=$(od -An -tu4 -N4 "/dev/shm/$page" | tr -d ' ')
    sleep 1
    t1=$(od -An -tu4 -N4 "/dev/shm/$page" | tr -d ' ')
    pace=$((t1 - t0))
fi
cores=$(nproc)
steps=$((pace * secs))

perf report -i "$work/perf.data" --no-children -n --sort pid,comm,dso,sym -g none -t ';' \
    2>/dev/null | grep -v '^#' | grep -v '^$' |
    awk -F';' -v clock="$clock" -v steps="$steps" -v n="$n" -v cores="$cores" -v secs="$secs" \
        -v mode="$mode" -v pace_mode="$pace_mode" '
    function trim(s) { gsub(/^ +| +$/, "", s); return s }
    {
        count = trim($2); split(trim($3), t, ":"); tid = t[1]; comm = trim($4)
        dso = trim($5); sym = trim($6); kernel = (sym ~ /^\[k\]/)
        if (comm == "swapper") b = "idle"
        else if (tid == clock) b = kernel ? "clock: kernel (the futex wake-up of the agents)" \
                                          : "clock: user (drain, core, histograms, publish)"
        else if (comm == "recorder") b = "clock: recorder thread (CSV rows, metrics, hash)"
        else if (comm ~ /^swarmrt/) {
            if (kernel) b = "agents: kernel (futex wait, context switches)"
            else if (dso ~ /libm/ || sym ~ /swarmrt_agents|LocalKey|memset|rand|glam|round/) \
                b = "agents: the model (perceive, control, integrate)"
            else if (sym ~ /iceoryx2/) b = "agents: iceoryx2 (tick in, state out)"
            else b = "agents: the rest (the step loop, protocol core, clock_gettime, libc)"
        } else b = "other processes"
        got[b] += count; total += count
    }
    END {
        printf "%s, %s, N = %d, %.0f steps/s (its own pace), %d CPUs, %d samples in %d s\n\n", \
            mode, pace_mode, n, steps / secs, cores, total, secs
        print "| where | share of the CPUs | CPU µs per step | per agent step (µs) |"
        print "| --- | --- | --- | --- |"
        order = "sort -t \"|\" -k3 -rn"
        for (b in got) {
            us = got[b] / total * cores * secs / steps * 1e6
            printf "| %s | %.1f %% | %.0f | %.2f |\n", b, 100 * got[b] / total, us, us / n | order
        }
        close(order)
    }'
