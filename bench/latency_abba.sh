#!/usr/bin/env bash
# Wake-up latency of forcefreed's cycle against cyclictest, settled statistically (issue 12):
# PAIRS interleaved pairs of slices per condition (ABBA: A B, B A, A B, ...; 2 x PAIRS slices),
# idle and with `stress-ng --cpu 1` on the other core, and per condition
#   - the geometric mean of the per-pair p99 ratios (ours / cyclictest) with a 95 % bootstrap
#     interval (10 000 resamples of the pairs; targets: mean <= 1.1, upper bound <= 1.3);
#   - the cycle's own compute time p99.9 (wake-up to the end of ControlCycle::step(): SYNC,
#     law, RPDOs, telemetry; an upper bound of wake to write) as % of the period (target <= 25 %),
#     on the monotonic clock and as the RT thread's own CPU time (bench_daemon "compute cpu":
#     CLOCK_THREAD_CPUTIME_ID from the bus read to the end of the bus write), which time spent
#     preempted by other threads does not inflate.
#   sudo bench/latency_abba.sh [PAIRS (24)] [SECONDS_PER_SLICE (4)] [BUILD_DIR (build)]
#
# A = build/bench/bench_daemon --only compute --seconds S: forcefreed's cycle as daemon/main.cpp
#     wires it (RtLoop in an RtThread, SCHED_FIFO 80, CPU 1, mlockall) against ffsim's six
#     drives on a sim: bus (its own unique name), hold for S s, then teach with ffsim's hand
#     moving the arm for S s. The slice's figures are the teach phase's (the daemon's own
#     RtLoop histograms: wake-up latency and compute time, 1 us bins).
# B = cyclictest -m -p 80 -i 1000 -a 1 -h 10000 -D S: same priority, period, CPU, duration.
# Needs root (SCHED_FIFO), rt-tests, stress-ng and `cmake --build build --target bench_daemon`.
# Not a test: the figures depend on the machine (other processes share it: the load average
# is printed per slice and at the end).
set -euo pipefail
cd "$(dirname "$0")/.."
pairs=${1:-24}
secs=${2:-4}
B=${3:-build}
cpu=1 prio=80 period_us=1000
for c in cyclictest stress-ng python3; do
  command -v $c >/dev/null || { echo "latency_abba: needs $c (apt-get install rt-tests stress-ng)" >&2; exit 2; }
done
[[ -x $B/bench/bench_daemon ]] || { echo "latency_abba: $B/bench/bench_daemon missing (cmake --build $B --target bench_daemon)" >&2; exit 2; }
tmp=$(mktemp -d /tmp/ff-abba-XXXXXX)
stress=
cleanup() {
  [[ -n $stress ]] && kill "$stress" 2>/dev/null || true
  wait 2>/dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT

# p99 (us) of a cyclictest histogram (-h output: "BIN COUNT" lines, overflows counted above).
cyc_p99() {
  awk '!/^#/ && NF >= 2 { c[$1 + 0] += $2; n += $2 } /Histogram Overflows/ { over += $NF }
       END { n += over; rank = int(0.99 * (n - 1)) + 1; s = 0
             for (i = 0; i < 10000; ++i) { s += c[i]; if (s >= rank) { print i + 1; exit } } print 10000 }' "$1"
}

slice_a() {  # -> "wakeup_p99 compute_p999 compute_cpu_p999" of the teach phase
  local out=$tmp/a.out
  "$B/bench/bench_daemon" --only compute --seconds "$secs" --priority $prio --cpu $cpu >"$out" 2>&1 || true
  local teach
  teach=$(sed -n '/^== teach/,$p' "$out")
  echo "$(grep -m1 '^ *wake-up' <<<"$teach" | grep -oP 'p99 +\K[0-9]+') $(grep -m1 '^ *compute ' <<<"$teach" | grep -oP 'p99\.9 +\K[0-9]+')" \
    "$(grep -m1 '^ *compute cpu' <<<"$teach" | grep -oP 'p99\.9 +\K[0-9]+')"
}
slice_b() {
  cyclictest -q -m -p $prio -i $period_us -a $cpu -h 10000 -D "$secs" >"$tmp/b.out" 2>/dev/null || true
  cyc_p99 "$tmp/b.out"
}

run_condition() {  # NAME
  local name=$1 k a b w c u
  echo "== $name: $pairs pairs x 2 slices of $secs s (ABBA)"
  echo "pair  order  ours_p99_us  cyclictest_p99_us  ratio  ours_compute_p999_us  ours_compute_cpu_p999_us  load1"
  for ((k = 0; k < pairs; ++k)); do
    if ((k % 2 == 0)); then
      read -r w c u < <(slice_a); b=$(slice_b); order=AB
    else
      b=$(slice_b); read -r w c u < <(slice_a); order=BA
    fi
    if [[ -z $w || -z $c || -z $u || -z $b ]]; then
      echo "latency_abba: slice $k failed:" >&2; tail -5 "$tmp/a.out" >&2; continue
    fi
    echo "$name $w $b $c $u" >>"$tmp/slices"
    printf "%4d  %5s  %11s  %17s  %5.2f  %20s  %24s  %s\n" "$k" "$order" "$w" "$b" "$(awk -v a="$w" -v b="$b" 'BEGIN{print a / b}')" "$c" \
      "$u" "$(cut -d' ' -f1 /proc/loadavg)"
  done
}

echo "latency_abba: period $period_us us, SCHED_FIFO $prio, CPU $cpu; load at start $(cut -d' ' -f1-3 /proc/loadavg)"
run_condition idle
taskset -c 0 stress-ng --cpu 1 --timeout "$((pairs * (4 * secs + 8) + 60))s" >/dev/null 2>&1 &
stress=$!
sleep 2
run_condition loaded
kill "$stress" 2>/dev/null || true
wait "$stress" 2>/dev/null || true
stress=
echo "load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$tmp/slices" "$period_us" <<'PY'
import math, random, sys
rows = [l.split() for l in open(sys.argv[1])]
period = float(sys.argv[2])
rng = random.Random(12)  # fixed seed: the same slices give the same interval
for cond in ("idle", "loaded"):
    r = [(float(w), float(b), float(c), float(u)) for n, w, b, c, u in rows if n == cond]
    if not r: continue
    logs = [math.log(w / b) for w, b, _, _ in r]
    m = len(logs)
    gm = math.exp(sum(logs) / m)
    boot = sorted(math.exp(sum(rng.choice(logs) for _ in range(m)) / m) for _ in range(10000))
    lo, hi = boot[249], boot[9749]
    print("figure %s_p99_ratio_geomean: %.2f  95%% bootstrap [%.2f, %.2f]  (%d pairs; targets mean <= 1.1, upper <= 1.3: %s)"
          % (cond, gm, lo, hi, m, "met" if gm <= 1.1 and hi <= 1.3 else "NOT met"))
    for what, col in (("compute", 2), ("compute_cpu", 3)):
        comp = sorted(x[col] for x in r)
        print("figure %s_%s_p999_us: median %.0f, max %.0f over the slices = %.1f %% / %.1f %% of the period (target <= 25 %%: %s)"
              % (cond, what, comp[m // 2], comp[-1], 100 * comp[m // 2] / period, 100 * comp[-1] / period,
                 "met" if comp[-1] <= 0.25 * period else "NOT met (max)" if comp[m // 2] <= 0.25 * period else "NOT met"))
PY
