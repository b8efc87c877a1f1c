"""An emulated servo bus that speaks the real wire protocols, below the unmodified SDKs.

One :class:`EmulatedBus` holds a set of servos (per-servo control-table memory,
goal-to-present motion at the servo's speed, torque enable, return delay, hardware
error bits, the X-series bus watchdog) and speaks exactly one protocol:

* Dynamixel Protocol 2.0: CRC-16/BUYPASS, byte stuffing in both directions (a
  receiver that meets an unstuffed ``FF FF FD`` inside a packet takes it for a new
  header and loses the packet, as the protocol implies), PING, broadcast PING, READ,
  WRITE, SYNC WRITE, SYNC READ, FAST SYNC READ, BULK READ, REBOOT, CLEAR;
* Dynamixel Protocol 1.0: checksum, PING, READ, WRITE, SYNC WRITE, BULK READ (MX);
* Feetech STS/SMS (little-endian) and SCS (big-endian): checksum, PING, READ,
  WRITE, SYNC WRITE, SYNC READ (STS).

Timing follows the wire: an instruction occupies the bus for 10 bits per byte at
the baud rate, each servo answers after its Return Delay Time (2 us/unit) and its
reply becomes readable when its last byte has arrived. :class:`EmulatedSerial` is a
pyserial-like object (``write``, ``read``, ``in_waiting``, ``reset_input_buffer``)
for in-process tests; :func:`serve_pty` serves the same bus on a pseudo-terminal.

Faults (:class:`Fault`, ``--fault SPEC``): dropped replies, corrupted checksums,
a silent servo, hardware alert bits, a port that vanishes, extra adapter latency.
Reference: servo-buses.md §3-§7. The design (register file + parser below the SDK)
follows the fake-port approach of huggingface/lerobot's tests; the code is our own.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Iterable

from robodance.errors import InputError
from robodance.hardware import tables
from robodance.hardware.clock import MonotonicClock, VirtualClock
from robodance.hardware.tables import DXL1, DXL2, STS, ServoModel

log = logging.getLogger(__name__)

# ---------------------------------------------------------------------------
# checksums


def _crc_table() -> list[int]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return table


_CRC_TABLE = _crc_table()


def crc16(data: bytes | bytearray | list[int]) -> int:
    """CRC-16/BUYPASS (poly 0x8005, init 0, no reflection), as Protocol 2.0 uses."""
    crc = 0
    t = _CRC_TABLE
    for b in data:
        crc = ((crc << 8) ^ t[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def checksum1(body: bytes | bytearray | list[int]) -> int:
    """Protocol 1.0 / Feetech checksum over ID..last parameter."""
    return (~sum(body)) & 0xFF


def stuff(body: bytes) -> bytes:
    """Protocol 2.0 byte stuffing of INST..params: FF FF FD -> FF FF FD FD."""
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def destuff(body: bytes) -> bytes:
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def p2_packet(servo_id: int, inst: int, params: bytes | list[int], *, stuffed: bool = True) -> bytes:
    """A complete Protocol 2.0 packet (instruction or status: ``inst`` 0x55 + ERR in params)."""
    body = bytes([inst]) + bytes(params)
    if stuffed:
        body = stuff(body)
    length = len(body) + 2
    pkt = b"\xff\xff\xfd\x00" + bytes([servo_id, length & 0xFF, length >> 8]) + body
    crc = crc16(pkt)
    return pkt + bytes([crc & 0xFF, crc >> 8])


def p1_packet(servo_id: int, inst_or_err: int, params: bytes | list[int]) -> bytes:
    """A complete Protocol 1.0 / Feetech packet."""
    body = bytes([servo_id, len(params) + 2, inst_or_err]) + bytes(params)
    return b"\xff\xff" + body + bytes([checksum1(body)])


# ---------------------------------------------------------------------------
# faults

_ERROR_NAMES = {"voltage": 0, "overheat": 2, "encoder": 3, "electrical": 4, "overload": 5}


@dataclass
class Fault:
    """One injected fault.

    kind: "drop" (no reply), "corrupt" (reply with a wrong checksum), "silent" (the servo
    ignores everything), "alert" (hardware error bits set), "vanish" (the port disappears:
    every read/write raises), "latency" (every reply ``latency_ms`` later), "junk" (junk
    bytes before each reply). ``servo_id`` None = every servo. Active once the emulator
    time reaches ``after_s`` (seconds since the bus was made) and it has seen
    ``after_writes`` SYNC WRITE packets; ``count`` limits how many replies it hits
    (None: no limit).
    """

    kind: str
    servo_id: int | None = None
    after_s: float = 0.0
    after_writes: int = 0
    count: int | None = None
    error: str = "overload"
    latency_ms: float = 0.0
    hits: int = 0
    fired_at_s: float | None = None     # emulator time of the first hit (for tests)

    KINDS = ("drop", "corrupt", "silent", "alert", "vanish", "latency", "junk")

    def __post_init__(self) -> None:
        if self.kind not in self.KINDS:
            raise InputError(f"unknown fault {self.kind!r}; faults: {', '.join(self.KINDS)}")
        if self.kind == "alert" and self.error not in _ERROR_NAMES:
            raise InputError(f"unknown hardware error {self.error!r}; one of {', '.join(_ERROR_NAMES)}")
        if not (math.isfinite(self.latency_ms) and self.latency_ms >= 0):
            raise InputError(f"fault {self.kind}: ms must be a finite number of milliseconds >= 0, "
                             f"found {self.latency_ms!r}")
        # values that would make the fault never fire, or be silently ignored
        if self.count is not None and self.count < 1:
            raise InputError(f"fault {self.kind}: count must be 1 or more (leave it out for no limit), found {self.count}")
        if not (math.isfinite(self.after_s) and self.after_s >= 0) or self.after_writes < 0:
            raise InputError(f"fault {self.kind}: after and after_writes must be >= 0")
        if self.kind == "vanish" and self.servo_id is not None:
            raise InputError("fault vanish: the whole port disappears; it takes no id")

    @classmethod
    def parse(cls, spec: str) -> list["Fault"]:
        """Parse ``KIND[:key=value,...]`` (several separated by ';'), e.g.
        ``silent:id=5,after=2.0``, ``drop:id=3,count=2,after_writes=150``,
        ``alert:id=4,error=overheat``, ``vanish:after=3``, ``latency:ms=40``."""
        out = []
        for part in filter(None, (p.strip() for p in spec.split(";"))):
            kind, _, rest = part.partition(":")
            kw: dict = {"kind": kind.strip()}
            for item in filter(None, (s.strip() for s in rest.split(","))):
                k, eq, v = item.partition("=")
                if not eq:
                    raise InputError(f"fault {part!r}: expected key=value, found {item!r}")
                k = k.strip()
                try:
                    if k == "id":
                        kw["servo_id"] = int(v)
                    elif k == "after":
                        kw["after_s"] = float(v)
                    elif k == "after_writes":
                        kw["after_writes"] = int(v)
                    elif k == "count":
                        kw["count"] = None if v in ("inf", "") else int(v)
                    elif k == "error":
                        kw["error"] = v.strip()
                    elif k == "ms":
                        kw["latency_ms"] = float(v)
                    else:
                        raise InputError(f"fault {part!r}: unknown key {k!r} (id, after, after_writes, count, error, ms)")
                except ValueError:
                    raise InputError(f"fault {part!r}: bad value for {k!r}: {v!r}") from None
            given = {k for k in kw if k != "kind"}
            misplaced = (({"error"} & given if kw["kind"] != "alert" else set())
                         | ({"latency_ms"} & given if kw["kind"] != "latency" else set())
                         | ({"count"} & given if kw["kind"] in ("latency", "vanish") else set()))
            if misplaced:
                names = {"error": "error", "latency_ms": "ms", "count": "count"}
                raise InputError(f"fault {part!r}: {', '.join(sorted(names[k] for k in misplaced))} does nothing for "
                                 f"{kw['kind']} (error is for alert, ms for latency, count for the others)")
            if kw["kind"] == "latency" and not kw.get("latency_ms"):
                raise InputError(f"fault {part!r}: latency needs ms=MILLISECONDS > 0")
            out.append(cls(**kw))
        return out


# ---------------------------------------------------------------------------
# one servo


class EmulatedServo:
    """Control-table memory and dynamics of one servo."""

    MEM_SIZE = 256

    def __init__(self, servo_id: int, model: ServoModel, *, present_ticks: int | None = None,
                 memory: dict[str, int] | None = None) -> None:
        self.id = servo_id
        self.model = model
        self.mem = bytearray(self.MEM_SIZE)
        for name, value in model.defaults.items():
            if model.has(name):
                self._set(name, value)
        self._set("id", servo_id)
        for name, value in (memory or {}).items():
            self._set(name, value)
        # hot-path register addresses and position codecs
        self._a_torque = model.reg("torque_enable").addr
        g, pr = model.reg("goal_position"), model.reg("present_position")
        self._g0, self._g1, self._p0, self._p1 = g.addr, g.addr + g.size, pr.addr, pr.addr + pr.size
        sp = model.reg(model.speed_register)
        self._s0, self._s1 = sp.addr, sp.addr + sp.size
        self._a_wd = model.reg("bus_watchdog").addr if model.has("bus_watchdog") else None
        self._a_moving = model.reg("moving").addr if model.has("moving") else None
        bo, size = model.byteorder, pr.size
        if model.position_encoding == "int32":
            self._dec = lambda b: int.from_bytes(b, bo, signed=True)
            self._enc = lambda v: v.to_bytes(size, bo, signed=True)
        elif model.position_encoding == "sm15":
            self._dec = lambda b: (lambda u: -(u & 0x7FFF) if u & 0x8000 else u)(int.from_bytes(b, bo))
            self._enc = lambda v: ((-v) | 0x8000 if v < 0 else v).to_bytes(size, bo)
        else:
            self._dec = lambda b: int.from_bytes(b, bo)
            self._enc = lambda v: min(max(v, 0), 0xFFFF).to_bytes(size, bo)
        self.present = float(model.center_tick if present_ticks is None else present_ticks)
        self._set_present()
        self._set("goal_position", int(round(self.present)))
        self.hw_error = 0                   # hardware error bits (X-series register 70 layout)
        self.last_update_s: float | None = None
        self.last_rx_s: float | None = None  # watchdog activity
        self.watchdog_tripped = False
        self.watchdog_trips = 0
        self.user_moved = False

    # memory helpers
    def _get(self, name: str, *, signed_kind: str | None = None) -> int:
        r = self.model.reg(name)
        return self.model.decode(self.mem[r.addr:r.addr + r.size], signed_kind=signed_kind)

    def _set(self, name: str, value: int, *, signed_kind: str | None = None) -> None:
        r = self.model.reg(name)
        self.mem[r.addr:r.addr + r.size] = bytes(self.model.encode(value, r.size, signed_kind=signed_kind))

    def get(self, name: str) -> int:
        sk = self.model.position_signed_kind if name in ("goal_position", "present_position") else None
        return self._get(name, signed_kind=sk)

    def _set_present(self) -> None:
        self.mem[self._p0:self._p1] = self._enc(int(round(self.present)))

    @property
    def torque(self) -> bool:
        return bool(self.mem[self._a_torque] & 1)

    def set_present_ticks(self, ticks: float) -> None:
        """Move the servo by hand (torque off), e.g. a user posing the robot."""
        self.present = float(ticks)
        self._set_present()
        self.user_moved = True

    def speed_ticks_s(self) -> float:
        m = self.model
        v = m.max_speed_rad_s
        units = int.from_bytes(self.mem[self._s0:self._s1], m.byteorder)
        if m.protocol == STS:
            units &= 0x7FFF
        if units:
            v = min(v, units * m.speed_unit_rad_s)
        return v * m.ticks_per_rad

    def update(self, t_s: float) -> None:
        """Advance the dynamics to time ``t_s``."""
        if self.last_update_s is None:
            self.last_update_s = t_s
            return
        dt = t_s - self.last_update_s
        self.last_update_s = t_s
        if dt <= 0:
            return
        torque = self.mem[self._a_torque] & 1
        if self._a_wd is not None and torque and not self.watchdog_tripped:
            wd = self.mem[self._a_wd]
            if 0 < wd <= 127 and self.last_rx_s is not None and t_s - self.last_rx_s > wd * 0.020:
                self.watchdog_tripped = True
                self.watchdog_trips += 1
                self.mem[self._a_wd] = 0xFF                          # -1
                self._set("profile_velocity", 0)
                self._set("profile_acceleration", 0)
                self._set("goal_position", int(round(self.present)), signed_kind="int")
                log.debug("servo %d: bus watchdog tripped", self.id)
        if not torque or self.watchdog_tripped:
            self._set_moving(False)
            return
        goal = self._dec(self.mem[self._g0:self._g1])
        err = goal - self.present
        if err == 0:
            self._set_moving(False)
            return
        step = self.speed_ticks_s() * dt
        if abs(err) <= step:
            self.present = float(goal)
        else:
            self.present += math.copysign(step, err)
        self._set_present()
        self._set_moving(abs(goal - self.present) > 0.5)

    def _set_moving(self, moving: bool) -> None:
        if self._a_moving is not None:
            self.mem[self._a_moving] = int(moving)

    def raise_error(self, bit: int) -> None:
        """Set a hardware error (X register-70 bit numbering); X series obey Shutdown (63)."""
        self.hw_error |= 1 << bit
        m = self.model
        if m.protocol == DXL2:
            self.mem[m.reg("hardware_error_status").addr] = self.hw_error
            if self.mem[m.reg("shutdown").addr] & self.hw_error:
                self.mem[m.reg("torque_enable").addr] = 0
        elif m.protocol == DXL1:
            if self.mem[m.reg("shutdown").addr] & self._p1_flags():
                self.mem[m.reg("torque_enable").addr] = 0
        elif m.has("status"):
            self.mem[m.reg("status").addr] = self._feetech_flags()

    def _p1_flags(self) -> int:
        # X bit -> P1 flag: voltage 0->1, overheat 2->4, overload 5->32, others -> overload
        f = 0
        if self.hw_error & 1:
            f |= 0x01
        if self.hw_error & 4:
            f |= 0x04
        if self.hw_error & (0x20 | 0x08 | 0x10):
            f |= 0x20
        return f

    def _feetech_flags(self) -> int:
        f = 0
        if self.hw_error & 1:
            f |= 0x01
        if self.hw_error & 4:
            f |= 0x04
        if self.hw_error & 0x10:
            f |= 0x08
        if self.hw_error & 0x08:
            f |= 0x02
        if self.hw_error & 0x20:
            f |= 0x20
        return f

    def status_error(self) -> int:
        """Error byte of a status packet (hardware part)."""
        p = self.model.protocol
        if p == DXL2:
            return tables.DXL2_ALERT if self.hw_error else 0
        if p == DXL1:
            return self._p1_flags()
        return self._feetech_flags()

    # access
    def read(self, addr: int, length: int) -> bytes:
        return bytes(self.mem[addr:addr + length])

    def write(self, addr: int, data: bytes, t_s: float) -> int:
        """Apply a write; returns a Protocol 2.0 error number (0 ok, 4 range, 6 limit, 7 access)."""
        m = self.model
        end = addr + len(data)
        if end > self.MEM_SIZE:
            return 7
        g0, g1 = self._g0, self._g1
        touches_goal = addr <= g0 < end
        if m.protocol == DXL2:
            if addr < m.eeprom_end and self.torque:
                return 7                     # EEPROM needs torque off
            wd = self._a_wd
            if addr <= wd < end and data[wd - addr] == 0:
                self.watchdog_tripped = False
                self.last_rx_s = t_s
            if addr <= 112 < end and end >= 116:      # Profile Velocity <= Velocity Limit
                pv = int.from_bytes(data[112 - addr:116 - addr], "little")
                vl = int.from_bytes(self.mem[44:48], "little")
                if not self.mem[10] & 0x04 and vl and pv > vl:
                    return 6
            if touches_goal:
                if self.watchdog_tripped:
                    return 4                 # Data Range Error while the watchdog is tripped
                if end < g1:
                    return 5
                goal = self._dec(data[g0 - addr:g1 - addr])
                if self.mem[11] == 3:        # position mode: Min/Max Position Limit (52 / 48)
                    lo = int.from_bytes(self.mem[52:56], "little", signed=True)
                    hi = int.from_bytes(self.mem[48:52], "little", signed=True)
                    if not lo <= goal <= hi:
                        return 6
        elif touches_goal and end >= g1:
            goal = self._dec(data[g0 - addr:g1 - addr])
            lo, hi = self._get("min_position_limit"), self._get("max_position_limit")
            if (lo or hi) and not lo <= goal <= hi:
                return 6                     # P1: angle limit error; Feetech: ignored
        self.mem[addr:end] = data
        te = m.reg("torque_enable").addr
        if addr <= te < end:
            on = data[te - addr] & 1
            if on and self.hw_error and m.protocol == DXL2:
                self.mem[te] = 0             # X series refuse torque until rebooted
                return 7
            if on:
                self.user_moved = False
                self.last_rx_s = t_s
        return 0

    def reboot(self) -> None:
        m = self.model
        self.hw_error = 0
        self.mem[m.reg("torque_enable").addr] = 0
        if m.protocol == DXL2:
            self.mem[m.reg("hardware_error_status").addr] = 0
            self.mem[m.reg("bus_watchdog").addr] = 0
        self.watchdog_tripped = False


# ---------------------------------------------------------------------------
# the bus


@dataclass
class _Pending:
    t_avail_s: float
    data: bytes


class EmulatedBus:
    """A set of servos on one wire speaking ``protocol`` (tables.DXL2/DXL1/STS/SCS)."""

    def __init__(self, protocol: str, servos: Iterable[EmulatedServo], *, baud: int = 1_000_000,
                 clock=None, faults: Iterable[Fault] = ()) -> None:
        self.protocol = protocol
        self.servos: dict[int, EmulatedServo] = {}
        for s in servos:
            if s.model.protocol != protocol:
                raise InputError(f"servo {s.id} ({s.model.name}) does not speak {protocol}")
            if s.id in self.servos:
                raise InputError(f"duplicate emulated servo id {s.id}")
            self.servos[s.id] = s
        self.baud = int(baud)
        self.clock = clock if clock is not None else MonotonicClock()
        self.t0_s = self.clock.now_s()
        self.faults: list[Fault] = list(faults)
        self.rx = bytearray()               # bytes received, not yet parsed
        self.out: list[_Pending] = []        # replies on their way to the host
        self.bus_free_s = self.t0_s
        self.sync_writes = 0
        self.packets_in = 0
        self.packets_lost = 0
        self.vanished = False
        self.instruction_log: list[tuple[float, int, int]] = []   # (t, id, inst) for tests

    # --- construction helpers
    @classmethod
    def from_profile(cls, profile, *, clock=None, baud: int | None = None, faults: Iterable[Fault] = (),
                     pose_rad=None, calibration_rad: dict[str, float] | None = None) -> "EmulatedBus":
        """Servos of ``profile`` with the present position at ``pose_rad`` (joint angles,
        default the stand pose), before any calibration offset is applied by the user."""
        from robodance.hardware.joint_map import JointMap

        jm = JointMap.from_profile(profile, calibration_rad=calibration_rad)
        pose = profile.stand_pose_rad if pose_rad is None else pose_rad
        ticks = jm.to_ticks(pose)
        servos = [EmulatedServo(j.servo_id, m, present_ticks=int(t)) for j, m, t in zip(profile.joints, jm.models, ticks)]
        proto = tables.protocol_of(profile.bus.kind, profile.bus.protocol)
        faults = tuple(faults)
        ids = {j.servo_id for j in profile.joints}
        for f in faults:
            if f.servo_id is not None and f.servo_id not in ids:
                # a fault on a servo the robot does not have would silently never fire
                raise InputError(f"fault {f.kind}:id={f.servo_id}: robot {profile.name!r} has no servo "
                                 f"{f.servo_id} (its ids: {', '.join(map(str, sorted(ids)))})")
        return cls(proto, servos, baud=baud or profile.bus.baud, clock=clock, faults=faults)

    def servo(self, servo_id: int) -> EmulatedServo:
        return self.servos[servo_id]

    def byte_time_s(self, n: int) -> float:
        return n * 10.0 / self.baud

    # --- faults
    def _fault(self, kind: str, servo_id: int | None, *, consume: bool = True) -> Fault | None:
        if not self.faults:
            return None
        now = self.clock.now_s() - self.t0_s
        for f in self.faults:
            if f.kind != kind:
                continue
            if f.servo_id is not None and servo_id is not None and f.servo_id != servo_id:
                continue
            if now < f.after_s or self.sync_writes < f.after_writes:
                continue
            if f.count is not None and f.hits >= f.count:
                continue
            if consume:
                f.hits += 1
                if f.fired_at_s is None:
                    f.fired_at_s = now
            return f
        return None

    def _apply_alerts(self) -> None:
        if not self.faults:
            return
        for f in self.faults:
            if f.kind == "alert" and f.hits == 0:
                now = self.clock.now_s() - self.t0_s
                if now >= f.after_s and self.sync_writes >= f.after_writes:
                    f.hits = 1
                    f.fired_at_s = now
                    for s in self.servos.values():
                        if f.servo_id is None or s.id == f.servo_id:
                            s.raise_error(_ERROR_NAMES[f.error])

    def check_vanished(self) -> bool:
        if not self.vanished and self.faults and self._fault("vanish", None) is not None:
            self.vanished = True
        return self.vanished

    # --- host side
    def host_write(self, data: bytes) -> None:
        t = self.clock.now_s()
        start = max(t, self.bus_free_s)
        self.bus_free_s = start + self.byte_time_s(len(data))
        self.rx += data
        self._parse(self.bus_free_s)

    def host_read(self, n: int) -> bytes:
        now = self.clock.now_s()
        out = bytearray()
        while self.out and self.out[0].t_avail_s <= now and len(out) < n:
            p = self.out[0]
            take = n - len(out)
            out += p.data[:take]
            if take >= len(p.data):
                self.out.pop(0)
            else:
                p.data = p.data[take:]
        return bytes(out)

    def available(self) -> int:
        now = self.clock.now_s()
        return sum(len(p.data) for p in self.out if p.t_avail_s <= now)

    def next_available_s(self) -> float | None:
        return self.out[0].t_avail_s if self.out else None

    def discard_available(self) -> None:
        now = self.clock.now_s()
        self.out = [p for p in self.out if p.t_avail_s > now]

    # --- reply scheduling
    def _reply(self, servo: EmulatedServo, packet: bytes, t_start_s: float) -> float:
        """Queue ``packet`` from ``servo`` after its return delay; returns when the bus is free again."""
        rdt = servo.mem[servo.model.reg("return_delay").addr] * 2e-6
        lat = 0.0
        f = self._fault("latency", servo.id, consume=False)
        if f is not None:
            lat = f.latency_ms * 1e-3
        start = t_start_s + rdt
        end = start + self.byte_time_s(len(packet))
        if self._fault("drop", servo.id) is not None:
            return end
        if self._fault("corrupt", servo.id) is not None:
            packet = packet[:-1] + bytes([packet[-1] ^ 0x5A])
        if self._fault("junk", servo.id) is not None:
            packet = b"\x00\xfe\x13" + packet
        item = _Pending(end + lat, packet)
        if not self.out or self.out[-1].t_avail_s <= item.t_avail_s:
            self.out.append(item)
        else:
            self.out.append(item)
            self.out.sort(key=lambda p: p.t_avail_s)
        self.bus_free_s = max(self.bus_free_s, end)
        return end

    def _silent(self, servo_id: int) -> bool:
        return self._fault("silent", servo_id) is not None

    # --- parsing
    def _parse(self, t_end_s: float) -> None:
        while True:
            if self.protocol == DXL2:
                pkt = self._take_p2()
            else:
                pkt = self._take_p1()
            if pkt is None:
                return
            self.packets_in += 1
            servo_id, inst, params = pkt
            self.instruction_log.append((t_end_s, servo_id, inst))
            self._apply_alerts()
            for s in self.servos.values():
                s.update(t_end_s)
            if self.protocol == DXL2:
                self._handle_p2(servo_id, inst, params, t_end_s)
            else:
                self._handle_p1(servo_id, inst, params, t_end_s)

    def _take_p2(self):
        buf = self.rx
        while True:
            i = buf.find(b"\xff\xff\xfd\x00")
            if i < 0:
                # keep a possible partial header
                del buf[:max(0, len(buf) - 3)]
                return None
            if i:
                del buf[:i]
            if len(buf) < 7:
                return None
            length = buf[5] | (buf[6] << 8)
            total = 7 + length
            # an unstuffed FF FF FD inside the packet is a new header to a real receiver
            j = buf.find(b"\xff\xff\xfd", 4, max(4, min(total, len(buf)) - 2))
            while j >= 0 and j + 3 < len(buf) and buf[j + 3] == 0xFD:
                j = buf.find(b"\xff\xff\xfd", j + 4, max(4, min(total, len(buf)) - 2))
            if j >= 0 and (j + 3 < len(buf)):
                self.packets_lost += 1
                del buf[:j]
                continue
            if len(buf) < total:
                return None
            pkt = bytes(buf[:total])
            del buf[:total]
            if length < 3 or crc16(pkt[:-2]) != (pkt[-2] | (pkt[-1] << 8)):
                self.packets_lost += 1
                continue
            body = destuff(pkt[7:-2])
            return pkt[4], body[0], body[1:]

    def _take_p1(self):
        buf = self.rx
        while True:
            i = buf.find(b"\xff\xff")
            if i < 0:
                del buf[:max(0, len(buf) - 1)]
                return None
            if i:
                del buf[:i]
            if len(buf) < 4:
                return None
            if buf[2] == 0xFF:               # FF FF FF ...: skip one byte
                del buf[:1]
                continue
            length = buf[3]
            total = 4 + length
            if len(buf) < total:
                return None
            pkt = bytes(buf[:total])
            del buf[:total]
            if length < 2 or checksum1(pkt[2:-1]) != pkt[-1]:
                self.packets_lost += 1
                continue
            return pkt[2], pkt[4], pkt[5:-1]

    # --- Protocol 2.0
    def _status2(self, servo: EmulatedServo, err: int, params: bytes = b"") -> bytes:
        return p2_packet(servo.id, 0x55, bytes([err | servo.status_error()]) + params)

    def _targets(self, servo_id: int) -> list[EmulatedServo]:
        if servo_id == 0xFE:
            return [self.servos[k] for k in sorted(self.servos)]
        s = self.servos.get(servo_id)
        return [s] if s is not None else []

    def _handle_p2(self, servo_id: int, inst: int, params: bytes, t: float) -> None:
        bcast = servo_id == 0xFE
        if inst in (0x83, 0x82, 0x8A, 0x92, 0x93):
            self._group_p2(inst, params, t)
            return
        cursor = t
        for s in self._targets(servo_id):
            if self._silent(s.id):
                continue
            s.last_rx_s = t
            srl = s.mem[s.model.reg("status_return_level").addr]
            reply: bytes | None = None
            if inst == 0x01:                       # PING (broadcast ping: everyone answers)
                m = s.model
                reply = self._status2(s, 0, bytes([m.model_number & 0xFF, m.model_number >> 8, s.mem[6]]))
            elif inst == 0x02:                     # READ
                if len(params) != 4:
                    reply = self._status2(s, 5)
                else:
                    addr, n = params[0] | params[1] << 8, params[2] | params[3] << 8
                    reply = self._status2(s, 0, s.read(addr, n)) if srl >= 1 else None
            elif inst == 0x03:                     # WRITE
                if len(params) < 3:
                    err = 5
                else:
                    err = s.write(params[0] | params[1] << 8, params[2:], t)
                reply = self._status2(s, err) if srl >= 2 else None
            elif inst == 0x08:                     # REBOOT
                s.reboot()
                reply = self._status2(s, 0)
            elif inst == 0x10:                     # CLEAR
                reply = self._status2(s, 0)
            else:
                reply = self._status2(s, 2)        # instruction error
            if reply is not None and (not bcast or inst == 0x01):
                cursor = self._reply(s, reply, cursor)

    def _group_p2(self, inst: int, params: bytes, t: float) -> None:
        if inst in (0x83, 0x82, 0x8A):
            if len(params) < 4:
                return
            addr, n = params[0] | params[1] << 8, params[2] | params[3] << 8
            rest = params[4:]
        if inst == 0x83:                           # SYNC WRITE
            self.sync_writes += 1
            for k in range(0, len(rest) - n, n + 1):
                s = self.servos.get(rest[k])
                if s is not None and not self._silent(s.id):
                    s.last_rx_s = t
                    s.write(addr, rest[k + 1:k + 1 + n], t)
            self._apply_alerts()
            return
        if inst == 0x82:                           # SYNC READ: each in list order
            cursor = t
            for sid in rest:
                s = self.servos.get(sid)
                if s is None or self._silent(sid):
                    continue
                s.last_rx_s = t
                cursor = self._reply(s, self._status2(s, 0, s.read(addr, n)), cursor)
            return
        if inst == 0x8A:                           # FAST SYNC READ: one packet, never stuffed
            blocks = bytearray()
            first = None
            for sid in rest:
                s = self.servos.get(sid)
                if s is None or self._silent(sid):
                    return                         # the chain breaks: no valid packet
                s.last_rx_s = t
                first = first or s
                blocks += bytes([s.status_error(), sid]) + s.read(addr, n) + b"\x00\x00"
            if first is None:
                return
            length = 1 + len(blocks)            # INST + blocks (the last block's CRC is the packet CRC)
            pkt = bytearray(b"\xff\xff\xfd\x00\xfe") + bytes([length & 0xFF, length >> 8, 0x55]) + blocks
            # fill each block's CRC with the running CRC; the last one is the packet CRC
            pos = 8
            for _ in rest:
                pos += 2 + n
                c = crc16(pkt[:pos])
                pkt[pos:pos + 2] = bytes([c & 0xFF, c >> 8])
                pos += 2
            self._reply(first, bytes(pkt), t)
            return
        if inst == 0x92:                           # BULK READ
            cursor = t
            for k in range(0, len(params) - 4, 5):
                sid = params[k]
                addr, n = params[k + 1] | params[k + 2] << 8, params[k + 3] | params[k + 4] << 8
                s = self.servos.get(sid)
                if s is None or self._silent(sid):
                    continue
                s.last_rx_s = t
                cursor = self._reply(s, self._status2(s, 0, s.read(addr, n)), cursor)
            return
        if inst == 0x93:                           # BULK WRITE
            k = 0
            while k + 5 <= len(params):
                sid = params[k]
                addr, n = params[k + 1] | params[k + 2] << 8, params[k + 3] | params[k + 4] << 8
                s = self.servos.get(sid)
                if s is not None and not self._silent(sid):
                    s.write(addr, params[k + 5:k + 5 + n], t)
                k += 5 + n

    # --- Protocol 1.0 and Feetech
    def _status1(self, servo: EmulatedServo, err: int, params: bytes = b"") -> bytes:
        return p1_packet(servo.id, (err | servo.status_error()) & 0x7F, params)

    def _handle_p1(self, servo_id: int, inst: int, params: bytes, t: float) -> None:
        if inst == 0x83:                            # SYNC WRITE
            if len(params) < 2:
                return
            addr, n = params[0], params[1]
            rest = params[2:]
            self.sync_writes += 1
            for k in range(0, len(rest) - n, n + 1):
                s = self.servos.get(rest[k])
                if s is not None and not self._silent(s.id):
                    s.last_rx_s = t
                    s.write(addr, rest[k + 1:k + 1 + n], t)
            self._apply_alerts()
            return
        if inst == 0x82 and self.protocol == STS:   # SYNC READ (STS only)
            if len(params) < 2:
                return
            addr, n = params[0], params[1]
            cursor = t
            for sid in params[2:]:
                s = self.servos.get(sid)
                if s is None or self._silent(sid):
                    continue
                cursor = self._reply(s, self._status1(s, 0, s.read(addr, n)), cursor)
            return
        if inst == 0x92 and self.protocol == DXL1:  # BULK READ (MX): 00 [LEN ID ADDR]...
            cursor = t
            for k in range(1, len(params) - 2, 3):
                n, sid, addr = params[k], params[k + 1], params[k + 2]
                s = self.servos.get(sid)
                if s is None or self._silent(sid) or s.model.name == "AX-12A":
                    continue
                cursor = self._reply(s, self._status1(s, 0, s.read(addr, n)), cursor)
            return
        bcast = servo_id == 0xFE
        cursor = t
        for s in self._targets(servo_id):
            if self._silent(s.id):
                continue
            s.last_rx_s = t
            srl_reg = "status_return_level"
            srl = s.mem[s.model.reg(srl_reg).addr] if s.model.has(srl_reg) else 2
            if self.protocol == STS:
                srl = 2 if srl >= 1 else 0           # STS: 0 = reply to read/ping only, 1 = all
            reply = None
            if inst == 0x01:
                reply = self._status1(s, 0)
            elif inst == 0x02:
                if len(params) != 2:
                    reply = self._status1(s, 0x40)
                else:
                    reply = self._status1(s, 0, s.read(params[0], params[1]))
            elif inst == 0x03:
                err = s.write(params[0], params[1:], t) if params else 5
                flag = 0x02 if err == 6 and self.protocol == DXL1 else (0x08 if err else 0)
                if err == 6 and self.protocol != DXL1:
                    flag = 0
                reply = self._status1(s, flag) if srl >= 2 else None
            else:
                reply = self._status1(s, 0x40)       # instruction error
            if reply is not None and not bcast:
                cursor = self._reply(s, reply, cursor)


# ---------------------------------------------------------------------------
# pyserial-like port


class EmulatedSerial:
    """In-process serial port in front of an :class:`EmulatedBus` (what PortHandler.ser needs).

    With a VirtualClock, a read that finds nothing lets ``poll_step_s`` of virtual time
    pass (or up to the next reply), so the SDKs' busy-wait loops end quickly.
    """

    def __init__(self, bus: EmulatedBus, *, port: str = "emulated", poll_step_s: float = 50e-6) -> None:
        self.bus = bus
        self.port = port
        self.baudrate = bus.baud
        self.timeout = 0
        self.is_open = True
        self.poll_step_s = poll_step_s
        self.bytes_written = 0
        self.tx_log: list[bytes] = []        # every write, as sent (bounded; for tests)

    def _check(self) -> None:
        import serial

        if self.bus.check_vanished():
            self.is_open = False
            raise serial.SerialException(f"device reports readiness to read but returned no data "
                                         f"(device disconnected or multiple access on port?) [{self.port}]")
        if not self.is_open:
            raise serial.SerialException("Attempting to use a port that is not open")

    def write(self, data) -> int:
        self._check()
        data = bytes(data)
        if int(self.baudrate) != self.bus.baud:
            # servos at another baud hear only garbage and answer nothing, as on a real bus
            self.bytes_written += len(data)
            return len(data)
        self.bus.host_write(data)
        self.bytes_written += len(data)
        if len(self.tx_log) < 10000:
            self.tx_log.append(data)
        return len(data)

    def read(self, size: int = 1) -> bytes:
        self._check()
        out = self.bus.host_read(size)
        if not out:
            clock = self.bus.clock
            nxt = self.bus.next_available_s()
            step = self.poll_step_s
            if nxt is not None:
                step = min(step, max(0.0, nxt - clock.now_s()))
            clock.idle(step if step > 0 else self.poll_step_s)
        return out

    @property
    def in_waiting(self) -> int:
        self._check()
        return self.bus.available()

    def reset_input_buffer(self) -> None:
        self._check()
        self.bus.discard_available()

    def flush(self) -> None:
        self._check()

    def close(self) -> None:
        self.is_open = False


# ---------------------------------------------------------------------------
# pseudo-terminal server


def _pty_baud(fd: int) -> int | None:
    """The baud rate the host set on the pseudo-terminal (master and slave share one termios),
    None when it is not a standard rate termios names (pyserial sets others with termios2)."""
    import termios

    global _TERMIOS_RATES
    if _TERMIOS_RATES is None:
        _TERMIOS_RATES = {getattr(termios, n): int(n[1:]) for n in dir(termios) if n[:1] == "B" and n[1:].isdigit()}
    try:
        speed = termios.tcgetattr(fd)[5]
    except termios.error:
        return None
    return _TERMIOS_RATES.get(speed) or None


_TERMIOS_RATES: dict[int, int] | None = None


def serve_pty(bus: EmulatedBus, *, on_ready=None, stop=None) -> None:
    """Serve ``bus`` on a new pseudo-terminal until ``stop()`` is true or the port vanishes.

    ``on_ready(path)`` is called with the slave device path (what a user passes as
    --port). Replies are written when their wire time has come.
    """
    import os
    import select
    import termios
    import tty

    master, slave = os.openpty()
    tty.setraw(slave)
    attrs = termios.tcgetattr(slave)
    attrs[3] &= ~termios.ECHO
    termios.tcsetattr(slave, termios.TCSANOW, attrs)
    path = os.ttyname(slave)
    if on_ready is not None:
        on_ready(path)
    try:
        while stop is None or not stop():
            if bus.check_vanished():
                log.info("emulated port vanished (fault)")
                return
            nxt = bus.next_available_s()
            now = bus.clock.now_s()
            wait = 0.05 if nxt is None else max(0.0, min(0.05, nxt - now))
            r, _, _ = select.select([master], [], [], wait)
            if r:
                try:
                    data = os.read(master, 4096)
                except OSError:
                    data = b""
                if data and _pty_baud(slave) in (None, bus.baud):
                    bus.host_write(data)          # at another baud the servos hear only garbage
            out = bus.host_read(1 << 16)
            if out:
                os.write(master, out)
    finally:
        os.close(master)
        os.close(slave)


def emulated_profile_bus(profile, *, clock=None, faults: Iterable[Fault] = (), **kw) -> tuple[EmulatedBus, EmulatedSerial]:
    """Convenience: an emulated bus for ``profile`` and its serial-port object."""
    bus = EmulatedBus.from_profile(profile, clock=clock if clock is not None else VirtualClock(), faults=faults, **kw)
    return bus, EmulatedSerial(bus)

