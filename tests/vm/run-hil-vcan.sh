#!/usr/bin/env bash
# The daemon's HIL scenarios on real SocketCAN (vcan0, and vcan0..2) with candump checking the
# bus (tests/vm/hil_vcan_test.cpp, tests/vm/README.md). One switch decides where:
#   --where host  on this machine: its kernel has CAN (modprobe vcan works) and we are root
#                 (to create vcan0..2 and take them down); a real cabinet PC, for instance
#   --where vm    in a QEMU (TCG) guest with Debian's kernel (run-vm-tests.sh), one boot for all
#   --where auto  (default) host if the kernel can have vcan, else vm
# Usage: run-hil-vcan.sh [--where auto|host|vm] [--build DIR] [--test BIN] [--forcefreed BIN]
#                        [--ffsim BIN] [--ffctl BIN] [-- GTEST_ARGS...]
#   --build DIR: the binaries from a build tree (DIR/tests/vm/test_hil_vcan, DIR/daemon/forcefreed, ...)
# Exit: 0 passed, 1 failed, 77 skipped (neither a CAN kernel here nor QEMU and the prepared
# kernel: run scripts/vm-prepare).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
src=$(cd "$here/../.." && pwd)
where=auto build="$src/build" test= forcefreed= ffsim= ffctl=
gtest_args=()
while [ $# -gt 0 ]; do
  case $1 in
    --where) where=$2; shift 2 ;;
    --build) build=$2; shift 2 ;;
    --test) test=$2; shift 2 ;;
    --forcefreed) forcefreed=$2; shift 2 ;;
    --ffsim) ffsim=$2; shift 2 ;;
    --ffctl) ffctl=$2; shift 2 ;;
    --) shift; gtest_args=("$@"); break ;;
    *) echo "usage: $0 [--where auto|host|vm] [--build DIR] [--test BIN] [--forcefreed BIN] [--ffsim BIN] [--ffctl BIN] [-- GTEST_ARGS]" >&2; exit 1 ;;
  esac
done
test=${test:-$build/tests/vm/test_hil_vcan}
forcefreed=${forcefreed:-$build/daemon/forcefreed}
ffsim=${ffsim:-$build/drivers/ffsim/ffsim}
ffctl=${ffctl:-$build/tools/ffctl/ffctl}
for b in "$test" "$forcefreed" "$ffsim" "$ffctl"; do
  [ -x "$b" ] || { echo "run-hil-vcan: $b not built" >&2; exit 1; }
done
# The guest is slow (TCG; on a loaded 2-core host its vCPUs stall for up to ~2 s): 40 ms
# period, 3 s drive watchdog, 75 cycles (3 s) of data-lost budget (hil_vcan_test.cpp). A
# cabinet may pass smaller values in the environment.
period_us=${FF_HIL_PERIOD_US:-40000} watchdog_ms=${FF_HIL_WATCHDOG_MS:-3000} max_missed=${FF_HIL_MAX_MISSED:-75}
# ffsim's plant time per SYNC: in the guest a quarter of the period (slow motion: a TCG vCPU
# cannot step the plant's 250 us substeps in real time); on a host the period itself.
plant_host=${FF_HIL_PLANT_PERIOD_US:-$period_us} plant_vm=${FF_HIL_PLANT_PERIOD_US:-$((period_us / 4))}
# forcefreed --keepalive-ms: 200 (the default) on a host; 1000 in the guest, whose vCPUs stall
# for longer than 200 ms on a loaded host (teach then ended on its own).
keepalive_host=${FF_HIL_KEEPALIVE_MS:-200} keepalive_vm=${FF_HIL_KEEPALIVE_MS:-1000}

# vcan0..2 up on this host, or false with why_no_vcan: the one-line reason (not root, no
# vcan module in this kernel, ...). It creates the interfaces it can.
why_no_vcan=
host_has_vcan() {
  local err
  if [ "$(id -u)" -ne 0 ]; then
    why_no_vcan="not root (creating vcan0..2 and taking vcan0 down need root)"
    return 1
  fi
  if ! ip link show vcan0 >/dev/null 2>&1 && ! err=$(modprobe vcan 2>&1); then
    why_no_vcan="modprobe vcan failed ($(echo "${err:-no message}" | tr '\n' ' ' | sed 's/ *$//')): this kernel has no CAN"
    return 1
  fi
  for i in vcan0 vcan1 vcan2; do
    if ! ip link show "$i" >/dev/null 2>&1 && ! err=$(ip link add dev "$i" type vcan 2>&1); then
      why_no_vcan="ip link add dev $i type vcan failed ($(echo "$err" | tr '\n' ' ' | sed 's/ *$//'))"
      return 1
    fi
    if ! err=$(ip link set "$i" up 2>&1); then
      why_no_vcan="ip link set $i up failed ($(echo "$err" | tr '\n' ' ' | sed 's/ *$//'))"
      return 1
    fi
  done
}

case $where in
  auto)
    if host_has_vcan; then where=host; else
      echo "run-hil-vcan: no vcan on this host ($why_no_vcan): running in the VM"
      where=vm
    fi ;;
  host)
    host_has_vcan || { echo "run-hil-vcan: --where host impossible: $why_no_vcan"; exit 1; } ;;
  vm) ;;
  *) echo "run-hil-vcan: --where auto|host|vm, not '$where'" >&2; exit 1 ;;
esac
echo "run-hil-vcan: running on the $where (period ${period_us} us, watchdog ${watchdog_ms} ms, max missed ${max_missed})"
start=$(date +%s)
case $where in
  host)
    command -v candump >/dev/null || { echo "run-hil-vcan: candump not installed (can-utils)"; exit 1; }
    set +e
    FF_HIL_FORCEFREED=$forcefreed FF_HIL_FFSIM=$ffsim FF_HIL_FFCTL=$ffctl FF_HIL_CANDUMP=$(command -v candump) \
      FF_HIL_SOURCE_DIR=$src FF_HIL_PERIOD_US=$period_us FF_HIL_WATCHDOG_MS=$watchdog_ms FF_HIL_MAX_MISSED=$max_missed \
      FF_HIL_PLANT_PERIOD_US=$plant_host FF_HIL_KEEPALIVE_MS=$keepalive_host "$test" "${gtest_args[@]}" | tee /tmp/run-hil-vcan-$$.out
    rc=${PIPESTATUS[0]}
    set -e
    if [ "$rc" -eq 0 ] && grep -q "\[  SKIPPED \]" /tmp/run-hil-vcan-$$.out; then echo "run-hil-vcan: scenarios skipped"; rc=1; fi
    rm -f /tmp/run-hil-vcan-$$.out
    ;;
  vm)
    command -v candump >/dev/null || { echo "SKIP: candump (can-utils) not installed; run scripts/vm-prepare"; exit 77; }
    command -v chrt >/dev/null || { echo "run-hil-vcan: chrt (util-linux) not found" >&2; exit 1; }
    # One boot for all 14 (every scenario on vcan0 alone and on vcan0..2); arguments after
    # -- narrow it, e.g. -- --gtest_filter='*one_bus'.
    set +e
    # Large socket buffers in the guest: a TCG vCPU can stall for a few hundred ms on a busy
    # host, and no socket (ffsim's, the daemon's, candump's) may drop frames meanwhile.
    FF_VM_FILES="$forcefreed=/opt/ff/bin/forcefreed $ffsim=/opt/ff/bin/ffsim $ffctl=/opt/ff/bin/ffctl \
$(command -v candump)=/usr/bin/candump $(command -v chrt)=/usr/bin/chrt $src/config=/opt/ff/src/config" \
    FF_VM_ENV="FF_HIL_FORCEFREED=/opt/ff/bin/forcefreed FF_HIL_FFSIM=/opt/ff/bin/ffsim FF_HIL_FFCTL=/opt/ff/bin/ffctl \
FF_HIL_CANDUMP=/usr/bin/candump FF_HIL_SOURCE_DIR=/opt/ff/src FF_HIL_PERIOD_US=$period_us FF_HIL_WATCHDOG_MS=$watchdog_ms \
FF_HIL_MAX_MISSED=$max_missed FF_HIL_PLANT_PERIOD_US=$plant_vm FF_HIL_KEEPALIVE_MS=$keepalive_vm" \
    FF_VM_PRE="echo 8388608 > /proc/sys/net/core/rmem_max; echo 4194304 > /proc/sys/net/core/rmem_default" \
    FF_VM_GTEST_ARGS="${gtest_args[*]}" FF_VM_NO_SKIP=1 FF_VM_TIMEOUT=${FF_VM_TIMEOUT:-560} \
      "$here/run-vm-tests.sh" "$test"
    rc=$?
    set -e
    ;;
esac
echo "run-hil-vcan: $where suite took $(( $(date +%s) - start )) s, exit $rc"
exit "$rc"
