#!/usr/bin/env bash
# Fault campaign (issue 12, reliability): each fault injected into ffsim + forcefreed + ffctl
# (processes, a sim: bus with a unique name per fault), and per fault one table row: the safe
# state reached, the reaction time (measured) and what the operator sees.
#   sudo tests/hil/fault_campaign.sh [BUILD_DIR (build)]
# Not a CTest test (the HIL tests assert the behaviour: tests/hil/daemon_hil_test.cpp); this
# prints figures. Root: ffsim at SCHED_FIFO 70 and forcefreed's cycle at 80 (else --no-rt),
# and a 1 MiB tmpfs for the full-disk row (skipped without root). FF_CAMPAIGN_NO_RT=1 runs
# without SCHED_FIFO (next to another real-time measurement); FF_CAMPAIGN_MAX_MISSED=N sets
# --max-missed (default 3, forcefreed's own default).
#
# Reaction time: from CLOCK_MONOTONIC taken just before the injection (a request written to
# ffsim's ctl socket, a kill(2)) to the t_ns of the daemon's fault/mode event (its cycle's
# wake-up, CLOCK_MONOTONIC), received live on status.sock (subscribe). At 1 kHz, ms = cycles.
# forcefreed runs with its production budgets for lost data (--max-missed 3, the default) and
# a relaxed overrun budget (--overrun-budget 1000) so that a stall of the shared machine is
# not mistaken for the injected fault. ffsim's drive watchdog: the demo plant's 150 ms.
# Bus-off / interface down on SocketCAN: see the VM tests (tests/vm).
set -euo pipefail
cd "$(dirname "$0")/../.."
B=${1:-build}
for x in "$B/daemon/forcefreed" "$B/drivers/ffsim/ffsim" "$B/tools/ffctl/ffctl"; do
  [[ -x $x ]] || { echo "fault_campaign: $x missing (build forcefreed ffsim ffctl)" >&2; exit 2; }
done
exec python3 - "$B" <<'PY'
import json, os, re, shutil, signal, socket, subprocess, sys, tempfile, threading, time

B = sys.argv[1]
SRC = os.getcwd()
FORCEFREED, FFSIM, FFCTL = (os.path.join(B, p) for p in ("daemon/forcefreed", "drivers/ffsim/ffsim", "tools/ffctl/ffctl"))
ROBOT = os.path.join(SRC, "config/robots/industrial-6kg-1400mm.yaml")
PLANT = os.path.join(SRC, "config/plants/demo.yaml")
ROOT = os.geteuid() == 0
MAX_MISSED = os.environ.get("FF_CAMPAIGN_MAX_MISSED", "3")
RT = ROOT and not os.environ.get("FF_CAMPAIGN_NO_RT")  # FF_CAMPAIGN_NO_RT=1: next to another RT run
mono = lambda: time.clock_gettime_ns(time.CLOCK_MONOTONIC)
serial = [0]


def wait_line(path, text, timeout=10.0):
    end = time.time() + timeout
    while time.time() < end:
        try:
            if text in open(path).read(): return True
        except FileNotFoundError:
            pass
        time.sleep(0.02)
    return False


class Rig:
    def __init__(self, robot=ROBOT, sim_first=True, daemon_args=(), before_daemon=None, start_daemon=True, sim_args=()):
        serial[0] += 1
        self.sim_args = list(sim_args)
        self.dir = tempfile.mkdtemp(prefix="ff-faults-")
        self.bus = "sim:faults-%d-%d" % (os.getpid(), serial[0])
        self.robot, self.daemon_args = robot, list(daemon_args)
        self.sim = self.daemon = self.sub = None
        self.events, self.teach = [], None
        if sim_first: self.start_sim()
        if before_daemon: before_daemon(self)
        if start_daemon: self.start_daemon()

    def start_sim(self):
        cmd = ([] if not RT else ["chrt", "-f", "70"]) + [FFSIM, "--plant", PLANT, "--bus", self.bus, "--ctl", self.dir + "/ffsim.sock"] + self.sim_args
        self.sim_out = self.dir + "/ffsim.out"
        self.sim = subprocess.Popen(cmd, stdout=open(self.sim_out, "a"), stderr=subprocess.STDOUT)
        if not wait_line(self.sim_out, "ffsim: ready"): raise RuntimeError("ffsim did not start")

    def start_daemon(self, wait=True):
        cmd = [FORCEFREED, "--config", self.robot, "--bus", self.bus, "--socket", self.dir + "/pendant.sock",
               "--log-dir", self.dir + "/logs", "--overrun-budget", "1000", "--max-missed", MAX_MISSED] + ([] if RT else ["--no-rt"]) + self.daemon_args
        self.ff_out = self.dir + "/ff.out"
        open(self.ff_out, "w").close()
        self.daemon_t0 = mono()
        self.daemon = subprocess.Popen(cmd, stdout=open(self.ff_out, "a"), stderr=subprocess.STDOUT)
        if wait:
            if not wait_line(self.ff_out, "forcefreed: ready"): raise RuntimeError("forcefreed did not start: " + open(self.ff_out).read())
            self.subscribe()

    def subscribe(self):
        s = socket.socket(socket.AF_UNIX)
        s.connect(self.dir + "/status.sock")
        s.sendall(b'{"id":1,"cmd":"subscribe","rate_hz":1}\n')
        self.sub = s

        def reader():
            buf = b""
            while True:
                try:
                    d = s.recv(65536)
                except OSError:
                    return
                if not d: return
                buf += d
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    try:
                        j = json.loads(line)
                    except ValueError:
                        continue
                    if j.get("event") == "cycle_event" and j.get("kind") != "overrun": self.events.append(j)
        threading.Thread(target=reader, daemon=True).start()

    def ffctl(self, *args, timeout=10):
        r = subprocess.run([FFCTL, "--socket", self.dir + "/pendant.sock"] + list(args), capture_output=True, text=True, timeout=timeout)
        return r.returncode, r.stdout, r.stderr

    def status(self):
        rc, out, _ = self.ffctl("--json", "status")
        try:
            return json.loads(out)
        except ValueError:
            return {}

    def mode(self): return self.status().get("mode", "?")

    def wait_mode(self, m, timeout=5.0):
        end = time.time() + timeout
        while time.time() < end:
            if self.mode() == m: return True
            time.sleep(0.02)
        return False

    def sim_ctl(self, req):  # one request on ffsim's ctl socket; returns (t_before_ns, reply)
        s = socket.socket(socket.AF_UNIX)
        s.connect(self.dir + "/ffsim.sock")
        line = (json.dumps(req) + "\n").encode()
        t = mono()
        s.sendall(line)
        buf = b""
        while b"\n" not in buf:
            d = s.recv(65536)
            if not d: break
            buf += d
        s.close()
        return t, json.loads(buf.split(b"\n")[0] or b"{}")

    def start_teach(self):
        for _ in range(5):  # a stall of the shared machine at start-up may have faulted (data_lost)
            if self.mode() == "fault":
                self.ffctl("reset"); self.wait_mode("disabled")
            rc = self.ffctl("mode", "hold")
            if rc[0] == 0 and self.wait_mode("hold"): break
            time.sleep(0.3)
        else:
            raise RuntimeError("no hold: %s %s; status %s" % (rc[1], rc[2], json.dumps(self.status())[:400]))
        time.sleep(0.3)
        self.teach_err = self.dir + "/teach.err"
        self.teach = subprocess.Popen([FFCTL, "--socket", self.dir + "/pendant.sock", "teach"], stdout=subprocess.DEVNULL,
                                      stderr=open(self.teach_err, "w"))
        if not self.wait_mode("teach", 15.0):  # the gravity probe first (2 s of motion)
            raise RuntimeError("teach did not start: %s; status %s" % (open(self.teach_err).read(), json.dumps(self.status())[:300]))
        time.sleep(0.5)

    def first_event(self, kinds, after_ns, timeout=5.0):
        end = time.time() + timeout
        while time.time() < end:
            for e in list(self.events):
                if e.get("kind") in kinds and e.get("t_ns", 0) >= after_ns: return e
            time.sleep(0.005)
        return None

    def close(self):
        for p in (self.teach, self.daemon, self.sim):
            if p and p.poll() is None:
                p.send_signal(signal.SIGINT)
                try:
                    p.wait(3)
                except subprocess.TimeoutExpired:
                    p.kill(); p.wait()
        if self.sub: self.sub.close()
        shutil.rmtree(self.dir, ignore_errors=True)


rows = []
ONLY = os.environ.get("FF_CAMPAIGN_ONLY", "")  # e.g. "config": only the rows whose function name contains it
want = lambda name: not ONLY or ONLY in name


def row(fault, safe, reaction, sees):
    rows.append((fault, safe, reaction, sees))
    print("| %s | %s | %s | %s |" % (fault, safe, reaction, sees), flush=True)


def ms(a, b): return "%.1f ms" % ((b - a) / 1e6)


def torque_text(st):
    d = st.get("drives", [])
    if d and not any(x.get("enabled") for x in d): return "torque off on all joints"
    on = [x for x in d if x.get("enabled")]
    stale = [x for x in on if not x.get("fresh")]
    t = "enabled: " + ",".join(str(x["joint"]) for x in on)
    if stale: t += " (joints %s: last statusword before they went silent)" % ",".join(str(x["joint"]) for x in stale)
    return t


def causes(st): return ",".join(st.get("fault_latched", [])) or "-"


def one_line(text):
    text = " / ".join(l.strip() for l in text.strip().splitlines() if l.strip())
    return (text[:160] + "...") if len(text) > 160 else text


def fault_event_row(name, inject, kinds=("fault",)):
    r = Rig()
    try:
        r.start_teach()
        t0 = inject(r)
        e = r.first_event(kinds, t0)
        time.sleep(0.6)
        st = r.status()
        r.teach.wait(5) if r.teach.poll() is None else None
        teach_says = one_line(open(r.teach_err).read()) if r.teach_err else ""
        reason = (e or {}).get("reason", "")
        if e and e.get("fault_causes"): reason += " [" + ",".join(e["fault_causes"]) + "]"
        row(name, "%s (%s), %s" % (st.get("mode", "?"), causes(st), torque_text(st)),
            ms(t0, e["t_ns"]) if e else "no event in 5 s",
            "event `%s: %s`; ffctl teach: \"%s\"" % ((e or {}).get("kind", "?"), reason, teach_says))
    finally:
        r.close()


def kill_sim(r):
    t = mono()
    r.sim.kill()
    return t


print("forcefreed --max-missed %s --overrun-budget 1000, %s; load %s" % (MAX_MISSED, "SCHED_FIFO" if RT else "--no-rt", open("/proc/loadavg").read().strip()))
print("| fault | safe state reached | reaction (injection to the daemon's event) | what the operator sees |")
print("|---|---|---|---|")

# 1. ffsim killed mid-teach (every drive gone at once).
if want("events"): fault_event_row("ffsim SIGKILLed mid-teach", kill_sim)
# 2. One drive silent (node 3 stops answering entirely).
if want("events"): fault_event_row("drive 3 silent mid-teach", lambda r: r.sim_ctl({"cmd": "silent", "node": 3, "on": True})[0])
# 3. An EMCY (0x2310 over current) from drive 3.
if want("events"): fault_event_row("EMCY 0x2310 from drive 3 mid-teach", lambda r: r.sim_ctl({"cmd": "emcy", "node": 3, "code": 0x2310})[0])


# 4. SDO mute at start-up: drive 2 ignores SDOs before forcefreed configures the drives.
def sdo_mute_start():
    r = Rig(start_daemon=False)
    try:
        r.sim_ctl({"cmd": "sdo-mute", "node": 2, "on": True})
        r.start_daemon(wait=False)
        t0 = r.daemon_t0
        first = None
        end = time.time() + 15
        while time.time() < end and r.daemon.poll() is None:
            out = open(r.ff_out).read()
            if first is None and re.search(r"(SDO|sdo|node 2|joint 2)", out): first = mono()
            if "forcefreed: ready" in out: break
            time.sleep(0.02)
        out = open(r.ff_out).read()
        ready = "forcefreed: ready" in out
        lines = [l for l in out.splitlines() if re.search(r"SDO|sdo|node 2|joint 2|drive", l)]
        st = {}
        if ready:
            r.subscribe(); st = r.status()
        elif r.daemon.poll() is None:
            st = r.status()
        state = ("up: %s" % st.get("mode")) if ready else ("exited rc %s" % r.daemon.poll() if r.daemon.poll() is not None else
                                                            "waiting, not ready, torque never enabled")
        # The mute lifted: does the daemon come up (disabled)?
        t1 = mono()
        r.sim_ctl({"cmd": "sdo-mute", "node": 2, "on": False})
        came = wait_line(r.ff_out, "forcefreed: ready", 20) if not ready else True
        after = ""
        if came and not ready:
            r.subscribe(); after = "; unmuted: ready after %s, mode %s" % (ms(t1, mono()), r.mode())
        row("drive 2 SDO-mute at start-up", state + after,
            ("first message %s after start" % ms(t0, first)) if first else "no message naming it in 15 s",
            "forcefreed: \"%s\"" % one_line(lines[0] if lines else out.splitlines()[-1] if out else ""))
    finally:
        r.close()


if want("sdo_mute_start"): sdo_mute_start()


# 5. forcefreed SIGKILLed mid-teach: the drives quick-stop on their own watchdog; a restarted
#    daemon starts disabled.
def daemon_killed():
    r = Rig()
    try:
        r.start_teach()
        t0 = mono()
        r.daemon.kill()
        r.daemon.wait()
        t_stop = None
        states = ""
        end = time.time() + 3
        while time.time() < end:
            _, st = r.sim_ctl({"cmd": "state"})
            ds = st.get("drives", [])
            if ds and all(d["state"] != "operation_enabled" for d in ds):
                t_stop = mono(); states = ",".join(sorted(set(d["state"] for d in ds))); break
            time.sleep(0.002)
        r.teach.wait(5) if r.teach.poll() is None else None
        teach_says = one_line(open(r.teach_err).read())
        r.sub.close(); r.sub = None; r.events = []
        r.start_daemon()
        time.sleep(0.3)
        st = r.status()
        r.ffctl("reset")
        time.sleep(0.3)
        after_reset = r.mode()
        row("forcefreed SIGKILLed mid-teach", "drives left operation_enabled by their own watchdog (now %s); restarted daemon: %s (%s), %s; after `ffctl reset`: %s"
            % (states or "?", st.get("mode", "?"), causes(st), torque_text(st), after_reset),
            ("%s (drive watchdog 150 ms; polled every 2 ms)" % ms(t0, t_stop)) if t_stop else "drives still enabled after 3 s",
            "ffctl teach: \"%s\"; after restart `ffctl status`: mode %s" % (teach_says, st.get("mode", "?")))
    finally:
        r.close()


if want("daemon_killed"): daemon_killed()


# 6. The recorder's disk full (1 MiB tmpfs) while teaching.
def disk_full():
    if not ROOT:
        row("recorder disk full", "not run (needs root for the tmpfs)", "-", "-"); return
    mounted = []

    def mount(r):
        logs = r.dir + "/logs"
        os.makedirs(logs)
        if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m,mode=0755", "tmpfs", logs]).returncode == 0: mounted.append(logs)

    r = Rig(before_daemon=mount, daemon_args=["--recorder-min-free-kb", "256"])
    try:
        if not mounted:
            row("recorder disk full", "not run (mount tmpfs failed)", "-", "-"); return
        r.start_teach()
        t_start = mono()
        assert r.ffctl("record", "start")[0] == 0
        path, last_size, t_grow = None, -1, None
        e = None
        end = time.time() + 30
        while time.time() < end:
            for f in os.listdir(mounted[0]):
                sz = os.path.getsize(os.path.join(mounted[0], f)); path = os.path.join(mounted[0], f)
                if sz != last_size: last_size, t_grow = sz, mono()
            e = next((x for x in r.events if x.get("kind") == "recorder_failed"), None)
            if e: break
            time.sleep(0.005)
        c0 = r.status().get("cycle", 0)
        time.sleep(0.5)
        st = r.status()
        rec = st.get("recorder", {})
        # Every complete line written before the failure is readable.
        lines = open(path).read().split("\n") if path else []
        data = [l for l in lines[:-1] if l and l[0] not in "#t"]
        rc3 = r.ffctl("record", "start")
        row("recorder disk full (1 MiB tmpfs) mid-teach",
            "recording stopped (failed), cycle carries on: mode %s, %d cycles in 0.5 s; %d rows on disk readable (status rows %d)"
            % (st.get("mode"), st.get("cycle", 0) - c0, len(data), rec.get("rows", 0)),
            ("event %s after the file last grew (polled every 5 ms), %s after record start" % (ms(t_grow, e["t_ns"]), ms(t_start, e["t_ns"])))
            if e else "no recorder_failed event in 30 s",
            "event `recorder_failed: %s`; `record start` again: rc %d \"%s\"" % ((e or {}).get("reason", ""), rc3[0], one_line(rc3[2] or rc3[1])))
    finally:
        r.close()
        for m in mounted: subprocess.run(["umount", "-l", m])
        shutil.rmtree(r.dir, ignore_errors=True)  # again: the mount point was busy


if want("disk_full"): disk_full()


# 7. The pendant vanishing mid-teach (ffctl teach SIGKILLed: no release, no more keepalives).
def pendant_vanishes():
    r = Rig()
    try:
        r.start_teach()
        t0 = mono()
        r.teach.kill()
        e = r.first_event(("keepalive_lost", "mode_changed"), t0)
        time.sleep(0.3)
        st = r.status()
        row("pendant (ffctl teach) SIGKILLed mid-teach", "%s, %s (joints held by the drives)" % (st.get("mode"), torque_text(st)),
            ms(t0, e["t_ns"]) if e else "no event in 5 s",
            "event `%s: %s`; status: enabling %s" % ((e or {}).get("kind", "?"), (e or {}).get("reason", ""),
                                                    "free" if not st.get("enabling", {}).get("held") else "held"))
    finally:
        r.close()


if want("pendant_vanishes"): pendant_vanishes()


# 8. A config with a wrong Kt or mass: absurd values are refused by --check; a plausible but
#    wrong one (Kt of J2 x 1.5, link 3 mass x 1.5) passes --check and meets the gravity check:
#    in hold (GC1) and the probe before teach (GC2); if it teaches, the drift in 10 s.
def wrong_config(label, pattern, repl):
    text = open(ROBOT).read()
    new, n = re.subn(pattern, repl, text, count=1)
    assert n == 1, pattern
    d = tempfile.mkdtemp(prefix="ff-faults-cfg-")
    path = os.path.join(d, "robot.yaml")
    open(path, "w").write(new)
    return d, path


def gravity_text(st):
    g = st.get("gravity", {})
    if g.get("joint") is None: return "gravity check %s" % g.get("verdict", "?")
    return "gravity check %s (J%d measured %.1f Nm, model %.1f Nm, band +-%.1f Nm)" % (
        g.get("verdict"), g["joint"], g.get("tau_meas_Nm", 0), g.get("tau_model_Nm", 0), g.get("band_Nm", 0))


# A plausible wrong file: the gravity check's verdict in hold, then teach (refused, or 10 s
# without a hand: the drift).
def plausible_row(name, path, sim_args, pose):
    r = Rig(robot=path, daemon_args=["--max-missed", "200"], sim_args=sim_args)  # about drift, not a stall of the machine
    try:
        r.ffctl("mode", "hold"); r.wait_mode("hold")
        t_hold = mono()
        end = time.time() + 10
        while time.time() < end and r.status().get("gravity", {}).get("verdict", "pending") == "pending": time.sleep(0.02)
        st = r.status()
        verdict_ms = ms(t_hold, mono())
        said = gravity_text(st)
        q0 = [x["q_rad"] for x in st["drives"]]
        # ffctl teach: refused at once by the hold's check (GC1), or after the gravity probe (GC2,
        # 2 s of motion), or teaching.
        t_teach = mono()
        teach_err = r.dir + "/teach.err"
        r.teach = subprocess.Popen([FFCTL, "--socket", r.dir + "/pendant.sock", "teach"], stdout=subprocess.DEVNULL,
                                   stderr=open(teach_err, "w"))
        end = time.time() + 15
        while time.time() < end and r.teach.poll() is None and r.mode() != "teach": time.sleep(0.02)
        if r.teach.poll() is not None:
            err = open(teach_err).read()
            ev = next((x for x in r.events if x.get("kind") == "gravity_check"), None)
            st = r.status()
            by = "the probe (GC2)" if "gravity probe" in err else "the hold check (GC1)"
            row(name, "teach refused by %s (exit %d), %s (%s), %s" % (by, r.teach.returncode, st.get("mode"), causes(st), torque_text(st)),
                "refused %s after the teach request (GC1 verdict %s after hold); %s" % (ms(t_teach, mono()), verdict_ms, gravity_text(st)),
                "ffctl teach: \"%s\"; event `gravity_check` %s" % (one_line(err), "yes" if ev else "no"))
            return
        time.sleep(0.5)
        st = r.status()
        said = gravity_text(st)
        q0 = [x["q_rad"] for x in st["drives"]]
        t0 = mono()
        e, peak, jmax = None, 0.0, 0
        end = time.time() + 10
        while time.time() < end:
            st = r.status()
            q = [x["q_rad"] for x in st.get("drives", [])]
            for j, (a, b) in enumerate(zip(q, q0)):
                if abs(a - b) * 57.29578 > peak: peak, jmax = abs(a - b) * 57.29578, j + 1
            e = next((x for x in r.events if x.get("kind") in ("fault", "mode_changed") and x.get("t_ns", 0) >= t0), None)
            if e: break
            time.sleep(0.05)
        st = r.status()
        drift = ("J%d %.1f deg" % (jmax, peak)) if jmax else "0.0 deg"
        row(name, "%s (%s), %s" % (st.get("mode"), causes(st), torque_text(st)),
            ("%s after teach started, largest drift %s" % (ms(t0, e["t_ns"]), drift)) if e else
            "no fault in 10 s of teach without a hand (%s); largest drift %s" % (pose, drift),
            "%s: teach allowed; %s" % (said, ("event `%s: %s`" % (e.get("kind"), e.get("reason", ""))) if e else
                                       "then no event: the arm %s" % ("drifts" if peak > 0.5 else "stays")))
    finally:
        r.close()


def check(path):
    r = subprocess.run([FORCEFREED, "--check", "--config", path], capture_output=True, text=True)
    return r.returncode, one_line(r.stderr or r.stdout)


for label, pat, absurd, plaus in () if not want("config") else (
        ("Kt of J2", r"(node_id: 2, kt_joint_Nm_per_A: )76", r"\g<1>1e308", r"\g<1>114"),
        ("mass of link 3", r"(mass_kg: )20\.0", r"\g<1>1e300", r"\g<1>30.0")):
    d, p = wrong_config(label, pat, absurd)
    rc, msg = check(p)
    t0 = time.time(); rc_, _ = check(p); dt = (time.time() - t0) * 1e3
    row("%s absurd (%s)" % (label, absurd.split(">")[1]), "refused at start: exit %d, never runs" % rc, "%.0f ms (--check, whole run)" % dt,
        "\"%s\"" % msg)
    shutil.rmtree(d)
    d, p = wrong_config(label, pat, plaus)
    plausible_row("%s x 1.5 (%s, passes --check: exit %d)" % (label, plaus.split(">")[1], check(p)[0]), p, (), "start pose all 0")
    shutil.rmtree(d)
if want("config"):  # the gravity check's reach: a larger Kt error, and a pose with more gravity on J2
    for factor, kt in (("1.5", "114"), ("3", "228")):
        d, p = wrong_config("Kt of J2", r"(node_id: 2, kt_joint_Nm_per_A: )76", r"\g<1>" + kt)
        plausible_row("Kt of J2 x %s (%s), J2 at 60 deg" % (factor, kt), p, ("--initial-deg", "0,60,0,0,0,0"), "start pose J2 60 deg")
        shutil.rmtree(d)

print("| bus-off / interface down (SocketCAN) | see the VM tests (tests/vm) | - | - |")
PY
