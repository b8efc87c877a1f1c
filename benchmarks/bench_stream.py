"""Benchmark of the live stream on the emulated bus (not a test; prints figures and ratios).

For each rate (default 100 and 250 Hz) it streams a dance of ``--seconds`` (default 180 s,
the issue's 3-minute dance) through the whole live path (``run_live``: clamp, one sync
write per tick, pipelined position reads, health polls, run log) to the emulated bus at
1 Mbps in real time (wire timing modelled: 10 bits per byte, replies readable when their
last byte has arrived), and, in the same run, a bare loop of the SDK's GroupSyncWrite on
the same emulator at the same rate, and a bare SDK loop that also reads what ours reads
(GroupSyncWrite + GroupSyncRead of the same positions per tick, pipelined as ours: request
after the write, the SDK's rxPacket at the next tick; the servos' Return Delay set as ours
sets it). ``--rounds R`` splits the dance into R rounds and runs the three loops in turn in
each, so a drifting machine load hits them alike; ratios are then the median of the rounds'. The emulator runs by default in the loop's own thread
(an in-process serial port: its CPU is metered and shown subtracted; its replies arrive
exactly on wire time). ``--emulator pty`` runs it as ``robodance emulate`` in its own
process on a pseudo-terminal instead, so both loops go through pyserial and the tty driver
as on a real port and each loop's CPU is its own; but pty data is moved by a kernel worker
at normal priority, so every loop runs at normal priority there (as run_live does on a
pseudo-terminal), and on a loaded machine replies can still come several ms late and the
dance then stops as for a silent servo (by design; at 250 Hz the reads fill the period). It reports:

* achieved rate, tick-period jitter |period - nominal| (p50, p99, max), missed deadlines;
* bus time per tick (wall time inside bus calls) and CPU time per tick, for all loops,
  with and without the emulator's own CPU (it runs in the same thread), and the
  overhead ratios (ours / bare write loop, ours / SDK loop with reads);
* the offset between the song (audio) clock and the motion clock the poses are sampled
  at (|song - motion| p50/p99/max once the song plays), and the time from reading the
  song position to the end of the goal write.

Targets (issue #3): no missed deadline at 100 Hz, p99 jitter <= 1 ms, CPU per tick <= 1.2x
the bare loop. Both loops wait the same way (clock.MonotonicClock.sleep_until) under the same scheduling
(SCHED_FIFO where permitted, as run_live asks for; ``--no-realtime``: neither).
Run: ``python benchmarks/bench_stream.py [--seconds 180] [--rounds 3] [--robot op3] [--no-realtime]
[--emulator in-process|pty]``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from robodance.hardware.audio_out import ClockPlayer  # noqa: E402
from robodance.hardware.clock import MonotonicClock, realtime_priority  # noqa: E402
from robodance.hardware.emulator import EmulatedBus, EmulatedSerial  # noqa: E402
from robodance.hardware.joint_map import JointMap  # noqa: E402
from robodance.hardware.live import open_profile_bus, read_group_size, run_live  # noqa: E402
from robodance.robot.profile import load_profile  # noqa: E402
from robodance.types import JointTrajectory  # noqa: E402


class MeteredSerial(EmulatedSerial):
    """EmulatedSerial that accounts the emulator's own CPU time (to subtract it)."""

    def __init__(self, bus):
        super().__init__(bus)
        self.emu_cpu_s = 0.0

    def write(self, data):
        c = time.thread_time()
        try:
            return super().write(data)
        finally:
            self.emu_cpu_s += time.thread_time() - c

    def read(self, size=1):
        c = time.thread_time()
        try:
            return super().read(size)
        finally:
            self.emu_cpu_s += time.thread_time() - c


class SongClock(ClockPlayer):
    """The silent song clock, recording (motion clock, song clock) pairs for the offset figure."""

    def __init__(self, clock):
        super().__init__(clock)
        self.pairs = []

    def position_s(self):
        p = super().position_s()
        self.pairs.append((self.clock.now_s(), p))
        return p


def dance(profile, seconds, rate):
    """A synthetic dance that is feasible like every limited pipeline dance: it starts at
    rest, fades in over 2 s and stays inside the limits, so the clamp passes it untouched
    (its fast path, the streaming case)."""
    t = np.arange(int(seconds * rate)) / rate
    lo = np.array([j.min_rad for j in profile.joints])
    hi = np.array([j.max_rad for j in profile.joints])
    stand = np.array(profile.stand_pose_rad)
    amp = np.minimum(0.25, 0.8 * np.minimum(stand - lo, hi - stand))
    ph = np.linspace(0, math.pi, profile.n_joints)
    s = np.clip(t / 2.0, 0.0, 1.0)
    env = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)            # min-jerk fade-in: at rest at t = 0
    pos = stand[None] + amp[None] * env[:, None] * np.sin(2 * math.pi * 0.8 * t[:, None] + ph[None])
    return JointTrajectory(profile.joint_names, rate, pos)


def pct(a, q):
    return float(np.percentile(a, q)) if len(a) else float("nan")


class PtyEmulator:
    """``robodance emulate`` in a child process (normal scheduling);
    ``path`` is its pseudo-terminal, ``cpu_s`` its CPU time once it has stopped."""

    def __init__(self, profile):
        self.proc = subprocess.Popen([sys.executable, "-m", "robodance", "emulate", "--robot", profile.name],
                                     stdout=subprocess.PIPE, text=True)
        self.path = self.proc.stdout.readline().strip()
        if not self.path.startswith("/dev/"):
            raise SystemExit(f"robodance emulate did not print a port path (got {self.path!r})")
        # the emulator stays at normal priority: a real-time task that polls would starve the
        # per-CPU kernel worker that moves pty data, and make every reply late
        self.cpu_s = float("nan")
        self.emu_cpu_s = 0.0               # nothing of the emulator runs in the loop's thread

    def close(self):
        self.proc.send_signal(signal.SIGTERM)
        _, _, ru = os.wait4(self.proc.pid, 0)
        self.proc.returncode = 0
        self.cpu_s = ru.ru_utime + ru.ru_stime


@contextlib.contextmanager
def emulator(profile, kind, clock):
    """(port name, serial factory or None, object with emu_cpu_s) of a fresh emulated bus."""
    if kind == "pty":
        e = PtyEmulator(profile)
        try:
            yield e.path, None, e
        finally:
            e.close()
    else:
        ser = MeteredSerial(EmulatedBus.from_profile(profile, clock=clock))
        yield "emulated", (lambda *a: ser), ser


def ours(profile, seconds, rate, realtime, kind="in-process"):
    clock = MonotonicClock()
    with emulator(profile, kind, clock) as (port, factory, ser):
        o = _ours(profile, seconds, rate, realtime, clock, port, factory, ser)
    if kind == "pty":
        o["emu_process_cpu_ms_per_tick"] = ser.cpu_s / max(1, o["result"].ticks) * 1e3
    return o


def _ours(profile, seconds, rate, realtime, clock, port, factory, ser):
    bus = open_profile_bus(profile, port, serial_factory=factory, clock=clock,
                           stream_margin_ms=max(3.0, 400.0 / rate))
    audio = SongClock(clock)
    read_cpu = _meter_reads(bus)
    writes = []
    orig_write = bus.write_goals_rad
    setup = {}                    # emulator / read CPU of the setup (scan, configure): not per tick

    def timed_write(q):
        if not writes:
            setup["emu"], setup["read"] = ser.emu_cpu_s, read_cpu[0]
        orig_write(q)
        writes.append(clock.now_s())

    bus.write_goals_rad = timed_write
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "run.json")
        res = run_live(profile, dance(profile, seconds, rate), bus=bus, clock=clock, audio=audio, rate_hz=rate,
                       log_path=path, realtime=realtime)
        log = json.load(open(path))
    ticks = log["ticks"]
    phase = np.array(ticks["phase"])
    dance_mask = phase == 1
    t = np.array(ticks["t_s"])[dance_mask]
    cpu = np.array(ticks["cpu_s"])[dance_mask]
    bus_s = np.array(ticks["bus_s"])[dance_mask]
    periods = np.diff(t)           # t_s is each tick's start
    jit = np.abs(periods - 1.0 / rate)
    # song clock vs motion clock: from sampling the song position to the end of the goal write
    # that carries the pose for that position (the servo's own response comes on top)
    pairs = np.array(audio.pairs)
    w = np.array(writes)
    if len(pairs):
        idx = np.searchsorted(w, pairs[:, 0])
        ok = idx < len(w)
        offset = w[idx[ok]] - pairs[ok, 0]
    else:
        offset = np.array([np.nan])
    # the motion clock (what the poses are sampled at) against the song clock it follows,
    # once the song plays (not in the pre-roll of the command lead)
    song_s = np.array(ticks["song_s"], dtype=float)[dance_mask]
    motion_s = np.array(ticks["motion_s"], dtype=float)[dance_mask]
    playing = song_s > 0
    mc_err = np.abs(song_s - motion_s)[playing]
    n_ticks_total = res.ticks
    return {
        "result": res,
        "achieved_hz": (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 else float("nan"),
        "jitter_p50_ms": pct(jit, 50) * 1e3, "jitter_p99_ms": pct(jit, 99) * 1e3, "jitter_max_ms": (float(jit.max()) if jit.size else float("nan")) * 1e3,
        "missed": res.missed_deadlines,
        "bus_ms": float(bus_s.mean()) * 1e3, "bus_p99_ms": pct(bus_s, 99) * 1e3,
        "cpu_ms": float(cpu.mean()) * 1e3,
        "emu_cpu_ms_per_tick": (ser.emu_cpu_s - setup.get("emu", 0.0)) / max(1, n_ticks_total) * 1e3,
        "read_cpu_ms_per_tick": (read_cpu[0] - setup.get("read", 0.0)) / max(1, n_ticks_total) * 1e3,
        "audio_offset_ms": float(np.mean(offset)) * 1e3, "audio_offset_p99_ms": pct(offset, 99) * 1e3,
        "motion_err_p50_ms": pct(mc_err, 50) * 1e3, "motion_err_p99_ms": pct(mc_err, 99) * 1e3,
        "motion_err_max_ms": (float(mc_err.max()) if mc_err.size else float("nan")) * 1e3,
        "group": read_group_size(bus, rate),      # positions read per tick (all, or a round-robin group)
    }


def _meter_reads(bus):
    """Account the CPU of the read side (position request/collect, retries, health polls)."""
    acc = [0.0]
    depth = [0]

    def wrap(fn):
        def inner(*a, **k):
            if depth[0]:
                return fn(*a, **k)
            depth[0] += 1
            c = time.thread_time()
            try:
                return fn(*a, **k)
            finally:
                acc[0] += time.thread_time() - c
                depth[0] -= 1
        return inner

    for name in ("collect_positions", "request_positions", "request_status", "collect_status", "read_status",
                 "read_bytes"):
        setattr(bus, name, wrap(getattr(bus, name)))
    return acc


def bare(profile, seconds, rate, realtime, kind="in-process", read_group=0):
    """The SDK's GroupSyncWrite alone: changeParam for every servo + txPacket, at ``rate``.
    ``read_group`` > 0: also the SDK's GroupSyncRead of that many present positions per tick
    (round robin), pipelined as ours is: the request goes out after the write, its replies are
    parsed by the SDK (rxPacket, getData) at the start of the next tick."""
    clock = MonotonicClock()
    with emulator(profile, kind, clock) as (port, factory, ser):
        return _bare(profile, seconds, rate, realtime, clock, port, factory, ser, read_group)


def _bare(profile, seconds, rate, realtime, clock, port_name, factory, ser, read_group=0):
    jm = JointMap.from_profile(profile)
    traj = dance(profile, seconds, rate)
    ticks = jm.to_ticks(traj.positions_rad[0])
    if profile.bus.kind == "dynamixel":
        import dynamixel_sdk as sdk

        ph = sdk.PacketHandler(profile.bus.protocol)
        addr, size = (116, 4) if profile.bus.protocol == 2.0 else (30, 2)
        raddr = 132 if profile.bus.protocol == 2.0 else 36
    else:
        import scservo_sdk as sdk

        ph = sdk.PacketHandler(int(profile.bus.protocol))
        addr, size = 42, 2
        raddr = 56
    port = sdk.PortHandler(port_name)
    port.baudrate = profile.bus.baud
    if factory is not None:
        port.setupPort = lambda cflag: _setup(port, factory(port_name, profile.bus.baud))
    if not port.openPort():
        raise SystemExit(f"the SDK cannot open {port_name}")
    sw = sdk.GroupSyncWrite(port, ph, addr, size)
    for i, t in zip(jm.servo_ids, ticks.tolist()):
        sw.addParam(i, list(int(t).to_bytes(size, "little", signed=True)))
    rsize = 4 if (profile.bus.kind == "dynamixel" and profile.bus.protocol == 2.0) else 2
    groups = []
    if read_group:
        # the servos' Return Delay as ours configures it (the factory 500 us would put 20 replies
        # past the period); Feetech keeps it in EEPROM behind the lock register
        from robodance.hardware import tables

        for j in profile.joints:
            m = tables.model(j.servo_model)
            if profile.bus.kind == "feetech":
                ph.write1ByteTxRx(port, j.servo_id, m.reg("lock").addr, 0)
            ph.write1ByteTxRx(port, j.servo_id, m.reg("return_delay").addr,
                              int(round(profile.bus.return_delay_us / 2)))
            if profile.bus.kind == "feetech":
                ph.write1ByteTxRx(port, j.servo_id, m.reg("lock").addr, 1)
        ids = list(jm.servo_ids)
        n = len(ids)
        k = 0
        while True:                   # the round robin's groups, built once (as ours caches its requests)
            g = sdk.GroupSyncRead(port, ph, raddr, rsize)
            for j in range(read_group):
                g.addParam(ids[(k + j) % n])
            groups.append((g, [ids[(k + j) % n] for j in range(min(read_group, n))]))
            k = (k + read_group) % n
            if k == 0 or read_group >= n:
                break
    all_ticks = np.vstack([jm.to_ticks(q) for q in traj.positions_rad]).tolist()
    starts, cpu = [], []
    emu_cpu0 = ser.emu_cpu_s
    deadline = clock.now_s()
    missed = 0
    missing = 0
    present = {}
    pending = None
    period = 1.0 / rate
    with realtime_priority(enabled=realtime):      # the same scheduling as run_live's loop
        for n_tick, row in enumerate(all_ticks):
            clock.sleep_until(deadline)
            now = clock.now_s()
            if now - deadline > period:
                missed += int((now - deadline) // period)
                deadline += int((now - deadline) // period) * period
            starts.append(now)
            c = time.thread_time()
            if pending is not None:
                g, gids = pending
                g.rxPacket()
                for i in gids:
                    if g.isAvailable(i, raddr, rsize):
                        present[i] = g.getData(i, raddr, rsize)
                    else:
                        missing += 1
            for i, t in zip(jm.servo_ids, row):
                sw.changeParam(i, [t & 0xFF, (t >> 8) & 0xFF, (t >> 16) & 0xFF, (t >> 24) & 0xFF][:size])
            sw.txPacket()
            if groups:
                pending = groups[n_tick % len(groups)]
                pending[0].txPacket()
            cpu.append(time.thread_time() - c)
            deadline += period
    port.closePort()
    jit = np.abs(np.diff(starts) - period)
    return {"achieved_hz": (len(starts) - 1) / (starts[-1] - starts[0]),
            "jitter_p50_ms": pct(jit, 50) * 1e3, "jitter_p99_ms": pct(jit, 99) * 1e3, "jitter_max_ms": float(jit.max()) * 1e3,
            "missed": missed, "cpu_ms": float(np.mean(cpu)) * 1e3, "missing_replies": missing,
            "emu_cpu_ms_per_tick": (ser.emu_cpu_s - emu_cpu0) / len(all_ticks) * 1e3}


def _agg(runs):
    """One loop's figures over rounds: deadlines missed and replies missing summed, the worst
    jitter the max, every other figure the mean; the first run that did not complete, else the last."""
    if len(runs) == 1:
        out = dict(runs[0])
        if "result" in out:
            out["dance_ticks"] = out["result"].dance_ticks
        return out
    out = {}
    for k in runs[0]:
        vals = [r[k] for r in runs]
        if k == "result":
            bad = [v for v in vals if v.reason != "completed"]
            out[k] = bad[0] if bad else vals[-1]
            out["dance_ticks"] = sum(v.dance_ticks for v in vals)
        elif k in ("missed", "missing_replies"):
            out[k] = sum(vals)
        elif k == "jitter_max_ms":
            out[k] = max(vals)
        elif k == "group":
            out[k] = vals[0]
        else:
            out[k] = float(np.mean(vals))
    return out


def _setup(port, ser):
    port.ser = ser
    port.is_open = True
    port.tx_time_per_byte = (1000.0 / port.baudrate) * 10.0
    return True


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=180.0, help="dance length (default 180 s)")
    ap.add_argument("--robot", default="op3")
    ap.add_argument("--rates", default="100,250")
    ap.add_argument("--rounds", type=int, default=1,
                    help="split the dance into this many rounds, each loop in turn per round, so a drifting "
                         "machine load hits all loops alike (ratios: the median of the rounds' ratios)")
    ap.add_argument("--clamp-bound-deg", type=float, default=None,
                    help="override the profile's max_clamp_change_deg (a host stall on a loaded machine makes "
                         "the song clock jump and, by design, stops the dance; raise it to measure timing only)")
    ap.add_argument("--no-realtime", action="store_true",
                    help="run both loops without SCHED_FIFO (run_live's default is to ask for it)")
    ap.add_argument("--emulator", choices=("in-process", "pty"), default="in-process",
                    help="in-process (default): in the loop's thread, CPU metered; pty: 'robodance emulate' in its "
                         "own process on a pseudo-terminal, both loops through pyserial as on a real port")
    a = ap.parse_args()
    # on a pseudo-terminal run_live streams at normal priority (live.is_pseudo_terminal): so do the SDK loops
    rt = not a.no_realtime and a.emulator != "pty"
    with realtime_priority(enabled=rt) as probe:
        sched = ("SCHED_FIFO (all loops)" if probe.active else
                 "normal scheduling (all loops: on a pseudo-terminal run_live does not ask for real time)"
                 if a.emulator == "pty" and not a.no_realtime else f"normal scheduling (all loops; {probe.reason})")
    profile = load_profile(a.robot)
    if a.clamp_bound_deg is not None:
        profile = dataclasses.replace(profile, bus=dataclasses.replace(
            profile.bus, max_clamp_change_rad=math.radians(a.clamp_bound_deg)))
    print(f"robot {profile.name}: {profile.n_joints} servos, {profile.bus.kind} protocol {profile.bus.protocol}, "
          f"emulated bus at {profile.bus.baud} baud, {a.seconds:g} s dance, "
          f"clamp-change bound {math.degrees(profile.bus.max_clamp_change_rad):g} deg; {sched}; "
          + ("emulator in its own process on a pty" if a.emulator == "pty" else "emulator in the loop's thread"))
    # the SDK loop that also reads what ours reads per tick (P1 Dynamixel has no sync read)
    sync_read = not (profile.bus.kind == "dynamixel" and profile.bus.protocol == 1.0)
    for rate in [float(r) for r in a.rates.split(",")]:
        rounds = []
        for _ in range(a.rounds):            # ours, bare, bare + reads; again: the load drifts alike
            o = ours(profile, a.seconds / a.rounds, rate, rt, a.emulator)
            b = bare(profile, a.seconds / a.rounds, rate, rt, a.emulator)
            br = bare(profile, a.seconds / a.rounds, rate, rt, a.emulator, read_group=o["group"]) if sync_read else None
            rounds.append((o, b, br))
        o, b = _agg([r[0] for r in rounds]), _agg([r[1] for r in rounds])
        br = _agg([r[2] for r in rounds]) if sync_read else None
        res = o["result"]
        print(f"\n== {rate:g} Hz  (ours: {res.reason}, {o['dance_ticks']} dance ticks"
              + (f": {res.message}" if res.reason != "completed" else "")
              + (f"; {a.rounds} rounds of {a.seconds / a.rounds:g} s, each loop in turn: figures over all "
                 "rounds, ratios the median of the rounds' ratios" if a.rounds > 1 else "") + ")")
        cols = [o, b] + ([br] if br else [])

        def row(label, key, fmt="12.3f", extra=""):
            vals = "".join(f"{c[key]:{fmt}}" if i == 0 else f"{c[key]:{'16' + fmt[2:]}}" for i, c in enumerate(cols))
            print(f"{label:28}{vals}{extra}")

        print(f"{'':28}{'robodance':>12}{'bare SDK loop':>16}"
              + (f"{'SDK + reads':>16}" if br else ""))
        row("achieved rate (Hz)", "achieved_hz", "12.2f")
        row("missed deadlines", "missed", "12d")
        for k, label in (("jitter_p50_ms", "period jitter p50 (ms)"), ("jitter_p99_ms", "period jitter p99 (ms)"),
                         ("jitter_max_ms", "period jitter max (ms)")):
            row(label, k)
        print(f"{'bus time / tick (ms)':28}{o['bus_ms']:12.3f}{'':>16}  (p99 {o['bus_p99_ms']:.3f})")
        def rr(f):                           # median over the rounds of ours / theirs
            return float(np.median([f(*r) for r in rounds]))

        ratio = (f"  ratio {rr(lambda o, b, br: o['cpu_ms'] / b['cpu_ms']):.2f}x"
                 + (f", {rr(lambda o, b, br: o['cpu_ms'] / br['cpu_ms']):.2f}x" if br else ""))
        row("CPU / tick (ms)", "cpu_ms", extra=ratio)
        if a.emulator == "in-process":
            def own(x):
                return x['cpu_ms'] - x['emu_cpu_ms_per_tick']

            line = f"{'  without the emulator':28}{own(o):12.3f}{own(b):16.3f}"
            if br:
                line += (f"{own(br):16.3f}  ratio {rr(lambda o, b, br: own(o) / own(b)):.2f}x, "
                         f"{rr(lambda o, b, br: own(o) / own(br)):.2f}x")
            else:
                line += f"  ratio {rr(lambda o, b, br: own(o) / own(b)):.2f}x"
            print(line)
        wr = o['cpu_ms'] - o['read_cpu_ms_per_tick']
        wratio = rr(lambda o, b, br: (o['cpu_ms'] - o['read_cpu_ms_per_tick']) / b['cpu_ms'])
        print(f"{'  write path only':28}{wr:12.3f}{b['cpu_ms']:16.3f}  ratio {wratio:.2f}x"
              "  (clamp + convert + one sync write)")
        print(f"{'  read path (pos. + health)':28}{o['read_cpu_ms_per_tick']:12.3f}{'':>16}"
              "  (pipelined reads of every servo, incl. the emulator's replies)")
        if br:
            print(f"{'SDK + reads: positions/tick':28}{o['group']:12d}{'':>16}{o['group']:16d}"
                  f"  (replies missing in the SDK loop: {br['missing_replies']})")
        if a.emulator == "pty":
            print(f"{'emulator process CPU/tick':28}{o['emu_process_cpu_ms_per_tick']:12.3f}{'':>16}"
                  "  (its own process: not in the figures above)")
        print(f"{'song read -> goal written':28}{o['audio_offset_ms']:12.3f}   (ms, p99 {o['audio_offset_p99_ms']:.3f}; "
              "silent song clock here: no sound device)")
        print(f"{'|song - motion clock|':28}{o['motion_err_p50_ms']:12.3f}   (ms, p50; p99 {o['motion_err_p99_ms']:.3f}, "
              f"max {o['motion_err_max_ms']:.3f}; poses are commanded "
              f"{1000 * profile.bus.command_lead_s:.0f} ms ahead of the motion clock: the servos' lag)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
