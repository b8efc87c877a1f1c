"""Going live: verify the bus, configure it, ramp in, stream the dance, stop safely.

:func:`run_live` is the whole live path (DESIGN.md §4, servo-buses.md §8):

1. scan and verify the expected IDs and models (:func:`verify_bus`);
2. configure the servos for streaming (return delay, speed/acceleration caps, the
   X-series bus watchdog) without writing EEPROM while torque is on
   (:func:`configure_for_streaming`);
3. read the present pose, latch it as the goal, torque on;
4. ramp (minimum jerk, bounded speed) to the first frame;
5. stream at a fixed rate, each tick sampling the trajectory at the motion clock (one
   period per tick, phase-locked to the song's playback position: :mod:`motion_clock`),
   every command through :func:`robodance.robot.safety.safe_command`;
6. stop: at the end, on a signal, a silent servo, a hardware error, a lost port, or a
   command the clamp would change by more than ``max_clamp_change_rad``: decelerate,
   then hold / sit / torque off as the profile says (``on_stop``).

Each tick: collect the replies to the previous tick's position request (they arrived
while the loop slept), check them (a missing reply gets one immediate retry with a
stream timeout; a second miss is a silent servo), clamp, ONE sync write of every goal,
then send the next position request. A silent servo therefore stops the dance within
two control periods and never stalls a tick for the SDK's 34 ms.
"""

from __future__ import annotations

import contextlib
import gc

import json
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robodance.errors import HardwareError, ProfileError
from robodance.hardware import tables
from robodance.hardware.bus import (PortLostError, SdkBus, ServoFaultError, ServoInfo, ServoSilentError)
from robodance.hardware.files import atomic_write_text, backup_existing
from robodance.hardware.joint_map import JointMap
from robodance.hardware.motion_clock import MotionClock
from robodance.hardware.sdk_fixes import is_pseudo_terminal
from robodance.hardware.servo_lag import servo_lag_s
from robodance.robot.profile import RobotProfile
from robodance.robot.ramp import ramp_duration_s, ramp_goals, ramp_steps
from robodance.robot.safety import JointLimits, safe_command
from robodance.robot.safety import warm_up as safety_warm_up
from robodance.types import JointTrajectory

log = logging.getLogger(__name__)

EXIT_OK = 0
EXIT_SAFETY = 1
EXIT_HARDWARE = 3
EXIT_SIGINT = 130

#: (reason, message) of the stop each signal asks for; the exit code is 128 + the signal number
_SIGNAL_STOPS = {2: ("interrupted", "interrupted (Ctrl-C)"), 15: ("terminated", "terminated (SIGTERM)"),
                 1: ("hangup", "the terminal closed (SIGHUP)")}


def _signal_stop(stop_flag) -> tuple[str, str, int]:
    """(reason, message, exit code) for the signal that set ``stop_flag`` (Ctrl-C if unknown)."""
    sig = getattr(stop_flag, "signum", None) or 2
    reason, message = _SIGNAL_STOPS.get(sig, ("terminated", f"terminated (signal {sig})"))
    return reason, message, 128 + int(sig)

PHASE_RAMP, PHASE_DANCE, PHASE_STOP = 0, 1, 2
_PHASE_NAMES = {"0": "ramp", "1": "dance", "2": "stop"}     # the run log's key to its phase column

# A servo whose present position stays this far from its command for TRACKING_TICKS ticks
# does not follow (jammed, overloaded, browned out, or its bus watchdog tripped). The position is
# read right after a write, so it is compared with the command before that one, which the servo
# had a whole period to reach (against the latest, a slow rate looked like a fault: 38 deg a
# step at 5 Hz).
TRACKING_ERROR_RAD = math.radians(20.0)
TRACKING_TICKS = 3
# Records of one kind (a missed reply recovered on retry, ...) shown on the console; the rest are logged.
FAULTS_SHOWN = 3
# The clamp's step after missed deadlines covers at most this many periods (see LiveRun.tick):
# a 50 ms host stall (ordinary without real-time priority) is absorbed; a longer one is slewed.
MAX_STEP_PERIODS = 5
# Slack around a status read on the wire (the USB adapter's frame scheduling, servo jitter).
STATUS_MARGIN_S = 0.0005


# ---------------------------------------------------------------------------
# opening a bus for a profile


def open_profile_bus(profile: RobotProfile, port: str, *, baud: int | None = None, serial_factory=None,
                     clock=None, stream_margin_ms: float = 3.0, jmap: JointMap | None = None) -> SdkBus:
    """Make (not yet open) the right driver for ``profile`` on ``port``."""
    jm = jmap or JointMap.from_profile(profile)
    servos = list(zip(jm.servo_ids, jm.models))
    kw = dict(baud=int(baud or profile.bus.baud), servos=servos, serial_factory=serial_factory, clock=clock,
              stream_margin_ms=stream_margin_ms)
    if profile.bus.kind == "dynamixel":
        from robodance.hardware.dynamixel import DynamixelBus

        return DynamixelBus(port, protocol=profile.bus.protocol, **kw)
    from robodance.hardware.feetech import FeetechBus

    return FeetechBus(port, protocol_end=int(profile.bus.protocol), **kw)


def latency_timer_ms(port: str) -> int | None:
    """The FTDI USB latency timer of ``port`` (Linux sysfs), None when there is none."""
    name = Path(port).resolve().name
    try:
        return int(Path(f"/sys/bus/usb-serial/devices/{name}/latency_timer").read_text().strip())
    except (OSError, ValueError):
        return None


def stream_margin_ms(port: str, rate_hz: float) -> float:
    """Reply margin of a blocking read while streaming: above the adapter's latency, at most
    a fraction of the period would be better, but a margin below the latency fails every read."""
    lt = latency_timer_ms(port) or 0
    return max(3.0, lt + 2.0, 0.4 * 1000.0 / rate_hz)


# ---------------------------------------------------------------------------
# verification


@dataclass(frozen=True)
class BusCheck:
    expected: tuple[int, ...]
    found: dict[int, ServoInfo]
    missing: tuple[int, ...]
    unexpected: tuple[int, ...]
    wrong_model: tuple[tuple[int, str, str], ...]     # (id, expected model, found model)

    @property
    def ok(self) -> bool:
        return not self.missing and not self.wrong_model


def _ranges(ids) -> str:
    ids = sorted(ids)
    if not ids:
        return "none"
    out, start, prev = [], ids[0], ids[0]
    for i in ids[1:] + [None]:
        if i is not None and i == prev + 1:
            prev = i
            continue
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
        if i is not None:
            start = prev = i
    return ", ".join(out)


def verify_bus(bus: SdkBus, profile: RobotProfile, *, full_scan_on_missing: bool = True) -> BusCheck:
    """Ping every expected servo and compare its model with the profile."""
    expected = tuple(j.servo_id for j in profile.joints)
    found = bus.scan(expected)
    extra = bus.broadcast_scan()
    if extra is None and full_scan_on_missing and len(found) < len(expected):
        # no broadcast ping: look for what IS there, with short timeouts
        bus.set_stream_timeouts(True)
        try:
            extra = bus.scan(i for i in range(0, 253) if i not in expected)
        finally:
            bus.set_stream_timeouts(False)
    extra = extra or {}
    unexpected = tuple(sorted(i for i in extra if i not in expected))
    all_found = dict(found)
    for i in unexpected:
        all_found[i] = extra[i]
    wrong = []
    for j in profile.joints:
        info = found.get(j.servo_id)
        if info is not None and (info.model_name or f"model #{info.model_number}").lower() != j.servo_model.lower():
            wrong.append((j.servo_id, j.servo_model, info.model_name or f"unknown model #{info.model_number}"))
    missing = tuple(i for i in expected if i not in found)
    return BusCheck(expected, all_found, missing, unexpected, tuple(wrong))


def bus_check_message(check: BusCheck, profile: RobotProfile, bus: SdkBus) -> str:
    parts = []
    names = {j.servo_id: j.name for j in profile.joints}
    if check.missing and not check.found:
        # nothing at all: a bus-wide cause, not n separate servos
        parts.append(
            f"no servo answered on {bus.port_name} at {bus.baud} baud ({profile.bus.kind} protocol "
            f"{profile.bus.protocol:g}, robot {profile.name!r}); check that the robot is powered and is the one "
            "the profile describes (protocol, baud rate), the wiring, and that the adapter answers in time "
            "(its USB latency timer)"
        )
    elif check.missing:
        parts.append(
            f"servo{'s' if len(check.missing) > 1 else ''} "
            + ", ".join(f"{i} ({names[i]})" for i in check.missing)
            + f" did not answer at {bus.baud} baud on {bus.port_name}; found IDs {_ranges(check.found)}; "
            "check the IDs, the baud rate, the wiring and the power"
        )
    for i, exp, got in check.wrong_model:
        parts.append(f"servo {i} ({names[i]}) is a {got}, the profile expects a {exp}")
    if check.unexpected:
        parts.append(f"unexpected servo IDs on the bus: {_ranges(check.unexpected)} (not in robot {profile.name!r})")
    return "; ".join(parts)


# ---------------------------------------------------------------------------
# configuration


def _ceil_units(value: float, unit: float, max_units: int) -> int:
    return int(min(max_units, max(1, math.ceil(value / unit))))


def configure_for_streaming(bus: SdkBus, profile: RobotProfile, *, rate_hz: float) -> list[str]:
    """Write the streaming settings; returns warnings. EEPROM only while torque is off."""
    warnings = []
    rd_units = int(round(profile.bus.return_delay_us / 2))
    slowest = rd_units
    for j in profile.joints:
        i, m = j.servo_id, bus.model_of(j.servo_id)
        torque = bus.read(i, "torque_enable")
        if torque is None:
            raise ServoSilentError(f"servo {i} ({j.name}) stopped answering during configuration")
        rd = bus.read(i, "return_delay")
        if rd is not None and rd != rd_units:
            if torque and m.protocol == tables.DXL2:
                warnings.append(f"servo {i} ({j.name}): torque is on, so its Return Delay stays {rd * 2} us "
                                f"(wanted {rd_units * 2} us); slower reads")
                slowest = max(slowest, rd)
            else:
                if m.protocol == tables.STS:
                    bus.unlock_eeprom(i, True)
                bus.write(i, "return_delay", rd_units)
                if m.protocol == tables.STS:
                    bus.unlock_eeprom(i, False)
        if m.protocol == tables.DXL2:
            mode = bus.read(i, "operating_mode")
            if mode not in (3, 4):
                if torque:
                    raise HardwareError(f"servo {i} ({j.name}) is in operating mode {mode}, not position (3), and its "
                                        "torque is on; switch it off (or power-cycle) and retry")
                bus.write(i, "operating_mode", 3)
            dm = bus.read(i, "drive_mode")
            if dm is not None and dm & 0x0C:
                if torque:
                    warnings.append(f"servo {i} ({j.name}): Drive Mode {dm:#x} has time-based profile or "
                                    "torque-on-by-goal set; clear bits 2 and 3 with torque off")
                else:
                    bus.write(i, "drive_mode", dm & ~0x0C)
            if profile.bus.watchdog_ms:
                bus.write(i, "bus_watchdog", 0)       # clear a tripped watchdog (re-armed after torque on)
        # the servo's own speed / acceleration caps: a backstop above the software clamp
        units = _ceil_units(1.5 * j.max_velocity_rad_s, m.speed_unit_rad_s, m.speed_max_units)
        if m.has("velocity_limit"):
            vl = bus.read(i, "velocity_limit")
            if vl:
                units = min(units, vl)               # X series refuse a profile above the Velocity Limit
        err = bus.write(i, m.speed_register, units)
        if m.accel_register:
            err |= bus.write(i, m.accel_register,
                             _ceil_units(2.0 * j.max_acceleration_rad_s2, m.accel_unit_rad_s2, m.accel_max_units))
        # a refusal: any error of a Protocol 2.0 status; Protocol 1.0's angle-limit, range and instruction
        # bits; Feetech's angle bit only (its bit 3 is over-current, a state, not a refused write: review)
        refused = 0x7F if m.protocol == tables.DXL2 else (0x02 if m.protocol in (tables.STS, tables.SCS) else 0x4A)
        if err & refused:
            warnings.append(f"servo {i} ({j.name}) refused its speed/acceleration profile (error {err:#04x}); "
                            "it relies on the software clamp alone")
    bus.reply_delay_s = slowest * 2e-6
    return warnings


def watchdog_timeout_ms(bus: SdkBus, profile: RobotProfile, *, rate_hz: float) -> int:
    """The X-series bus watchdog timeout the run arms, ms (0: none: off in the profile, or no servo has one)."""
    if not profile.bus.watchdog_ms or not any(m.has_watchdog for _, m in bus.servos):
        return 0
    return 20 * max(1, min(127, math.ceil(max(profile.bus.watchdog_ms, 5000.0 / rate_hz) / 20.0)))


def arm_watchdog(bus: SdkBus, timeout_ms: int) -> float:
    """Arm the bus watchdog of every servo that has one (needs torque on) at ``timeout_ms``, in one
    sync write sent right before the first command: acknowledged writes one servo at a time take a
    round trip each (20 x 4-5 ms through a slow USB adapter), so the first servos armed could
    trip before the last one was. A servo that misses it is caught by the stream's reads anyway.
    Returns the time the sync write is still on the wire, s (the stream's timing starts after it)."""
    ids = {i: timeout_ms // 20 for i, m in bus.servos if m.has_watchdog}
    if not timeout_ms or not ids:
        return 0.0
    if bus.sync_write("bus_watchdog", ids):
        return bus.byte_time_s(14 + 2 * len(ids))             # Protocol 2.0: 12 header bytes, 2 CRC
    for i, units in ids.items():                             # mixed models: one acknowledged write each
        bus.write(i, "bus_watchdog", units)
    return 0.0


def _watchdog_message(tripped: list[int], n_servos: int, timeout_ms: int) -> str:
    many = len(tripped) > 1
    if many and len(tripped) == n_servos:
        return (f"the bus watchdog of all {n_servos} servos tripped: no command reached them for {timeout_ms} ms "
                "(the host stalled), so they hold their position and refuse goals")
    # every servo gets the same sync write each tick: a subset points to its wiring
    return (f"the bus watchdog of servo{'s' if many else ''} {', '.join(map(str, sorted(tripped)))} tripped: no "
            f"command reached {'them' if many else 'it'} for {timeout_ms} ms (the host stalled, or "
            f"{'their' if many else 'its'} bus connection is interrupted)")


def tripped_watchdogs(bus: SdkBus) -> list[int]:
    """IDs of the servos whose bus watchdog reads -1 (tripped); those found until a read fails."""
    out = []
    try:
        bus.recover()                         # (called mid-stream: clear any pending transaction first)
        for i, m in bus.servos:
            if m.has_watchdog and bus.read(i, "bus_watchdog", signed=True) == -1:
                out.append(i)
    except Exception:                         # a diagnosis only: the stop goes on whatever the bus does
        pass
    return out


# ---------------------------------------------------------------------------
# run log


class RunLog:
    """Per-tick record of a live run, written atomically as one JSON file."""

    def __init__(self, profile: RobotProfile, *, rate_hz: float, port: str, baud: int,
                 calibration_rad: dict[str, float] | None = None) -> None:
        self.meta = {"robot": profile.name, "joints": list(profile.joint_names),
                     "servo_ids": [j.servo_id for j in profile.joints], "rate_hz": rate_hz, "port": port,
                     "baud": baud, "command_lead_s": profile.bus.command_lead_s,
                     "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                     # what the angles in the log are relative to
                     "profile": profile.source or profile.name,
                     "calibration_offsets_rad": ({k: round(float(v), 9) for k, v in calibration_rad.items()}
                                                 if calibration_rad else None)}
        self.rows_t: list[float] = []
        self.rows_phase: list[int] = []
        self.rows_song: list[float] = []
        self.rows_motion: list[float] = []
        self.rows_late: list[float] = []
        self.rows_bus: list[float] = []
        self.rows_cpu: list[float] = []
        self.rows_cmd: list[np.ndarray] = []
        self.rows_present: list[np.ndarray] = []
        self.faults: list[dict] = []
        self.summary: dict = {}

    def tick(self, *, t_s, phase, song_s, motion_s, late_s, bus_s, cpu_s, command_rad, present_rad) -> None:
        self.rows_t.append(t_s)
        self.rows_phase.append(phase)
        self.rows_song.append(song_s)
        self.rows_motion.append(motion_s)
        self.rows_late.append(late_s)
        self.rows_bus.append(bus_s)
        self.rows_cpu.append(cpu_s)
        self.rows_cmd.append(command_rad)
        self.rows_present.append(present_rad)

    def fault(self, *, t_s: float, tick: int, kind: str, message: str, servo_id: int | None = None,
              joint: str | None = None) -> None:
        self.faults.append({"t_s": round(t_s, 6), "tick": tick, "kind": kind, "servo_id": servo_id,
                            "joint": joint, "message": message})

    @staticmethod
    def _arr(rows: list[np.ndarray], n: int, nd: int = 6):
        if not rows:
            return []
        a = np.round(np.vstack(rows), nd)
        return [[None if not math.isfinite(v) else v for v in r] for r in a.tolist()]

    def to_json(self) -> dict:
        n = len(self.meta["joints"])

        def col(v, nd=6):
            return [None if (x is None or not math.isfinite(x)) else round(x, nd) for x in v]

        return {"meta": self.meta, "summary": self.summary, "faults": self.faults,
                "ticks": {"t_s": col(self.rows_t), "phase": self.rows_phase, "song_s": col(self.rows_song),
                          "motion_s": col(self.rows_motion),
                          "late_s": col(self.rows_late, 7), "bus_s": col(self.rows_bus, 7),
                          "cpu_s": col(self.rows_cpu, 7),
                          "commanded_rad": self._arr(self.rows_cmd, n), "present_rad": self._arr(self.rows_present, n)},
                "phases": _PHASE_NAMES}

    def write(self, path: str | Path) -> Path:
        return atomic_write_text(path, json.dumps(self.to_json(), allow_nan=False) + "\n")


def is_run_log(path: str | Path) -> bool:
    """Whether ``path`` holds a run log written by :class:`RunLog`: by its first and last bytes, as
    ``RunLog.write`` lays them out (a log of a long dance is hundreds of MB: not parsed; review)."""
    tail = ('"phases": ' + json.dumps(_PHASE_NAMES) + "}").encode()
    try:
        with open(path, "rb") as f:
            head = f.read(16)
            f.seek(max(0, os.fstat(f.fileno()).st_size - len(tail) - 8))
            end = f.read().rstrip()
    except OSError:
        return False
    return head.startswith(b'{"meta": {') and end.endswith(tail)


# ---------------------------------------------------------------------------
# the live run


@dataclass(frozen=True)
class LiveResult:
    exit_code: int
    reason: str          # completed | interrupted | terminated | servo_silent | hardware_error | tracking_error
    #                      | watchdog_tripped | port_lost | clamp_bound | internal_error
    message: str
    ticks: int
    dance_ticks: int
    missed_deadlines: int
    stop_t_s: float | None = None            # run clock time of the first stop command
    detect_t_s: float | None = None          # run clock time the fault was detected
    torque: str = ""                         # what was done with torque at the end
    t0_clock_s: float = 0.0                  # clock time of run time 0 (the times above are relative to it)
    warnings: tuple[str, ...] = ()
    period_jitter_s: dict = field(default_factory=dict)
    health_polls: int = 0                    # status reads sent while streaming (voltage, temperature, errors)
    health_missed: int = 0                   # of those, replies that were late, lost or corrupt
    missed_replies: int = 0                  # position replies missed and recovered on retry
    realtime: str = ""                       # the streaming loop's scheduling (SCHED_FIFO, or why not)
    motion_clock: dict = field(default_factory=dict)   # max |song - motion| (s), resyncs (song clock jumps)
    servo_lag_s: float | None = None         # how far the servos trailed their commands (with a run log)


class _Stop(Exception):
    def __init__(self, reason: str, message: str, exit_code: int, servo_id: int | None = None) -> None:
        super().__init__(message)
        self.reason, self.message, self.exit_code, self.servo_id = reason, message, exit_code, servo_id


#: What to do about each hardware error a servo reports (tables' error names).
_ERROR_ADVICE = {"overheating": "let it cool down and lighten its load", "overload": "check its load and the joint",
                 "over-current": "check its load and the joint", "input voltage": "check the supply voltage",
                 "electrical shock": "check its wiring and power", "motor encoder": "check the servo (its encoder)",
                 "angle sensor": "check the servo (its angle sensor)", "angle limit": "check the joint's range",
                 "range": "check the joint's range"}


def _error_advice(errors) -> str:
    """The advice for the errors a servo reports, the generic one when none is known."""
    tips = list(dict.fromkeys(_ERROR_ADVICE[e] for e in errors if e in _ERROR_ADVICE))
    return "; ".join(tips or ["check the supply and the load"]) + ", then power-cycle or reboot it"


def sample_trajectory(traj: JointTrajectory, t_s: float) -> np.ndarray:
    """(n,) joint angles at time ``t_s`` (linear interpolation, held at the ends)."""
    f = (t_s - traj.t0_s) * traj.rate_hz
    T = traj.n_frames
    if f <= 0:
        return traj.positions_rad[0].astype(np.float64)
    if f >= T - 1:
        return traj.positions_rad[T - 1].astype(np.float64)
    i = int(f)
    a = f - i
    p = traj.positions_rad
    return (1.0 - a) * p[i] + a * p[i + 1]


def wire_times(bus: SdkBus) -> tuple[float, float]:
    """(goal write + the position request's fixed part, one more servo's position read: request
    byte, reply and its Return Delay Time) on the wire, seconds (servo-buses.md §6)."""
    rd = getattr(bus, "reply_delay_s", 0.0)          # the servos' Return Delay Time (set by configure)
    return (bus.byte_time_s(bus.write_bytes_per_tick() + bus.request_overhead_bytes()),
            bus.byte_time_s(bus.read_bytes_per_servo() + bus.request_bytes_per_servo()) + rd)


def read_group_size(bus: SdkBus, rate_hz: float, *, bus_share: float = 0.7) -> int:
    """How many position replies fit in one period beside the goal write."""
    write_s, per_servo_s = wire_times(bus)
    budget = bus_share / rate_hz - write_s
    g = int(budget // per_servo_s) if budget > 0 else 1
    return max(1, min(g, bus.max_read_group()))


#: Below this read cycle (s) the live path warns: a servo that stops answering is found only when
#: its position is next read (round robin at high rates, low bauds, one read per tick on P1.0/SCS).
READ_CYCLE_MAX_S = 0.1


def check_bus_settings(profile: RobotProfile, *, baud: int | None = None, rate_hz: float | None = None,
                       streaming: bool = True) -> list[str]:
    """Bus settings that cannot work, found without hardware, before anything moves (``check SONG``,
    ``play``, ``check --port``, ``calibrate``): a baud the vendor SDK will not open, and a stream rate
    whose goal write and one position reply do not fit in the period at that baud (the dance would
    stop on its first ticks as 'servo N stopped answering'). Raises ProfileError (exit 2).

    Returns warnings for what works but is weaker: each servo read less often than every
    READ_CYCLE_MAX_S (a servo that stops answering is found that late; one read per tick on
    Protocol 1.0 and SCS buses, or a low rate)."""
    bus = open_profile_bus(profile, "(none)", baud=baud)          # made, not opened
    # the Return Delay Time the stream configures (configure_for_streaming), 2 us a unit
    bus.reply_delay_s = 2e-6 * round(profile.bus.return_delay_us / 2)
    where = "--baud" if baud else f"robot profile {profile.source or profile.name}: baud"
    if not bus.sdk_accepts_baud():
        raise ProfileError(f"{where} {bus.baud}: the {bus.sdk_name} opens only "
                           f"{', '.join(str(b) for b in bus.sdk_bauds())} baud")
    if not streaming:
        return []
    rate = float(rate_hz or profile.bus.rate_hz)
    if not (math.isfinite(rate) and rate > 0):
        return []                                # make_dance refuses it, with its range
    write_s, per_servo_s = wire_times(bus)
    n = len(bus.ids)
    if write_s + per_servo_s > 0.7 / rate:
        # the fastest whole rate that fits (the rule only gets easier as the rate falls)
        best = int(math.floor(0.7 / (write_s + per_servo_s)))
        while best > 0 and write_s + per_servo_s > 0.7 / best:     # the same test as above, in floats
            best -= 1
        hint = f"stream at --rate-hz {best:g} or less, or " if best else ""
        asked = " (--rate-hz)" if rate_hz else " (the profile's rate_hz)"
        raise ProfileError(f"{where} {bus.baud} is too slow for streaming at {rate:g} Hz{asked}: the goal write to {n} "
                           f"servos and one position reply take {1000 * (write_s + per_servo_s):.1f} ms of the "
                           f"{1000 / rate:g} ms period; {hint}raise the baud rate (in the servos and the profile)")
    group = read_group_size(bus, rate)
    cycle_s = math.ceil(n / group) / rate if n else 0.0
    if cycle_s > READ_CYCLE_MAX_S:
        why = ("one servo's position can be read per tick on this bus" if bus.max_read_group() == 1 and n > 1
               else f"{group} of the {n} positions fit in a tick at {bus.baud} baud" if group < n
               else "the rate is that low")
        return [f"each servo is read only every {1000 * cycle_s:.0f} ms while streaming at {rate:g} Hz ({why}): "
                "a servo that stops answering is found that late"]
    return []


class LiveRun:
    """State of one live run (see the module docstring). Use :func:`run_live`."""

    def __init__(self, bus: SdkBus, profile: RobotProfile, jmap: JointMap, *, rate_hz: float, clock,
                 audio, runlog: RunLog | None, stop_flag=None, health_hz: float = 5.0) -> None:
        self.bus, self.profile, self.jmap = bus, profile, jmap
        self.rate_hz = float(rate_hz)
        self.dt = 1.0 / self.rate_hz
        self.clock = clock
        self.audio = audio
        self.log = runlog
        self.stop_flag = stop_flag
        self.limits = JointLimits.from_profile(profile)
        self.n = profile.n_joints
        self.prev = np.zeros(self.n)
        self.prev2 = np.zeros(self.n)             # the command before prev (what the last reply shows)
        self.prev_v = np.zeros(self.n)
        self.prev_goal = None                     # last tick's goal: the clamp follows a moving goal
        self.present = np.full(self.n, np.nan)
        self.off_track = np.zeros(self.n, dtype=np.int64)
        self._jit = getattr(bus, "_jit", None)      # the compiled stream kernels, if the bus loaded them
        self.tick_index = 0
        self.last_late_s = 0.0                    # how late the current tick started (s)
        self.missed = 0
        self.t_run0 = clock.now_s()
        self.next_deadline = None
        self.motion_clock: MotionClock | None = None
        self.tick_periods = 1                     # control periods since the last tick (> 1 after missed ones)
        self.prev_step_s = self.dt                # time between the last two commands
        self.group = read_group_size(bus, self.rate_hz)
        self._rr = 0
        self.pending = False
        self.health_every = max(1, int(round(self.rate_hz / health_hz)))
        self._health_rr = 0
        self.health_due = False
        self.status_pending = False
        self.status_missed = 0
        self.status_sent = 0
        # wire times: the goal write and the request's fixed part, one more servo's position read,
        # one status read (request + reply of the largest status block)
        self._write_s, self._per_servo_s = wire_times(bus)
        self._status_s = bus.byte_time_s(2 * (bus.read_bytes_per_servo() + 4)) + getattr(bus, "reply_delay_s", 0.0)
        self.dance_ticks = 0
        self.detect_t = None
        self.detect_tick = None         # the tick the stop's cause was seen at (the run log's fault)
        self.stop_t = None
        self.port_dead = False
        self.silent: set[int] = set()
        self.fault_counts: dict[str, int] = {}    # of the _fault records (kind -> how many)
        self.missed_replies = 0                   # position replies missed and recovered on retry
        self.names = {j.servo_id: j.name for j in profile.joints}
        self.warnings: list[str] = []
        self.tick_starts: list[float] = []

    # -- helpers
    def now(self) -> float:
        return self.clock.now_s() - self.t_run0

    def _fault(self, kind: str, message: str, servo_id: int | None = None) -> None:
        self.fault_counts[kind] = n = self.fault_counts.get(kind, 0) + 1
        if n <= FAULTS_SHOWN:
            log.warning("%s", message)
        elif n == FAULTS_SHOWN + 1:
            # a loaded host can miss a reply every second: 100 lines of the same warning hid the rest
            log.warning("(further %s records are not shown%s)", kind,
                        "; the run log has them all" if self.log is not None else "")
        if self.log is not None:
            self.log.fault(t_s=self.now(), tick=self.tick_index, kind=kind, message=message, servo_id=servo_id,
                           joint=self.names.get(servo_id) if servo_id is not None else None)

    def _wait_tick(self) -> float:
        """Sleep to the next deadline; returns how late the tick starts (s). Skips missed deadlines."""
        if self.next_deadline is None:
            self.next_deadline = self.clock.now_s()
        self.clock.sleep_until(self.next_deadline)
        now = self.clock.now_s()
        late = now - self.next_deadline
        self.tick_periods = 1
        if late > self.dt:
            skipped = int(late // self.dt)
            self.missed += skipped
            self.next_deadline += skipped * self.dt
            self.tick_periods += skipped
        self.tick_starts.append(now)
        self.next_deadline += self.dt
        return late

    def _check_readout(self) -> None:
        """Collect last tick's replies; retry misses once; raise _Stop on silence or hardware error."""
        if not self.pending:
            return
        r = self.bus.collect_positions()
        self.pending = False
        if self._jit is not None:
            # compiled: the numpy lines below in one call, in place (stream_jit.track); present
            # and off_track are this run's own arrays (the log takes copies)
            k = self._jit.track(r.servo_rad, self.jmap.offset_rad, self.jmap.sign, self.present, self.prev2,
                                self.off_track, TRACKING_ERROR_RAD, TRACKING_TICKS)
        else:
            k = -1
            fin = np.isfinite(r.servo_rad)
            if fin.any():
                self.present = np.where(fin, self.jmap.servo_rad_to_joint(r.servo_rad), self.present)
                off = fin & (np.abs(self.present - self.prev2) > TRACKING_ERROR_RAD)
                self.off_track = np.where(off, self.off_track + 1, np.where(fin, 0, self.off_track))
                bad = np.flatnonzero(self.off_track >= TRACKING_TICKS)
                if bad.size:
                    k = int(bad[0])
        if k >= 0:
            j = self.profile.joints[k]
            self._detected()
            raise _Stop("tracking_error",
                        f"servo {j.servo_id} ({j.name}) does not follow its command: at "
                        f"{math.degrees(self.present[k]):.1f} deg, commanded {math.degrees(self.prev2[k]):.1f} deg, "
                        f"for {TRACKING_TICKS} ticks; it is jammed, overloaded, short of power, or its bus "
                        "watchdog tripped (the host stalled)", EXIT_HARDWARE, j.servo_id)
        missing = [sid for sid in r.missing if sid not in self.silent]
        if missing:
            # one retry for all the missing replies together: a single request and one wait bounded
            # by its packet timeout (a late batch from a slow adapter must not cost one timeout per
            # servo); a servo silent twice in a row stops the dance
            idx = [self.bus.index[sid] for sid in missing]
            for part in [idx[i:i + self.group] for i in range(0, len(idx), max(1, self.group))]:
                self.bus.request_positions(part)
                got = self.bus.collect_positions()
                fin = np.isfinite(got.servo_rad)
                self.present = np.where(fin, self.jmap.servo_rad_to_joint(got.servo_rad), self.present)
                r.hardware_errors.update(got.hardware_errors)
                if got.missing and len(got.missing) == len(r.requested) > 1:
                    self._detected()
                    raise _Stop("servo_silent",
                                f"no servo answered on {self.bus.port_name} twice in a row (tick {self.tick_index}): "
                                "the bus lost power or its adapter delivers replies later than the control period "
                                "(USB latency timer: see 'robodance check --port')" + self._late_hint(), EXIT_HARDWARE)
                if got.missing:
                    sid = got.missing[0]
                    self.silent.add(sid)
                    self._detected()
                    raise _Stop("servo_silent",
                                f"servo {sid} ({self.names[sid]}) stopped answering on {self.bus.port_name} "
                                f"(no reply twice in a row at tick {self.tick_index}); check its cable and power"
                                + self._late_hint(), EXIT_HARDWARE, sid)
            self.missed_replies += len(missing)
            names = ", ".join(f"{sid} ({self.names[sid]})" for sid in missing)
            self._fault("missed_reply", f"servo{'s' if len(missing) > 1 else ''} {names} missed one reply "
                        "(recovered on retry)", missing[0] if len(missing) == 1 else None)
        for sid, err in r.hardware_errors.items():
            self._detected()
            try:
                st = self.bus.read_status(sid)
                what = ", ".join(st.errors) or f"error flags {err:#04x}"
                extra = (f" ({st.voltage_v:.1f} V, {st.temperature_c:.0f} C)"
                         if st.voltage_v is not None and st.temperature_c is not None else "")
                errors = st.errors
            except HardwareError:
                what, extra, errors = f"hardware alert (error byte {err:#04x})", "", ()
            raise _Stop("hardware_error", f"servo {sid} ({self.names[sid]}) reports {what}{extra}; "
                        + _error_advice(errors), EXIT_HARDWARE, sid)

    def _detected(self) -> None:
        """The stop's cause is seen now: its time (stop latency) and its tick (the run log)."""
        self.detect_t = self.now()
        self.detect_tick = self.tick_index

    def _late_hint(self) -> str:
        """A silent servo right after a late tick may be the host, not the servo: say so."""
        late = getattr(self, "last_late_s", 0.0)
        if late > 0.25 * self.dt:
            return (f"; this tick started {1000 * late:.1f} ms late: a busy or stalled host also loses replies "
                    "(close other programs; see the run log's late_s)")
        return ""

    def _health_group(self, t_write_s: float) -> int:
        """How many position reads leave room for a status read before the next tick (at most
        the usual group; 0: none fits, so no status read this tick). At high rates a health
        tick reads fewer positions; the round robin reads the others on the next ticks."""
        room = (self.next_deadline - t_write_s - self._write_s - self._status_s - 2 * STATUS_MARGIN_S)
        return max(0, min(self.group, int(room // self._per_servo_s)))

    def _health_request(self, t_write_s: float, group: int) -> None:
        """On a health tick, once the position replies are over on the wire (the bus is half
        duplex), send one servo's status read without waiting; the next tick collects it. The
        loop sleeps (no spin) until then: it would sleep to the next deadline anyway."""
        ids = [i for i in self.bus.ids if i not in self.silent]
        if not ids:
            return
        t_send = t_write_s + self._write_s + group * self._per_servo_s + STATUS_MARGIN_S
        sid = ids[self._health_rr % len(ids)]
        self._health_rr += 1
        self.clock.sleep_until(t_send, precise=False)
        self.bus.request_status(sid)
        self.health_due = False
        self.status_pending = True
        self.status_sent += 1

    def _health_collect(self) -> None:
        """Take the status reply of the last health request (never waits; a late or lost one is
        only counted: the position replies detect a silent servo)."""
        if not self.status_pending:
            return
        self.status_pending = False
        st = self.bus.collect_status()
        if st is None:
            self.status_missed += 1
            return
        if st.error_bits:
            sid = st.servo_id
            self._detected()
            raise _Stop("hardware_error", f"servo {sid} ({self.names[sid]}) reports {', '.join(st.errors)} "
                        f"({st.voltage_v:.1f} V, {st.temperature_c:.0f} C); " + _error_advice(st.errors),
                        EXIT_HARDWARE, sid)

    def _request(self, group: int | None = None) -> None:
        n = self.n
        group = self.group if group is None else group
        if group >= n:
            idx = None
        else:
            idx = [(self._rr + k) % n for k in range(group)]
            self._rr = (self._rr + group) % n
        if idx is not None:
            idx = [k for k in idx if self.bus.ids[k] not in self.silent] or None
            if idx is None:
                return
        elif self.silent:
            idx = [k for k in range(n) if self.bus.ids[k] not in self.silent]
        self.bus.request_positions(idx)
        self.pending = True

    def tick(self, goal_rad: np.ndarray | None, *, phase: int, song_s: float = float("nan"),
             motion_s: float = float("nan"), read: bool = True,
             check_clamp: bool = False, goal_fn=None) -> None:
        """One control tick. ``goal_fn() -> (song_s, motion_s, goal_rad)``, when given, is called
        after the wait and the reads, just before the clamp, so the pose matches the song at the write."""
        late = self._wait_tick()
        self.last_late_s = late
        t_start = self.now()
        c0 = time.thread_time()
        b0 = time.perf_counter()
        if self.stop_flag is not None and self.stop_flag.is_set() and phase != PHASE_STOP:
            self._detected()
            raise _Stop(*_signal_stop(self.stop_flag))
        if read:
            self._check_readout()
            self._health_collect()
            if self.tick_index % self.health_every == 0:
                self.health_due = True
        bus_s = time.perf_counter() - b0
        if goal_fn is not None:
            song_s, motion_s, goal_rad = goal_fn()
        # after missed deadlines the servos have had several periods since the last command:
        # the clamp's limits apply over that time (and the velocity change over the time
        # between the middles of the two steps), so a dance that skipped ahead with the song
        # stays within them instead of being slewed (at its limits it could not catch up, and
        # a 30 ms stall stopped it). A servo that reached its last goal has stopped, so it
        # makes that step at up to its own speed cap (1.5 x the limit, configure_for_streaming)
        # for a few ticks. Over at most MAX_STEP_PERIODS: one write never carries a long
        # stall's motion; those are slewed as usual.
        step_s = self.dt * min(self.tick_periods, MAX_STEP_PERIODS)
        sc = safe_command(goal_rad, previous_rad=self.prev, previous_velocity_rad_s=self.prev_v, dt_s=step_s,
                          limits=self.limits, previous_goal_rad=self.prev_goal, previous_dt_s=self.prev_step_s,
                          uneven_steps=True)
        if check_clamp and (sc.rejected or sc.max_change_rad > self.profile.bus.max_clamp_change_rad):
            self._detected()
            worst = max(sc.changes, key=lambda c: abs(c.command_rad - c.goal_rad) if math.isfinite(c.goal_rad) else 1e9)
            raise _Stop("clamp_bound",
                        f"the dance asked joint {worst.joint} for {math.degrees(worst.goal_rad):.1f} deg but the safety "
                        f"clamp ({worst.kind}) allows {math.degrees(worst.command_rad):.1f} deg: a change above "
                        f"{math.degrees(self.profile.bus.max_clamp_change_rad):.1f} deg; the trajectory is not within "
                        "the robot's limits (run 'robodance check' on the song)", EXIT_SAFETY)
        self.prev_step_s, self.prev_goal = step_s, goal_rad          # of the command sent
        b1 = time.perf_counter()
        t_write = self.clock.now_s()
        self.bus.write_goals_rad(self.jmap.joint_to_servo_rad(sc.command_rad))
        health = self._health_group(t_write) if (read and self.health_due) else 0
        if read:
            self._request(health or None)
        bus_s += time.perf_counter() - b1
        if health:
            self._health_request(t_write, health)
        self.prev2 = self.prev                    # the command the next reply is compared with
        self.prev, self.prev_v = sc.command_rad, sc.velocity_rad_s
        if phase == PHASE_STOP and self.stop_t is None:
            self.stop_t = self.now()
        if phase == PHASE_DANCE:
            self.dance_ticks += 1
        cpu = time.thread_time() - c0
        if self.log is not None:
            self.log.tick(t_s=t_start, phase=phase, song_s=song_s, motion_s=motion_s, late_s=late, bus_s=bus_s, cpu_s=cpu,
                          command_rad=sc.command_rad, present_rad=self.present.copy())
        self.tick_index += 1

    # -- phases
    def start_pose(self) -> np.ndarray:
        r = self.bus.read_positions_rad()
        if r.missing:
            raise ServoSilentError("servos " + ", ".join(f"{i} ({self.names[i]})" for i in r.missing)
                                   + " did not report their position; check them and retry")
        for sid, err in r.hardware_errors.items():
            st = self.bus.read_status(sid)
            raise ServoFaultError(f"servo {sid} ({self.names[sid]}) reports {', '.join(st.errors) or hex(err)} "
                                  "before the start; power-cycle or reboot it")
        joint = self.jmap.servo_rad_to_joint(r.servo_rad)
        tol = math.radians(3.0)
        out = []
        for k, j in enumerate(self.profile.joints):
            if joint[k] < j.min_rad - tol or joint[k] > j.max_rad + tol:
                out.append(f"{j.name} at {math.degrees(joint[k]):.1f} deg (limits {math.degrees(j.min_rad):.0f}.."
                           f"{math.degrees(j.max_rad):.0f})")
        if out:
            raise HardwareError("joints outside their limits before the start: " + "; ".join(out)
                                + ". Pose the robot inside its limits by hand (or check the calibration) and retry")
        self.present = joint
        return np.clip(joint, self.limits.min_rad, self.limits.max_rad)

    def torque_on_at(self, pose_rad: np.ndarray) -> None:
        """Latch the present pose as the goal, then torque on (pypot's order)."""
        self.bus.write_goals_rad(self.jmap.joint_to_servo_rad(pose_rad))
        failed = self.bus.set_torque(True)
        if failed:
            raise ServoSilentError("servos " + ", ".join(str(i) for i in failed) + " did not acknowledge torque on")
        self.prev = pose_rad.astype(np.float64).copy()
        self.prev2 = self.prev.copy()
        self.prev_v = np.zeros(self.n)

    def ramp(self, target_rad: np.ndarray, *, phase: int) -> None:
        start = self.prev.copy()
        # the same plan the simulation validates (robodance.robot.ramp)
        T = ramp_duration_s(start, target_rad, self.limits, self.profile.bus.ramp_speed_rad_s)
        for goal in ramp_goals(start, target_rad, ramp_steps(T, self.rate_hz)):
            self.tick(goal, phase=phase, read=(phase != PHASE_STOP))
        # settle: let the clamp bring the velocity to zero
        for _ in range(int(self.rate_hz)):
            if np.max(np.abs(self.prev_v)) < 1e-6 and np.max(np.abs(self.prev - target_rad)) < 1e-9:
                break
            self.tick(target_rad, phase=phase, read=(phase != PHASE_STOP))

    def dance(self, traj: JointTrajectory) -> None:
        """Stream ``traj`` clocked by the song position, sampled at the motion clock (one period
        per tick, phase-locked to the song: see motion_clock) plus the profile's
        ``command_lead_s`` (the servos trail their goals, so each pose is commanded that far
        ahead: the robot starts moving that long before the music). A song clock that stops
        advancing for 0.5 s (a stalled or vanished sound device) is replaced by the run clock."""
        t_end = traj.t0_s + (traj.n_frames - 1) / traj.rate_hz
        lead = self.profile.bus.command_lead_s
        # the motion clock is on the song's time; it runs freely from t0 - lead until the song
        # (started when the clock reaches t0) moves, then locks on
        self.motion_clock = mc = MotionClock(self.dt, start_s=traj.t0_s - lead if lead > 0 else None)
        # "motion" + dt is the next tick's motion time (the first tick's is t0 - lead)
        st = {"last": -1.0, "moved": self.clock.now_s(), "fallback": None, "motion": traj.t0_s - lead - self.dt,
              "audio": False}

        def goal():
            now = self.clock.now_s()
            song = 0.0
            if st["audio"] and st["fallback"] is None:
                song = self.audio.position_s()
                if song > st["last"]:
                    st["last"], st["moved"] = song, now
                elif now - st["moved"] > 0.5 and song < t_end:
                    # (clock time, song time) of the switch; a song that never started goes on from
                    # where the motion is (the pre-roll ran on meanwhile), not from its start
                    st["fallback"] = (now, max(song, st["motion"] + self.dt))
                    self._fault("audio_stalled", "the song clock stopped advancing; the dance goes on "
                                "clocked by the system clock")
            if st["fallback"] is not None:
                song = st["fallback"][1] + (now - st["fallback"][0])
            st["motion"] = motion = mc.step(song, self.tick_periods)
            return song, motion, sample_trajectory(traj, motion + lead)

        try:
            while True:
                if not st["audio"] and st["motion"] + self.dt >= traj.t0_s - 1e-9:
                    # the next tick is the song's start: start it on that tick's deadline
                    if self.next_deadline is not None:
                        self.clock.sleep_until(self.next_deadline)
                    self.audio.start()
                    st["audio"], st["moved"] = True, self.clock.now_s()
                self.tick(None, goal_fn=goal, phase=PHASE_DANCE, check_clamp=True)
                if st["motion"] >= t_end:              # the last pose is held to the song's end
                    break
        finally:
            self.audio.stop()

    def decelerate(self) -> None:
        """Bring every joint to rest within its acceleration limit (commands through the clamp)."""
        v = self.prev_v
        a = self.limits.max_acceleration_rad_s2
        self.prev_goal = None                 # the stop pose is a still goal, not the dance's motion
        stop_at = np.clip(self.prev + v * np.abs(v) / (2 * a), self.limits.min_rad, self.limits.max_rad)
        for _ in range(int(2 * self.rate_hz)):
            self.tick(stop_at, phase=PHASE_STOP, read=False)
            if np.max(np.abs(self.prev_v)) < 1e-3 and np.max(np.abs(self.prev - stop_at)) < 1e-6:
                break

    def finish(self, *, armed_watchdog: bool) -> str:
        """Apply the profile's on_stop policy after the motion has stopped; returns what was done."""
        p = self.profile
        alive = [i for i in self.bus.ids if i not in self.silent]
        if armed_watchdog:
            # first: a tripped watchdog refuses goals (the sit ramp would not move, then torque off
            # would drop the robot where it stands), and a held pose must not trip one later
            for i, m in self.bus.servos:
                if m.has_watchdog and i in alive:
                    try:
                        self.bus.write(i, "bus_watchdog", 0)
                    except ServoSilentError:
                        pass
        # torque off goes to the servos that stopped answering too (last, after the others: each
        # costs a timeout if it is really gone): one that only missed replies kept its torque on
        # while the rest of the robot went limp
        off = alive + sorted(self.silent)
        if p.on_stop == "sit":
            sit = dict(p.bus.sit_pose_rad)
            target = np.array([sit.get(j.name, p.stand_pose_rad[k]) for k, j in enumerate(p.joints)])
            self.ramp(np.clip(target, self.limits.min_rad, self.limits.max_rad), phase=PHASE_STOP)
            failed = self.bus.set_torque(False, off)
            return "sat down, torque off" + (f" (servos {failed} did not answer)" if failed else "")
        if p.on_stop == "torque_off":
            failed = self.bus.set_torque(False, off)
            return "torque off" + (f" (servos {failed} did not answer)" if failed else "")
        # a servo may have switched its own torque off (an X series servo does on overheating, overload
        # or electrical shock: its Shutdown register): "torque on" would say it holds (QA, session 13)
        limp = []
        for i in alive:
            try:
                if self.bus.read(i, "torque_enable") == 0:
                    limp.append(i)
            except PortLostError:
                raise                             # the stop's port loss (review: it was swallowed here)
            except HardwareError:
                pass
        if limp:
            names = ", ".join(f"{i} ({self.names[i]})" for i in limp)
            return (f"holding the last pose, torque on, except servo{'s' if len(limp) > 1 else ''} {names}: "
                    "torque off (switched off by the servo itself, e.g. on a hardware error)")
        return "holding the last pose, torque on"


@contextlib.contextmanager
def _collector_paused():
    """Pause Python's cyclic garbage collector while streaming: a collection in the hot
    loop is a multi-millisecond pause (a jitter spike). Reference counting still frees
    everything the loop allocates; the collector runs again right after."""
    was = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was:
            gc.enable()


def run_live(profile: RobotProfile, trajectory: JointTrajectory, *, bus: SdkBus, clock, audio,
             rate_hz: float | None = None, calibration_rad: dict[str, float] | None = None,
             log_path: str | Path | None = None, stop_flag=None, on_progress=None,
             realtime: bool = True) -> LiveResult:
    """The whole live path on an (unopened) ``bus``. Never raises for hardware faults once the
    servos are powered: returns a LiveResult with the exit code and one clear message.
    Setup problems before torque-on (missing IDs, bad models) raise HardwareError.

    ``realtime``: run the loop's thread under SCHED_FIFO where permitted (clock.realtime_priority;
    real clocks only, and only with 2+ CPUs: a spinning real-time thread on one CPU would starve
    the kernel's USB-serial work and delay the replies it waits for)."""
    return _run_live(profile, trajectory, bus=bus, clock=clock, audio=audio, rate_hz=rate_hz,
                     calibration_rad=calibration_rad, log_path=log_path, stop_flag=stop_flag,
                     on_progress=on_progress, realtime=realtime)


def _run_live(profile: RobotProfile, trajectory: JointTrajectory, *, bus: SdkBus, clock, audio,
              rate_hz: float | None, calibration_rad: dict[str, float] | None, log_path: str | Path | None,
              stop_flag, on_progress, realtime: bool) -> LiveResult:

    from robodance.hardware.clock import realtime_priority
    if tuple(trajectory.joint_names) != profile.joint_names:
        raise ProfileError(f"the trajectory's joints {trajectory.joint_names[:3]}... do not match robot "
                           f"{profile.name!r} ({profile.joint_names[:3]}...)")
    rate = float(rate_hz or profile.bus.rate_hz)
    if not 1.0 <= rate <= 1000.0:
        raise ProfileError(f"control rate {rate} Hz is outside 1-1000 Hz")
    say = on_progress or (lambda msg: log.info("%s", msg))
    jmap = JointMap.from_profile(profile, calibration_rad=calibration_rad)
    runlog = (RunLog(profile, rate_hz=rate, port=bus.port_name, baud=bus.baud, calibration_rad=calibration_rad)
              if log_path else None)
    result: LiveResult | None = None
    setup_error: BaseException | None = None
    run = None
    armed = 0                           # the watchdog timeout once armed, ms
    try:
        bus.open()                      # also loads the compiled stream kernels (stream_jit)
        safety_warm_up()                # and the clamp's: no compilation inside the loop
        check = verify_bus(bus, profile)
        if not check.ok:
            raise HardwareError(bus_check_message(check, profile, bus))
        warnings = []
        if check.unexpected:
            warnings.append(bus_check_message(BusCheck(check.expected, check.found, (), check.unexpected, ()),
                                              profile, bus))
        say(f"found {len(check.expected)} servos ({profile.name}) on {bus.port_name} at {bus.baud} baud")
        warnings += configure_for_streaming(bus, profile, rate_hz=rate)
        run = LiveRun(bus, profile, jmap, rate_hz=rate, clock=clock, audio=audio, runlog=runlog, stop_flag=stop_flag)
        run.warnings = warnings
        for w in warnings:
            say("warning: " + w)
        start = run.start_pose()
        if stop_flag is not None and stop_flag.is_set():            # Ctrl-C during the setup
            reason, what, code = _signal_stop(stop_flag)
            message = f"{what} before the robot moved (during the bus setup)"
            if runlog is not None:
                runlog.fault(t_s=run.now(), tick=0, kind=reason, message=message)
            result = LiveResult(exit_code=code, reason=reason, message=message, ticks=0,
                                dance_ticks=0, missed_deadlines=0, torque="untouched", t0_clock_s=run.t_run0,
                                warnings=tuple(warnings))
            return result
        run.torque_on_at(start)
        bus.set_stream_timeouts(True)
        say(f"ramping to the first pose, then dancing at {rate:g} Hz"
            + (f" (reading {run.group} of {run.n} servos per tick)" if run.group < run.n else "")
            + "; Ctrl-C stops the dance safely")
        reason, message, code, stop_sid = "completed", "dance completed", EXIT_OK, None
        sched = ""
        want_rt = realtime and not getattr(clock, "virtual", False) and (os.cpu_count() or 1) >= 2
        not_rt = "normal (not asked for)"
        if want_rt and is_pseudo_terminal(bus.port_name):
            want_rt, not_rt = False, "normal (a pseudo-terminal)"
            say(f"note: {bus.port_name} is a pseudo-terminal (an emulated bus): streaming at normal priority, "
                "since a real-time loop delays the kernel work that carries its replies")
        rt = realtime_priority(enabled=want_rt)
        try:
            with rt, _collector_paused():                 # the streaming loop only, not the setup
                sched = "SCHED_FIFO" if rt.active else (rt.reason if want_rt else not_rt)
                if want_rt:
                    log.info("real-time scheduling: %s", sched)
                    if not rt.active:
                        say(f"note: streaming without real-time priority ({rt.reason}); on a busy machine ticks "
                            "may jitter. Run as a user with an rtprio limit (see the README) for steadier timing")
                # armed last, right before the first command: anything slow before it (the
                # collector's full collection above takes ~80 ms after the pipeline) would trip a
                # 100 ms watchdog before the robot moved
                armed = watchdog_timeout_ms(bus, profile, rate_hz=rate)   # (set first: a partial arming
                on_wire_s = arm_watchdog(bus, armed)                       # is disarmed at the stop too)
                clock.sleep_until(clock.now_s() + on_wire_s)
                run.ramp(sample_trajectory(trajectory, trajectory.t0_s), phase=PHASE_RAMP)
                run.dance(trajectory)
        except _Stop as s:
            reason, message, code, stop_sid = s.reason, s.message, s.exit_code, s.servo_id
        except PortLostError as e:
            run.port_dead = True
            run._detected()
            reason, message, code = "port_lost", str(e), EXIT_HARDWARE
        except HardwareError as e:
            run._detected()
            reason, message, code = "hardware_error", str(e), EXIT_HARDWARE
        except KeyboardInterrupt:                        # no signal handler (not the main thread)
            run._detected()
            reason, message, code = _signal_stop(None)          # Ctrl-C, as the handler would say
        except Exception as e:                           # a bug must still end in the safe stop
            log.exception("internal error while streaming")
            run._detected()
            reason, message, code = "internal_error", f"internal error while streaming ({e!r}); please report it", 1
        torque = "unknown (port lost)"
        lost_in_stop = None
        if not run.port_dead:
            try:
                bus.recover()
                if reason != "completed":
                    run.decelerate()
                    if armed and reason in ("tracking_error", "clamp_bound"):
                        # servos frozen by their watchdog (a host stall) look jammed, or make the
                        # commands jump when the song clock ran on: say what happened first (not
                        # after other stops: the reads, one round trip each, could trip servos
                        # themselves on a slow adapter and take the blame)
                        tripped = tripped_watchdogs(bus)
                        if tripped:
                            reason, code = "watchdog_tripped", EXIT_HARDWARE
                            message = _watchdog_message(tripped, len(bus.servos), armed) + f" (then: {message})"
                torque = run.finish(armed_watchdog=bool(armed))
            except PortLostError as e:
                run.port_dead = True
                torque = "unknown (port lost during the stop)"
                message += f"; then {e}"
                lost_in_stop = (run.now(), run.tick_index, str(e))
                code = EXIT_HARDWARE          # whatever stopped the dance, the robot's state is now unknown
            except Exception as e:                       # never let the stop itself escape
                log.exception("error during the safe stop")
                torque = f"unknown (error during the stop: {e!r})"
        if reason != "completed" and runlog is not None:
            runlog.fault(t_s=run.detect_t if run.detect_t is not None else run.now(),
                         tick=run.detect_tick if run.detect_tick is not None else run.tick_index,
                         kind=reason, message=message, servo_id=stop_sid,
                         joint=run.names.get(stop_sid) if stop_sid is not None else None)
        if lost_in_stop is not None and runlog is not None:
            runlog.fault(t_s=lost_in_stop[0], tick=lost_in_stop[1], kind="port_lost",
                         message=f"during the stop: {lost_in_stop[2]}")
        if run.port_dead:
            torque = ("unknown: the port is gone; X-series servos stop on their bus watchdog "
                      f"within {armed} ms" if armed else "unknown: the port is gone; the servos keep their last goal")
        jit = _jitter(run.tick_starts, run.dt)
        lag = None
        # (only when every servo is read every tick: a round-robin read leaves stale positions)
        if runlog is not None and run.dance_ticks and run.group >= run.n:
            dance = np.asarray(runlog.rows_phase) == PHASE_DANCE
            lag, _ = servo_lag_s(np.asarray(runlog.rows_cmd)[dance], np.asarray(runlog.rows_present)[dance],
                                 rate_hz=run.rate_hz)
        result = LiveResult(exit_code=code, reason=reason, message=message, ticks=run.tick_index,
                            dance_ticks=run.dance_ticks, missed_deadlines=run.missed, stop_t_s=run.stop_t,
                            detect_t_s=run.detect_t, torque=torque, t0_clock_s=run.t_run0,
                            warnings=tuple(warnings), period_jitter_s=jit, health_polls=run.status_sent,
                            health_missed=run.status_missed, missed_replies=run.missed_replies,
                            realtime=sched, motion_clock=run.motion_clock.stats() if run.motion_clock else {},
                            servo_lag_s=lag)
        return result
    except BaseException as e:                   # recorded in the run log's summary, then on its way
        setup_error = e
        raise
    finally:
        try:
            bus.close()
        finally:
            if runlog is not None:
                if result is not None:
                    runlog.summary = {"exit_code": result.exit_code, "reason": result.reason,
                                      "message": result.message, "ticks": result.ticks,
                                      "dance_ticks": result.dance_ticks, "missed_deadlines": result.missed_deadlines,
                                      "stop_t_s": result.stop_t_s, "detect_t_s": result.detect_t_s,
                                      "torque": result.torque, "period_jitter_s": result.period_jitter_s,
                                      "t0_clock_s": result.t0_clock_s, "health_polls": result.health_polls,
                                      "health_missed": result.health_missed,
                                      "missed_replies": result.missed_replies, "realtime": result.realtime,
                                      "motion_clock": result.motion_clock, "servo_lag_s": result.servo_lag_s}
                else:
                    # the error itself (the summary said only "see the error")
                    why = (str(setup_error) or type(setup_error).__name__) if setup_error is not None else "unknown"
                    # the CLI's exit code for it: the error's own, 130 for Ctrl-C, 1 for a bug
                    code = getattr(setup_error, "exit_code", EXIT_SIGINT if isinstance(setup_error, KeyboardInterrupt)
                                   else 1)
                    runlog.summary = {"exit_code": code, "reason": "setup_failed",
                                      "message": f"the run ended before or while starting: {why}"}
                written = False
                try:
                    kept = backup_existing(log_path, link=True)   # an earlier run's log is the user's too
                    runlog.write(log_path)
                    written = True
                    if kept is not None:
                        say(f"the earlier run log {log_path} is kept as {kept}")
                except OSError as e:
                    say(f"warning: cannot write the run log {log_path}: {e}")
                if written and result is None:
                    say(f"run log: {log_path}")


def _jitter(starts: list[float], dt: float) -> dict:
    if len(starts) < 3:
        return {}
    d = np.abs(np.diff(np.asarray(starts)) - dt)
    return {"p50": float(np.percentile(d, 50)), "p99": float(np.percentile(d, 99)), "max": float(d.max())}
