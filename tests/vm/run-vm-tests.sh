#!/usr/bin/env bash
# Run gtest binaries inside a QEMU (TCG) guest whose Debian kernel has CAN, with vcan0/vcan1 up,
# so the SocketCAN half of the bus suite really runs (/work/shared/notes/vcan-vm.md).
# Usage: run-vm-tests.sh BINARY [BINARY...]
#   $FF_VM_GTEST_ARGS: gtest arguments for every binary; $FF_VM_ENV: "A=1 B=2" exported in the guest.
#   $FF_VM_FILES: "SRC=DST ..." extra files or directories copied into the guest (not run; dynamic
#   binaries get their libraries), e.g. the ffsim binary and the config/ it reads.
#   $FF_VM_PRE: shell commands run in the guest before the tests (after vcan0..2 are up).
#   $FF_VM_NO_SKIP=1: any skipped gtest counts as a failure (a guest that cannot run them).
#   $FF_VM_TIMEOUT: seconds before the guest is killed (default 240).
# Exit: 0 all guest tests passed with no socketcan test skipped, 1 failure, 77 skipped (no
# qemu / busybox-static / prepared kernel: run scripts/vm-prepare).
set -euo pipefail
DIR="${FF_VM_DIR:-$HOME/.cache/forcefree-vm}"
skip() { echo "SKIP: $*"; exit 77; }
command -v qemu-system-x86_64 >/dev/null || skip "qemu-system-x86_64 not installed; run scripts/vm-prepare"
[ -x /bin/busybox ] && ! ldd /bin/busybox >/dev/null 2>&1 || skip "static /bin/busybox (busybox-static) not installed; run scripts/vm-prepare"
command -v cpio >/dev/null || skip "cpio not installed; run scripts/vm-prepare"
[ -s "$DIR/vmlinux" ] && [ -s "$DIR/kver" ] || skip "no prepared kernel in $DIR; run scripts/vm-prepare"
[ $# -ge 1 ] || { echo "usage: $0 BINARY..." >&2; exit 1; }

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
root="$work/root"
mkdir -p "$root"/{bin,sbin,proc,sys,dev,tmp,tests,lib,lib64,usr/lib}
cp /bin/busybox "$root/bin/busybox"
# The applets' links are made by the guest's init (busybox --install): ~270 ln forks here took
# 2 s of every boot on a loaded host.
ln -sf ../bin/busybox "$root/sbin/modprobe"
cp -a "$DIR/modules/lib/modules" "$root/lib/"
copy_libs() {
  # Dynamic binaries: copy their libraries (and the loader) at the same paths.
  # Scripts and static binaries have none (ldd fails: not an error here).
  { ldd "$1" 2>/dev/null || true; } | awk '$3 ~ /^\// {print $3} $1 ~ /^\// {print $1}' | while read -r lib; do
    mkdir -p "$root$(dirname "$lib")"
    cp -L "$lib" "$root$lib"
  done
}
for bin in "$@"; do
  cp "$bin" "$root/tests/"
  copy_libs "$bin"
done
for pair in ${FF_VM_FILES:-}; do
  src=${pair%%=*} dst=${pair#*=}
  mkdir -p "$root$(dirname "$dst")"
  cp -a "$src" "$root$dst"
  [ -f "$src" ] && [ -x "$src" ] && copy_libs "$src"
done
cat > "$root/init" <<INIT
#!/bin/busybox sh
/bin/busybox --install -s /bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
mkdir -p /dev/shm && mount -t tmpfs tmpfs /dev/shm
mount -t tmpfs tmpfs /tmp
for m in can can-raw can-dev vcan; do modprobe \$m || echo "modprobe \$m failed"; done
for i in vcan0 vcan1 vcan2; do ip link add dev \$i type vcan && ip link set \$i up; done
${FF_VM_ENV:+export $FF_VM_ENV}
${FF_VM_PRE:-}
rc=0
for t in /tests/*; do
  echo "=== \$t"
  # Streamed to the console as it runs (a timeout still shows how far it got).
  { \$t --gtest_color=no ${FF_VM_GTEST_ARGS:-} 2>&1; echo \$? > /tmp/rc; } | tee /tmp/out
  [ "\$(cat /tmp/rc)" = 0 ] || rc=1
  if grep -q "\[  SKIPPED \] BusSuite/socketcan" /tmp/out; then echo "socketcan tests skipped inside the VM"; rc=1; fi
  if [ "${FF_VM_NO_SKIP:-0}" = 1 ] && grep -q "\[  SKIPPED \]" /tmp/out; then echo "tests skipped inside the VM"; rc=1; fi
done
echo "=== guest result \$rc"
printf "\\\\00\$rc" | dd of=/dev/port bs=1 seek=244 count=1 2>/dev/null
poweroff -f
INIT
chmod +x "$root/init"
# Uncompressed: a few MB, and neither gzip here nor the TCG guest's decompression costs time.
(cd "$root" && find . | cpio -o -H newc -R 0:0 --quiet) > "$work/initrd.cpio"

set +e
timeout "${FF_VM_TIMEOUT:-240}" qemu-system-x86_64 -accel tcg -cpu max -m 512 -smp 2 -nodefaults -no-user-config \
  -display none -no-reboot -serial stdio -device isa-debug-exit,iobase=0xf4,iosize=0x04 \
  -kernel "$DIR/vmlinux" -initrd "$work/initrd.cpio" -append "console=ttyS0 quiet panic=-1" </dev/null
qrc=$?
set -e
# isa-debug-exit: QEMU exits with (guest byte << 1) | 1; 0 = the guest never reported.
case $qrc in
  1) echo "vm: guest tests passed"; exit 0 ;;
  3) echo "vm: guest tests FAILED"; exit 1 ;;
  124) echo "vm: timed out"; exit 1 ;;
  *) echo "vm: qemu exited $qrc (guest did not report)"; exit 1 ;;
esac
