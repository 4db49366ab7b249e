#!/usr/bin/env bash
# Measurement (not a CTest test; issue 10 item 5): ffsim + forcefreed + `ffctl teach` for
# SECONDS under `stress-ng --cpu 2`, counting keepalive_lost events seen by a subscriber on
# status.sock (every cycle event is pushed to subscribers, so none is missed the way a
# 256-event history could miss one among overruns).
#   tests/hil/keepalive_under_load.sh BUILD_DIR [SECONDS=600] [STRESS_WORKERS=2]
# Needs root for SCHED_FIFO (or RLIMIT_RTPRIO): ffsim runs at FIFO 75 (it stands for drive
# hardware, which does not share the controller's CPU), forcefreed's cycle at 80 and its
# pendant thread at 70 (defaults), ffctl teach asks for FIFO 60 itself.
# PENDANT_PRIORITY=0 runs the pendant thread SCHED_OTHER (the baseline before issue 10 item 5).
# Prints: keepalive_lost N, teach_ended yes|no, and the daemon's counters.
set -euo pipefail
build=${1:?usage: $0 BUILD_DIR [SECONDS] [STRESS_WORKERS]}
secs=${2:-600}
workers=${3:-2}
src=$(cd "$(dirname "$0")/../.." && pwd)
dir=$(mktemp -d /tmp/ff-keepalive-XXXXXX)
bus=sim:keepalive-$$
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  wait 2>/dev/null || true
  rm -rf "$dir"
}
trap cleanup EXIT
chrt -f 75 "$build/drivers/ffsim/ffsim" --plant "$src/config/plants/demo.yaml" --bus "$bus" --ctl "$dir/ffsim.sock" >"$dir/ffsim.log" 2>&1 &
pids+=($!)
sleep 1
"$build/daemon/forcefreed" --config "$src/config/robots/industrial-6kg-1400mm.yaml" --bus "$bus" --socket "$dir/pendant.sock" \
  --log-dir "$dir/logs" --max-missed 200 --overrun-budget 1000 ${PENDANT_PRIORITY:+--pendant-priority $PENDANT_PRIORITY} \
  >"$dir/forcefreed.log" 2>&1 &
pids+=($!)
for _ in $(seq 100); do grep -q "forcefreed: ready" "$dir/forcefreed.log" && break; sleep 0.1; done
grep "forcefreed: ready" "$dir/forcefreed.log"
ffctl() { "$build/tools/ffctl/ffctl" --socket "$dir/pendant.sock" "$@"; }
# The event counter: a subscriber on status.sock.
python3 - "$dir/status.sock" "$dir/events.jsonl" <<'PY' &
import json, socket, sys
s = socket.socket(socket.AF_UNIX); s.connect(sys.argv[1])
s.sendall(b'{"id":1,"cmd":"subscribe","rate_hz":1}\n')
out = open(sys.argv[2], "w"); buf = b""
while True:
    d = s.recv(65536)
    if not d: break
    buf += d
    while b"\n" in buf:
        line, buf = buf.split(b"\n", 1)
        j = json.loads(line)
        if j.get("event") == "cycle_event" and j.get("kind") != "overrun":
            out.write(line.decode() + "\n"); out.flush()
PY
pids+=($!)
ffctl mode hold
sleep 1
stress-ng --cpu "$workers" --timeout "$((secs + 5))s" >/dev/null 2>&1 &
pids+=($!)
ffctl teach >/dev/null 2>"$dir/teach.err" &
teach=$!
pids+=($teach)
sleep "$secs"
ended=no
kill -0 "$teach" 2>/dev/null || ended=yes
mode=$(ffctl --json status | python3 -c 'import json,sys; print(json.load(sys.stdin)["mode"])')
echo "after ${secs} s of teach under stress-ng --cpu $workers (load $(cut -d' ' -f1-3 /proc/loadavg)):"
echo "keepalive_lost $(grep -c '"kind":"keepalive_lost"' "$dir/events.jsonl" || true)"
echo "teach_ended $ended (mode now $mode)"
ffctl --json status | python3 -c 'import json,sys; s=json.load(sys.stdin); print("overruns", s["rt"]["overruns"], "missed_deadlines", s["rt"]["missed_deadlines"], "faults", s["fault_latched"])'
grep -v '"kind":"drive_event"' "$dir/events.jsonl" | head -5 || true
cat "$dir/teach.err"
grep "pendant thread" "$dir/forcefreed.log" | head -2
