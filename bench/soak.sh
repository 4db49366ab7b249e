#!/usr/bin/env bash
# Soak (issue 12, reliability campaign): MINUTES of alternating teach and playback with the
# recorder on and `stress-ng --cpu 1` on the other core, forcefreed + ffsim + ffctl as the
# operator runs them (processes, sim: bus with a unique name).
#   sudo bench/soak.sh [MINUTES (30)] [BUILD_DIR (build)]
#   FF_SOAK_PLAYBACK=1 sudo bench/soak.sh ...   teach once, then only play those waypoints back,
#       round after round (issue 11: minutes of free playback, no contact may be detected)
# Needs a build (forcefreed, ffsim, ffctl) and stress-ng; root for SCHED_FIFO (else --no-rt and
# the figures are not real-time). Not a test: the figures depend on the machine.
#
# Wiring: ffsim (demo plant) at SCHED_FIFO 70 as in scripts/demo; forcefreed with its defaults
# (cycle SCHED_FIFO 80 pinned to CPU 1, pendant thread 70) but the fault budgets relaxed like
# tests/hil (--max-missed 200 --overrun-budget 1000) so that a stall of the shared VM is
# counted, not the end of the soak; stress-ng --cpu 1 pinned to CPU 0 (the other core).
# One round (about 40 s on a quiet machine, 2 min at load 14): record start; `ffctl teach` (the enabling keepalive) while ffsim's
# hand spring pulls the TCP out and back (two offsets, a waypoint at each pose); Ctrl-C to
# hold; `ffctl play --speed 0.5` through the waypoints until the mode is back to hold;
# waypoint clear; record stop. A round that ends in fault is counted, its events kept, and
# `ffctl reset` + `mode hold` carry on.
#
# Figures (printed at the end, `figure NAME: VALUE`):
#   overruns, missed_deadlines   the daemon's counters (ffctl status rt.*) over the soak
#   wakeup_p999_us               the daemon's own wake-up latency histogram (RtLoop::
#                                wakeup_latency(), all cycles since start), read from its
#                                sd_notify STATUS= line (NOTIFY_SOCKET points at a listener here)
#   latency histogram            of every recorded cycle, from the logs' t_s (the wake-up
#                                time): the wake-up phase on the 1 ms grid (1 us bins)
#                                relative to the fastest wake-up (found as the end of the
#                                empty bins before the most common phase, so the fastest
#                                is 0: add the machine's minimal latency); a wake-up late by one
#                                period or more folds modulo the period and is counted in
#                                missed_deadlines instead
#   recorder dropped / gaps      summed over the rounds' recordings (status.recorder.*) and the
#                                seq gaps seen in the logs
#   rss                          VmRSS of forcefreed and ffsim sampled every minute: first, last, max
#   faults                       rounds that ended in fault (and their latched causes)
#   playback_s                   time in playback (mode polled every 0.5 s), summed
#   contacts                     contact events latched (status.contact, each new cycle once),
#                                in any mode; each is listed with its force
set -euo pipefail
cd "$(dirname "$0")/.."
mins=${1:-30}
B=${2:-build}
for x in "$B/daemon/forcefreed" "$B/drivers/ffsim/ffsim" "$B/tools/ffctl/ffctl"; do
  [[ -x $x ]] || { echo "soak: $x missing (build forcefreed ffsim ffctl)" >&2; exit 2; }
done
command -v stress-ng >/dev/null || { echo "soak: needs stress-ng (apt-get install stress-ng)" >&2; exit 2; }
tmp=$(mktemp -d /tmp/ff-soak-XXXXXX)
bus=sim:soak-$$
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  [[ -n ${FF_SOAK_KEEP:-} ]] && echo "soak: kept $tmp" || rm -rf "$tmp"
}
trap cleanup EXIT
rt=() nort=()
if chrt -f 70 true 2>/dev/null; then rt=(chrt -f 70); else nort=(--no-rt); echo "WARNING: no SCHED_FIFO: figures are NOT real-time"; fi

# The latency histogram of one log (t_s column), accumulated into hist.json.
cat >"$tmp/hist.py" <<'PY'
import json, os, sys
log, out, period_ns = sys.argv[1], sys.argv[2], 1_000_000
h = json.load(open(out)) if os.path.exists(out) else {"bins_us": [0] * 1000, "rows": 0, "seq_gaps": 0}
t0 = None; last_seq = None
ph = []
for line in open(log):
    if line[0] in "#t": continue
    f = line.rstrip("\n").split(",")
    t = round(float(f[0]) * 1e9)
    seq = int(f[-1])
    if last_seq is not None and seq != last_seq + 1: h["seq_gaps"] += seq - last_seq - 1
    last_seq = seq
    ph.append(t % period_ns)
# Each log restarts t_s at 0 (its first row): phases are relative to that row's wake-up.
# Align on the fastest wake-up: latencies have a hard lower bound, so walk back (circularly)
# from the most common phase until 3 bins in a row hold at most 1/1000 of its count (the
# long tail of late wake-ups folds back in front of the peak, so "empty" is too strict);
# the bin after them is latency 0.
if ph:
    c = [0] * 1000
    for p in ph: c[p // 1000] += 1
    lo = max(range(1000), key=lambda i: c[i]); floor = c[lo] / 1000.0; low = 0
    for _ in range(999):
        lo = (lo - 1) % 1000
        low = low + 1 if c[lo] <= floor else 0
        if low == 3: break
    lo = (lo + 3) % 1000
    for i in range(1000): h["bins_us"][(i - lo) % 1000] += c[i]
    h["rows"] += len(ph)
json.dump(h, open(out, "w"))
PY

# sd_notify listener: the daemon's STATUS= lines (once a second) with the wake-up p99.9.
python3 - "$tmp/notify.sock" "$tmp/notify.log" <<'PY' &
import socket, sys, time
s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM); s.bind(sys.argv[1])
out = open(sys.argv[2], "w")
while True:
    m = s.recv(4096).decode(errors="replace")
    for l in m.split("\n"):
        if l.startswith("STATUS="): out.write("%.0f %s\n" % (time.time(), l[7:])); out.flush()
PY
pids+=($!)
for _ in $(seq 50); do [[ -S $tmp/notify.sock ]] && break; sleep 0.1; done

"${rt[@]}" "$B/drivers/ffsim/ffsim" --plant config/plants/demo.yaml --bus "$bus" --ctl "$tmp/ffsim.sock" >"$tmp/ffsim.out" 2>&1 &
sim=$!
pids+=($sim)
for _ in $(seq 200); do grep -q "ffsim: ready" "$tmp/ffsim.out" && break; sleep 0.1; done
NOTIFY_SOCKET=$tmp/notify.sock "$B/daemon/forcefreed" --config config/robots/industrial-6kg-1400mm.yaml --bus "$bus" \
  --socket "$tmp/pendant.sock" --log-dir "$tmp/logs" --cpu 1 --max-missed 200 --overrun-budget 1000 "${nort[@]}" \
  >"$tmp/ff.out" 2>&1 &
ffd=$!
pids+=($ffd)
for _ in $(seq 200); do grep -q "forcefreed: ready" "$tmp/ff.out" && break; sleep 0.1; done
grep -q "forcefreed: ready" "$tmp/ff.out" || { cat "$tmp/ff.out" >&2; exit 1; }
ffctl() { "$B/tools/ffctl/ffctl" --socket "$tmp/pendant.sock" "$@"; }
hand() { "$B/drivers/ffsim/ffsim" ctl --ctl "$tmp/ffsim.sock" "$@" >/dev/null; }
mode() { ffctl status | awk '/^mode /{print $2; exit}'; }
jget() { ffctl --json status | python3 -c "import json,sys; s=json.load(sys.stdin); print($1)"; }
rss() { awk '/^VmRSS/{print $2}' "/proc/$1/status" 2>/dev/null || echo 0; }

taskset -c 0 stress-ng --cpu 1 --timeout "$((mins * 60 + 120))s" >/dev/null 2>&1 &
pids+=($!)
ffctl mode hold >/dev/null
sleep 1
start=$(date +%s)
end=$((start + mins * 60))
echo "soak: $mins min on $bus, forcefreed pid $ffd, ffsim pid $sim; $(grep -m1 'cycle thread\|real-time\|SCHED' "$tmp/ff.out" || true)"
echo "minute  forcefreed_rss_kB  ffsim_rss_kB  overruns  missed  load1  mode"
next_sample=$start
minute=0
rounds=0 faults=0 rec_dropped=0 rec_gaps=0 rec_rows=0 play_ok=0 contacts=0 last_contact=-1
play_ms=0
now_ms() { date +%s%3N; }
# A contact latched since the last call (status.contact.cycle changes): counted and listed.
check_contact() {
  local c
  c=$(jget '"%d %s" % (s["contact"]["cycle"], json.dumps(s["contact"])) if s["contact"] else "-1"')
  [[ ${c%% *} == -1 || ${c%% *} == "$last_contact" ]] && return 0
  last_contact=${c%% *}
  contacts=$((contacts + 1))
  echo "round $rounds: contact ${c#* }" | tee -a "$tmp/contacts.log"
}
offs=("0.20,0.10,-0.05" "-0.20,-0.10,0.05" "0.10,-0.15,0.05" "-0.10,0.15,-0.05")
sample() {
  local now r1 r2
  now=$(date +%s)
  ((now >= next_sample)) || return 0
  r1=$(rss "$ffd") r2=$(rss "$sim")
  echo "$minute $r1 $r2" >>"$tmp/rss.log"
  printf "%6d  %17s  %12s  %8s  %6s  %5s  %s\n" "$minute" "$r1" "$r2" "$(jget 's["rt"]["overruns"]')" \
    "$(jget 's["rt"]["missed_deadlines"]')" "$(cut -d' ' -f1 /proc/loadavg)" "$(mode)"
  minute=$((minute + 1))
  next_sample=$((start + minute * 60))
}
sample
while (($(date +%s) < end)); do
  rounds=$((rounds + 1))
  ffctl record start >/dev/null || true
  if [[ -z ${FF_SOAK_PLAYBACK:-} || $rounds == 1 ]]; then
    # The binary itself, not the ffctl function: SIGINT must reach ffctl (it releases the
    # enabling device and returns to hold), not a subshell.
    "$B/tools/ffctl/ffctl" --socket "$tmp/pendant.sock" teach >/dev/null 2>>"$tmp/teach.err" &
    teach=$!
    # Teach starts after the gravity probe (up to 2 s of the arm weighing itself): the hand
    # must not pull before, or the check refuses teach (daemon/gravity_check.hpp).
    for _ in $(seq 100); do [[ $(mode) == teach ]] && break; sleep 0.1; done
    ffctl waypoint add >/dev/null || true
    for k in 0 1; do
      hand hand --offset "${offs[$(((rounds * 2 + k) % 4))]}" --stiffness 400 --damping 80 --max-force 150 || true
      sleep 4
      ffctl waypoint add >/dev/null || true
      hand release || true
      sleep 1
      sample
    done
    kill -INT "$teach" 2>/dev/null || true
    wait "$teach" 2>/dev/null || true
    check_contact
  fi
  t0=$(now_ms)
  if [[ $(mode) == hold ]] && ffctl play --speed 0.5 >/dev/null 2>>"$tmp/play.err"; then
    for _ in $(seq 120); do [[ $(mode) == playback ]] || break; sleep 0.5; done
    play_ms=$((play_ms + $(now_ms) - t0))
    [[ $(mode) == hold ]] && play_ok=$((play_ok + 1))
  fi
  check_contact
  sample
  [[ -n ${FF_SOAK_PLAYBACK:-} ]] || ffctl waypoint clear >/dev/null || true
  read -r d g < <(jget 's["recorder"]["dropped"], s["recorder"]["gaps"]' | tr -d ',()')
  rec_dropped=$((rec_dropped + d)) rec_gaps=$((rec_gaps + g))
  log=$(ffctl record stop | sed -n 's/^recorded //p')
  if [[ -f $log ]]; then
    nice -n 19 python3 "$tmp/hist.py" "$log" "$tmp/hist.json"
    rm -f "$log"
  fi
  m=$(mode)
  if [[ $m != hold ]]; then
    faults=$((faults + 1))
    echo "round $rounds ended in $m: $(jget '",".join(s["fault_latched"])')" | tee -a "$tmp/faults.log"
    ffctl events 20 >>"$tmp/faults.log" 2>&1 || true
    ffctl reset >/dev/null 2>&1 || true
    sleep 0.5
    ffctl mode hold >/dev/null 2>&1 || true
    sleep 1
  fi
  sample
done
minute_end=$(( ($(date +%s) - start) / 60 ))
r1=$(rss "$ffd") r2=$(rss "$sim")
echo "$minute_end $r1 $r2" >>"$tmp/rss.log"
sleep 1.5  # one more STATUS= line
echo "== soak done: $(( ($(date +%s) - start) )) s, $rounds rounds (teach + playback), playbacks back in hold $play_ok, rounds ended not in hold $faults"
jget '"figure overruns: %d\nfigure missed_deadlines: %d\nfigure telemetry_dropped: %d\nfigure events_dropped: %d" % (s["rt"]["overruns"], s["rt"]["missed_deadlines"], s["rt"]["telemetry_dropped"], s["rt"]["events_dropped"])'
cycles=$(jget 's["cycle"]')
echo "figure cycles: $cycles"
tail -1 "$tmp/notify.log" | sed 's/^[0-9]* /daemon STATUS: /'
tail -1 "$tmp/notify.log" | sed -n 's/.*wake-up p99.9 \([0-9]*\) us.*/figure wakeup_p999_us: \1 (daemon histogram, every cycle since start)/p'
echo "figure recorder_dropped: $rec_dropped"
echo "figure playback_s: $((play_ms / 1000))"
echo "figure contacts: $contacts"
echo "figure recorder_gaps: $rec_gaps"
python3 - "$tmp/hist.json" "$tmp/rss.log" <<'PY'
import json, sys
h = json.load(open(sys.argv[1])); b = h["bins_us"]; n = sum(b)
print("figure recorded_rows: %d (seq gaps in the logs: %d)" % (h["rows"], h["seq_gaps"]))
if n:
    def q(x):  # upper edge of the 1 us bin holding quantile x
        rank, seen = int(x * (n - 1)) + 1, 0
        for i, c in enumerate(b):
            seen += c
            if seen >= rank: return i + 1
    top = max(i for i, c in enumerate(b) if c) + 1
    print("wake-up latency above the fastest wake-up (us, 1 us bins), from the logs: p50 %d  p99 %d  p99.9 %d  p99.99 %d  max(<1 period) %d" % (q(.5), q(.99), q(.999), q(.9999), top))
    edges = [0, 10, 20, 50, 100, 200, 500, 1000]
    print("histogram (us)   count      share")
    for a, bb in zip(edges, edges[1:]):
        c = sum(b_ for b_ in b[a:bb])
        print("  [%4d, %4d)  %9d  %8.4f %%" % (a, bb, c, 100.0 * c / n))
rows = [l.split() for l in open(sys.argv[2])]
f = [int(r[1]) for r in rows]; s = [int(r[2]) for r in rows]
print("figure forcefreed_rss_kB: first %d last %d max %d (growth %+d kB over %s min)" % (f[0], f[-1], max(f), f[-1] - f[0], rows[-1][0]))
print("figure ffsim_rss_kB: first %d last %d max %d (growth %+d kB)" % (s[0], s[-1], max(s), s[-1] - s[0]))
PY
echo "load average at the end: $(cut -d' ' -f1-3 /proc/loadavg)"
[[ -f $tmp/faults.log ]] && { echo "== rounds not ending in hold:"; grep '^round' "$tmp/faults.log"; }
[[ -s $tmp/teach.err ]] && { echo "== ffctl teach stderr (first lines):"; head -5 "$tmp/teach.err"; }
[[ -s $tmp/play.err ]] && { echo "== ffctl play stderr (first lines):"; head -5 "$tmp/play.err"; }
exit 0
