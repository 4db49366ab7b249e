#!/usr/bin/env bash
# The cycle's overruns under the demo's workload, for both bus schedules (daemon/rt_loop.hpp:
# forcefreed --schedule sync-last | wait), next to cyclictest run over the same seconds.
# Per slice: ffsim (demo plant, SCHED_FIFO 70 as in scripts/demo) + forcefreed (as scripts/demo
# starts it) in teach with `ffctl teach`'s live table and ffsim's hand moving the arm, and
# cyclictest -p 80 -i 1000 alongside; overruns = cycles that ended after the next deadline,
# late = cyclictest wake-ups more than 1 period (1000 us) late. Slices in ABBA order so that a
# drifting shared machine hits both schedules alike.
#   sudo bench/schedule_overruns.sh [SLICES_PER_SCHEDULE (4)] [SECONDS_PER_SLICE (10)]
# Needs a build (scripts/build --demo) and rt-tests; prints one line per slice and the totals.
# Not a test: the figures depend on the machine.
set -euo pipefail
cd "$(dirname "$0")/.."
slices=${1:-4} secs=${2:-10}
B=build
command -v cyclictest >/dev/null || { echo "schedule_overruns: needs cyclictest (apt-get install rt-tests)" >&2; exit 2; }
tmp=$(mktemp -d /tmp/ff-schedule-XXXXXX)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$tmp"
}
trap cleanup EXIT
rt=()
chrt -f 70 true 2>/dev/null && rt=(chrt -f 70)

slice() {  # SCHEDULE INDEX -> "overruns late"
  local s=$1 i=$2 run="$tmp/$1-$2" bus="sim:sched$$-$2"
  mkdir -p "$run"
  local ffctl="$B/tools/ffctl/ffctl --socket $run/pendant.sock"
  "${rt[@]}" "$B/drivers/ffsim/ffsim" --plant config/plants/demo.yaml --bus "$bus" --ctl "$run/ffsim.sock" >"$run/ffsim.out" 2>&1 &
  local sim=$!
  pids+=($sim)
  for _ in $(seq 200); do grep -q "ffsim: ready" "$run/ffsim.out" && break; sleep 0.1; done
  "$B/daemon/forcefreed" --config config/robots/industrial-6kg-1400mm.yaml --bus "$bus" --socket "$run/pendant.sock" \
    --log-dir "$run/logs" --no-rt --max-missed 200 --overrun-budget 100000 --schedule "$s" >"$run/ff.out" 2>&1 &
  local d=$!
  pids+=($d)
  for _ in $(seq 200); do grep -q "forcefreed: ready" "$run/ff.out" && break; sleep 0.1; done
  $ffctl mode hold >/dev/null
  sleep 1
  $ffctl teach >/dev/null &
  local t=$!
  sleep 0.5
  "$B/drivers/ffsim/ffsim" ctl --ctl "$run/ffsim.sock" hand --offset 0.30,0.20,-0.10 --stiffness 400 --damping 80 --max-force 150 >/dev/null
  local o0 o1
  o0=$($ffctl --json status | sed -n 's/.*"overruns":\([0-9]*\).*/\1/p')
  cyclictest -q -m -p 80 -i 1000 -h 5000 -D "$secs" >"$run/cyc.out" 2>&1
  o1=$($ffctl --json status | sed -n 's/.*"overruns":\([0-9]*\).*/\1/p')
  local mode
  mode=$($ffctl status | awk '/^mode /{print $2; exit}')
  kill -INT "$t" 2>/dev/null || true
  wait "$t" 2>/dev/null || true
  kill "$d" "$sim" 2>/dev/null || true
  wait "$d" "$sim" 2>/dev/null || true
  local late
  late=$(awk '!/^#/ && $1 + 0 > 1000 { n += $2 } /Histogram Overflows/ { n += $NF } END { print n + 0 }' "$run/cyc.out")
  echo "$((o1 - o0)) $late $mode"
}

declare -A over late
over[sync-last]=0 over[wait]=0 late[sync-last]=0 late[wait]=0
echo "slice  schedule   seconds  overruns  cyclictest_late(>1ms)  mode_at_end  load1"
for ((k = 0; k < slices; ++k)); do
  if ((k % 2 == 0)); then order=(sync-last wait); else order=(wait sync-last); fi
  for s in "${order[@]}"; do
    read -r o l m < <(slice "$s" "$k")
    over[$s]=$((over[$s] + o))
    late[$s]=$((late[$s] + l))
    printf "%5d  %-9s  %7d  %8d  %21d  %-11s  %s\n" "$k" "$s" "$secs" "$o" "$l" "$m" "$(cut -d' ' -f1 /proc/loadavg)"
  done
done
total=$((slices * secs))
for s in sync-last wait; do
  awk -v s="$s" -v o="${over[$s]}" -v l="${late[$s]}" -v t="$total" \
    'BEGIN { printf "figure overruns_per_s_%s: %.2f  (cyclictest late wake-ups per s over the same seconds: %.2f; %d s)\n", s, o / t, l / t, t }'
done
