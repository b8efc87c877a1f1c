"""The servo-bus interface, in SI units, and the SDK-backed base both drivers share.

A bus is opened for the servos of one robot (``servos``: (id, ServoModel) pairs in
the profile's joint order); positions cross the interface as *servo angles in
radians* (0 = the servo's centre tick), arrays (n,) float64 in that order. Ticks and
raw bytes stay inside the drivers (dynamixel.py, feetech.py).

Calls (all raise HardwareError subclasses, never SDK result codes):

* ``open()``, ``close()``
* ``ping(id) -> ServoInfo | None``, ``scan(ids) -> {id: ServoInfo}``
* ``read_positions_rad() -> PositionReadout`` (blocking, every servo)
* ``write_goals_rad(servo_rad)`` (ONE sync write of every goal, no reply)
* ``set_torque(on)``, ``read_status(id) -> HardwareStatus``
* streaming: ``request_positions(indices)`` then, one tick later,
  ``collect_positions() -> PositionReadout`` — the request goes out after the goal
  write and the replies arrive while the loop sleeps, so a read never blocks the
  loop, and a missing reply costs nothing (servo-buses.md §5.3).
"""

from __future__ import annotations

import logging
import os
import stat
from dataclasses import dataclass, field
from typing import Iterable, Sequence

import numpy as np

from robodance.errors import HardwareError, InputError
from robodance.hardware import sdk_fixes, tables
from robodance.hardware.tables import ServoModel

log = logging.getLogger(__name__)

try:                                         # a vanished tty raises termios.error, not an OSError
    import termios

    PORT_ERRORS: tuple[type[BaseException], ...] = (OSError, termios.error)
except ImportError:                          # Windows
    PORT_ERRORS = (OSError,)


def _crc16_table() -> tuple[int, ...]:
    """Table of the Protocol 2.0 CRC-16 (poly 0x8005, MSB first, init 0), as the SDK's updateCRC."""
    out = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x8005) & 0xFFFF if c & 0x8000 else (c << 1) & 0xFFFF
        out.append(c)
    return tuple(out)


_CRC16 = _crc16_table()


def crc16(data, end: int | None = None) -> int:
    """Protocol 2.0 CRC of ``data[:end]`` (same value as the SDK's ``updateCRC(0, data, end)``)."""
    crc, tab = 0, _CRC16
    for b in (data if end is None else data[:end]):
        crc = ((crc << 8) & 0xFFFF) ^ tab[(crc >> 8) ^ b]
    return crc


def crc16_position_table(n_bytes: int) -> np.ndarray:
    """(n_bytes, 256) uint16: entry [i, b] is the CRC of an ``n_bytes`` message that is all
    zeros but byte ``b`` at position ``i``.

    The Protocol 2.0 CRC starts from 0 and is linear over GF(2) (crc(x ^ y) = crc(x) ^ crc(y)
    for messages of one length), so the CRC of any ``n_bytes`` message is the XOR of one
    entry per byte: two numpy operations for a whole packet, or for many packets at once,
    instead of a Python loop over every byte (the stream loop checks 20 replies per tick).
    """
    tab = np.array(_CRC16, dtype=np.uint32)
    out = np.zeros((n_bytes, 256), dtype=np.uint16)
    v = tab.copy()                           # CRC after byte b, then k zero bytes (k = 0 here)
    for i in range(n_bytes - 1, -1, -1):
        out[i] = v
        v = ((v << 8) & 0xFFFF) ^ tab[v >> 8]
    return out


def crc16_rows(rows: np.ndarray, table: np.ndarray) -> np.ndarray:
    """(k,) CRCs of the k messages in ``rows`` ((k, m) uint8) with ``table`` = crc16_position_table(m)."""
    return np.bitwise_xor.reduce(table[_arange(rows.shape[1]), rows], axis=1)


_ARANGE = np.arange(512)


def _arange(n: int) -> np.ndarray:
    return _ARANGE[:n] if n <= len(_ARANGE) else np.arange(n)


# Dynamixel Protocol 1.0 and Feetech share one packet format: FF FF ID LEN INST/ERR params
# checksum, the checksum being ~(sum of the bytes from ID on) & 0xFF.

def with_checksum(body: bytes) -> bytes:
    """``body`` (FF FF ID ...) with its checksum appended."""
    return body + bytes(((~sum(body, -0x1FE)) & 0xFF,))


def checksum_read_packet(servo_id: int, addr: int, size: int) -> bytes:
    """A read instruction as the SDKs' readTx sends it: FF FF ID 04 02 addr size checksum."""
    return with_checksum(bytes([0xFF, 0xFF, servo_id, 4, 0x02, addr, size]))


def checksum_reply_ok(pkt: bytes, size: int) -> bool:
    """``pkt`` is a clean status packet of a ``size``-byte read: header, length, checksum."""
    return pkt[0] == 0xFF and pkt[1] == 0xFF and pkt[3] == size + 2 and (~sum(pkt[2:-1])) & 0xFF == pkt[-1]


def checksum_replies_ok(rows: np.ndarray, size: int) -> np.ndarray:
    """(k,) bool: :func:`checksum_reply_ok` of each row of ``rows`` ((k, L) uint8), vectorised."""
    L = rows.shape[1]
    chk = (~rows[:, 2:L - 1].sum(axis=1, dtype=np.int64)) & 0xFF
    return (rows[:, 0] == 0xFF) & (rows[:, 1] == 0xFF) & (rows[:, 3] == size + 2) & (chk == rows[:, L - 1])


class PortLostError(HardwareError):
    """The serial port failed or disappeared."""


def check_port_exists(port_name: str) -> None:
    """Raise PortLostError (exit 3) for a port path that does not exist (an adapter unplugged, or
    a typo), saying which serial ports there are; ``play`` asks before the pipeline runs."""
    if os.path.isabs(port_name) and not os.path.exists(port_name):
        raise PortLostError(f"{port_name} does not exist: is the robot's USB adapter plugged in? {_present_ports()}")
    check_is_serial_device(port_name)


def check_is_serial_device(port_name: str) -> None:
    """Raise InputError for a port path that is a file or a folder (QA: play ran the whole pipeline
    before saying so)."""
    if os.path.exists(port_name) and not stat.S_ISCHR(os.stat(port_name).st_mode):
        # pyserial's error would be an ioctl failure, with cable advice
        raise InputError(f"{port_name} is not a serial port (not a character device); give the robot's "
                         "adapter, e.g. /dev/ttyUSB0 (see 'ls /dev/serial/by-id/')")


def _present_ports() -> str:
    """The serial ports pyserial sees, for a message about a port that is not there."""
    try:
        from serial.tools import list_ports

        found = sorted(p.device for p in list_ports.comports())
    except Exception:  # listing is advice only; never let it hide the real error
        return "(could not list the serial ports)"
    if not found:
        return "No serial port is present."
    return "Serial ports present: " + ", ".join(found) + "."


class ServoSilentError(HardwareError):
    """A servo stopped answering."""


class ServoFaultError(HardwareError):
    """A servo reported a hardware error (overload, overheat, voltage, ...)."""


@dataclass(frozen=True)
class ServoInfo:
    servo_id: int
    model_number: int
    model_name: str | None          # None: a model number robodance does not know


@dataclass(frozen=True)
class HardwareStatus:
    servo_id: int
    error_bits: int                 # protocol-specific flags (X: register 70; P1/Feetech: error byte)
    errors: tuple[str, ...]
    voltage_v: float | None
    temperature_c: float | None


@dataclass(frozen=True, eq=False)
class PositionReadout:
    """servo_rad: (n,) float64, NaN where no valid reply came. ``missing``: ids asked but
    silent or corrupt; ``hardware_errors``: {id: error byte} of replies with hardware flags."""

    servo_rad: np.ndarray
    requested: tuple[int, ...]
    missing: tuple[int, ...]
    hardware_errors: dict[int, int] = field(default_factory=dict)


class SdkBus:
    """Shared logic over the vendor SDK objects (port handler, packet handler, groups)."""

    protocol = ""
    _ID_IDX = _ERR_IDX = _PARAM_IDX = 0
    _TRAILER = 1                             # checksum bytes after the parameters (P2: CRC, 2)

    def __init__(self, port_name: str, *, baud: int, servos: Sequence[tuple[int, ServoModel]],
                 serial_factory=None, clock=None, stream_margin_ms: float = 3.0, retries: int = 2) -> None:
        self.port_name = port_name
        self.baud = int(baud)
        self.servos = tuple((int(i), m) for i, m in servos)
        for i, m in self.servos:
            if m.protocol != self.protocol:
                raise HardwareError(f"servo {i} is a {m.name} ({m.protocol}); this bus speaks {self.protocol}")
        self.ids = tuple(i for i, _ in self.servos)
        self.index = {i: k for k, i in enumerate(self.ids)}
        self._serial_factory = serial_factory
        self._clock = clock
        self._stream_margin_ms = stream_margin_ms
        self.retries = retries
        self.port = None
        self.ph = None
        self._sync_write = None
        self._pending: tuple[int, ...] = ()
        self._pending_reg: tables.Register | None = None
        models = [m for _, m in self.servos]
        self._center = np.array([m.center_tick for m in models], dtype=np.float64)
        self._tpr = np.array([m.ticks_per_rad for m in models], dtype=np.float64)
        self._tmin = np.array([m.min_tick for m in models], dtype=np.int64)
        self._tmax = np.array([m.max_tick for m in models], dtype=np.int64)
        self._goal_reg = models[0].reg("goal_position") if models else None
        self._pos_reg = models[0].reg("present_position") if models else None
        for m in models:
            if m.reg("goal_position") != self._goal_reg or m.reg("present_position") != self._pos_reg:
                raise HardwareError("servos on one bus must share the goal/present position registers")
        self.tx_bytes = 0
        self._pos_decode = None              # (numpy dtype, sign-magnitude?) of a position (_decode_rows)
        if models and len({(m.byteorder, m.position_encoding) for m in models}) == 1:
            m = models[0]
            end = "<" if m.byteorder == "little" else ">"
            kind = {"int32": "i4", "sm15": "u2", "uint16": "u2"}[m.position_encoding]
            if np.dtype(kind).itemsize == self._pos_reg.size:
                self._pos_decode = (end + kind, m.position_encoding == "sm15")
        self._id_index = np.full(256, -1, dtype=np.int64)
        self._id_index[list(self.ids)] = np.arange(len(self.ids))
        self._request_cache: dict[tuple[int, ...], tuple[tuple[bytes, int] | None, np.ndarray]] = {}
        self._pending_mask = np.zeros(256, dtype=bool)    # ids of the last request
        self._status_pending: tuple[int, int] | None = None     # (id, length) of a split status read
        self._jit = None                     # compiled stream kernels (stream_jit), set by open()

    # ---- protocol hooks ------------------------------------------------------
    def _sdk(self):
        raise NotImplementedError

    def _new_packet_handler(self):
        raise NotImplementedError

    def _rx_packet(self):
        raise NotImplementedError

    def _request(self, ids: tuple[int, ...], reg: tables.Register) -> int:
        raise NotImplementedError

    def hardware_flags(self, servo_id: int, err: int) -> int:
        """The hardware-error part of a status error byte (0: none)."""
        raise NotImplementedError

    def _encode_goal(self, ticks: int) -> list[int]:
        raise NotImplementedError

    # fast paths (same bytes as the SDK's; any unusual case goes through the SDK)
    _GOAL_DTYPE = "<i4"                      # wire format of one goal value (numpy dtype)

    def _goal_words(self, ticks: np.ndarray) -> np.ndarray:
        """(n,) int64 ticks -> (n,) values whose ``_GOAL_DTYPE`` bytes are what ``_encode_goal`` sends."""
        return ticks

    def _sync_write_packet(self, params: bytes) -> bytes | None:
        """The whole sync-write packet of the goals around ``params``; None: let the SDK build it."""
        return None

    def _reply_ok(self, pkt: bytes, size: int) -> bool:
        """``pkt`` (one reply of exactly the expected length) is a clean status packet of a
        ``size``-byte read: header, length, instruction, checksum. False: let the SDK parse it."""
        return False

    def _replies_ok(self, rows: np.ndarray, size: int) -> np.ndarray:
        """(k,) bool: :meth:`_reply_ok` of each row of ``rows`` ((k, L) uint8), vectorised
        by the protocols that stream (this default checks row by row)."""
        return np.array([self._reply_ok(r.tobytes(), size) for r in rows], dtype=bool)

    def _request_packet(self, ids: tuple[int, ...]) -> tuple[bytes, int] | None:
        """(the position request for ``ids`` exactly as the SDK sends it, the reply length its
        packet timeout is set for); None: let the SDK send it (no sync read, or stuffing)."""
        return None

    # ---- lifecycle -----------------------------------------------------------
    def open(self) -> None:
        if self._serial_factory is None:
            check_port_exists(self.port_name)
        sdk = self._sdk()
        self.port = sdk_fixes.make_port_handler(
            sdk.PortHandler, self.port_name, serial_factory=self._serial_factory, clock=self._clock,
            feetech=self.protocol in (tables.STS, tables.SCS), stream_margin_ms=self._stream_margin_ms,
        )
        self.port.baudrate = self.baud
        try:
            ok = self.port.openPort()
        except (*PORT_ERRORS, ValueError) as e:     # serial.SerialException is an OSError
            if "exclusively lock" in str(e) or getattr(e, "errno", None) == 16 or "Errno 16" in str(e):
                # our flock (another robodance) or the kernel's TIOCEXCL / EBUSY (a program holding it)
                raise PortLostError(f"{self.port_name} is in use by another program (another robodance, or a "
                                    "serial tool holding the port): close it first") from None
            raise PortLostError(
                f"cannot open {self.port_name}: {e}; check the cable, that no other program uses the port, "
                "and your permission (Linux: add yourself to the 'dialout' group)"
            ) from None
        if not ok:
            raise HardwareError(
                f"the {self.sdk_name} refuses {self.baud} baud on {self.port_name}; use one of its rates "
                f"({', '.join(str(b) for b in self.sdk_bauds())})"
            )
        self.ph = self._new_packet_handler()
        self._sync_write = self._sdk().GroupSyncWrite(self.port, self.ph, self._goal_reg.addr, self._goal_reg.size)
        for i, m in self.servos:
            self._sync_write.addParam(i, [0] * self._goal_reg.size)
        # the parameters of the goal sync write as one record array: [id, value] per servo
        self._sw_rec = np.zeros(len(self.ids), dtype=[("id", "u1"), ("v", self._GOAL_DTYPE)])
        self._sw_rec["id"] = self.ids
        self._pos_reply_len = self._PARAM_IDX + self._pos_reg.size + self._TRAILER if self._pos_reg else 0
        self._setup_jit()
        log.info("opened %s at %d baud (%s, %d servos)", self.port_name, self.baud, self.protocol, len(self.ids))

    def _setup_jit(self) -> None:
        """The compiled kernels of the goal write and the reply check (stream_jit.py), with
        their constant inputs; ``self._jit`` stays None (numpy paths) where numba cannot be
        loaded or the bus is not uniform (mixed position encodings)."""
        self._jit = None
        if not self.ids:
            return
        try:
            from robodance.hardware import stream_jit as sj
        except Exception as e:                  # numba missing or broken: the numpy paths remain
            log.info("compiled stream kernels unavailable (%s); using numpy", e)
            return
        # the kernels' encoding from the position format (goal and present positions share it;
        # tests compare the goal bytes with the SDK's on every protocol)
        enc = {("<i4", False): sj.ENC_I32_LE, ("<u2", False): sj.ENC_U16_LE, ("<u2", True): sj.ENC_SM15_LE,
               (">u2", False): sj.ENC_U16_BE}.get(self._pos_decode)
        params = self._sw_rec.tobytes()
        pkt = self._sync_write_packet(params)
        if pkt is None or enc is None:
            return
        head = np.frombuffer(pkt[:len(pkt) - len(params) - self._TRAILER], dtype=np.uint8).copy()
        self._jit = sj
        self._jit_enc = enc
        self._jit_nerr = np.zeros(1, dtype=np.int64)
        self._jit_goal = (np.array(self.ids, dtype=np.uint8), head, enc, self.protocol == tables.DXL2)
        self._jit_buf = np.zeros(len(pkt) + 8, dtype=np.uint8)
        self._jit_ids = np.zeros(len(self.ids), dtype=np.int64)
        self._jit_errs = np.zeros(len(self.ids), dtype=np.int64)

    def close(self) -> None:
        if self.port is not None and self.port.is_open:
            try:
                self.port.closePort()
            except Exception:            # closing a vanished port: nothing left to do
                pass

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc):
        self.close()

    def set_stream_timeouts(self, on: bool) -> None:
        self.port.timeout_mode = sdk_fixes.STREAM if on else sdk_fixes.SETUP

    def recover(self) -> None:
        """Make the port usable after an exception mid-transaction (busy flag, stale RX)."""
        if self.port is not None:
            self.port.recover()
        self._pending = ()
        self._status_pending = None

    def _lost(self, e: Exception) -> PortLostError:
        return PortLostError(f"the port {self.port_name} failed or disappeared ({e}); check the USB cable and the power")

    def _call(self, fn, *args):
        try:
            return fn(*args)
        except PORT_ERRORS as e:             # SerialException included
            self.recover()
            raise self._lost(e) from None

    def _send(self, pkt: bytes, what: str, *, clear: bool = True) -> None:
        """Write ``pkt`` as the SDK's txPacket does (clearing the port first unless ``clear`` is
        False); a failed or short write is a lost port."""
        port = self.port
        try:
            if clear:
                port.clearPort()
            sent = port.writePort(pkt)
        except PORT_ERRORS as e:
            self.recover()
            raise self._lost(e) from None
        if sent != len(pkt):
            self.recover()
            raise PortLostError(f"{what} failed on {self.port_name} ({sent} of {len(pkt)} bytes sent); check the port")

    # ---- conversions -----------------------------------------------------------
    def rad_to_ticks(self, servo_rad: np.ndarray) -> np.ndarray:
        t = np.rint(self._center + np.asarray(servo_rad, dtype=np.float64) * self._tpr).astype(np.int64)
        return np.clip(t, self._tmin, self._tmax)

    def ticks_to_rad(self, ticks: np.ndarray) -> np.ndarray:
        return (np.asarray(ticks, dtype=np.float64) - self._center) / self._tpr

    def model_of(self, servo_id: int) -> ServoModel:
        return self.servos[self.index[servo_id]][1]

    # ---- single-servo access -------------------------------------------------------
    def _ok(self, comm: int) -> bool:
        return comm == self._sdk().COMM_SUCCESS

    def _drop_pending_status(self) -> None:
        """Take a health status reply that is still due (request_status, not yet collected) off the
        line, waiting for it at most its packet timeout: the next blocking transaction would read it
        as its own reply (the Hardware Error Status read of an overheating servo got the voltage
        byte, 120: "motor encoder, electrical shock, overload")."""
        if self._status_pending is None or self.port is None:
            return
        _, size = self._status_pending
        self._status_pending = None
        n = self._PARAM_IDX + size + self._TRAILER
        self.port.setPacketTimeout(n)
        got = len(self._call(self.port.readPort, n))
        while got < n and not self.port.isPacketTimeout():
            got += len(self._call(self.port.readPort, n - got))

    def read_bytes(self, servo_id: int, addr: int, length: int, *, retries: int | None = None) -> tuple[bytes | None, int]:
        """(data, error byte); data None when no valid reply after the retries."""
        self._drop_pending_status()
        timeout = self._sdk().COMM_RX_TIMEOUT
        for _ in range(1 + (self.retries if retries is None else retries)):
            data, comm, err = self._call(self.ph.readTxRx, self.port, servo_id, addr, length)
            if comm == timeout:
                # last look: the SDK checks its timeout after an empty read, so a host that was
                # preempted in between calls "no reply" for a reply that is sitting in the buffer
                data, comm, err = self._call(self.ph.readRx, self.port, servo_id, length)
            if self._ok(comm) and len(data) == length:
                return bytes(data), err
        return None, 0

    def write_bytes(self, servo_id: int, addr: int, data: list[int], *, retries: int | None = None) -> int:
        """Write with acknowledgement; returns the status error byte. Raises ServoSilentError."""
        self._drop_pending_status()
        for _ in range(1 + (self.retries if retries is None else retries)):
            comm, err = self._call(self.ph.writeTxRx, self.port, servo_id, addr, len(data), list(data))
            if self._ok(comm):
                return err
        raise ServoSilentError(f"servo {servo_id} did not acknowledge a write to address {addr} on {self.port_name}")

    def read(self, servo_id: int, name: str, *, signed: bool = False) -> int | None:
        m = self.model_of(servo_id) if servo_id in self.index else None
        if m is None:
            raise KeyError(servo_id)
        r = m.reg(name)
        data, _ = self.read_bytes(servo_id, r.addr, r.size)
        if data is None:
            return None
        kind = m.position_signed_kind if name in ("present_position", "goal_position") else ("int" if signed else None)
        return m.decode(data, signed_kind=kind)

    def write(self, servo_id: int, name: str, value: int) -> int:
        m = self.model_of(servo_id)
        r = m.reg(name)
        kind = m.position_signed_kind if name in ("present_position", "goal_position") else ("int" if value < 0 else None)
        return self.write_bytes(servo_id, r.addr, m.encode(value, r.size, signed_kind=kind))

    def sync_write(self, name: str, values: dict[int, int]) -> bool:
        """Register ``name`` := ``values[id]`` on several servos in one sync write (no replies, so one
        packet time however many servos); False, and nothing sent, when their models keep ``name`` at
        different addresses (the caller then writes them one by one)."""
        regs = {self.model_of(i).reg(name) for i in values}
        if len(regs) != 1:
            return False
        (r,) = regs
        sw = self._sdk().GroupSyncWrite(self.port, self.ph, r.addr, r.size)
        for i, v in values.items():
            sw.addParam(i, self.model_of(i).encode(v, r.size))
        comm = self._call(sw.txPacket)
        if comm is not None and not self._ok(comm):
            raise PortLostError(f"the {name} sync write failed on {self.port_name} ({self.ph.getTxRxResult(comm)}); "
                                "check the port")
        return True

    # ---- discovery ---------------------------------------------------------------------
    def ping(self, servo_id: int) -> ServoInfo | None:
        raise NotImplementedError

    def scan(self, ids: Iterable[int]) -> dict[int, ServoInfo]:
        found = {}
        for i in ids:
            info = self.ping(i)
            if info is not None:
                found[i] = info
        return found

    def broadcast_scan(self) -> dict[int, ServoInfo] | None:
        """Every servo on the bus in one transaction, where the protocol can (P2); else None."""
        return None

    # ---- positions ------------------------------------------------------------------------
    def read_positions_rad(self) -> PositionReadout:
        """Blocking read of every present position (setup timeouts, with retries)."""
        ticks = np.zeros(len(self.ids), dtype=np.float64)
        missing = []
        hw = {}
        for k, (i, m) in enumerate(self.servos):
            data, err = self.read_bytes(i, self._pos_reg.addr, self._pos_reg.size)
            if data is None:
                ticks[k] = np.nan
                missing.append(i)
                continue
            ticks[k] = m.decode_position(data)
            if self.hardware_flags(i, err):
                hw[i] = err
        return PositionReadout(self.ticks_to_rad(ticks), self.ids, tuple(missing), hw)

    def write_goals_rad(self, servo_rad: np.ndarray) -> None:
        """One sync write of every goal position (servo angles, rad, (n,))."""
        if self._jit is not None and not self.port.is_using:
            # compiled fast path (stream_jit.goal_packet): the same bytes in one call
            buf = self._jit_buf
            m = self._jit.goal_packet(np.asarray(servo_rad, dtype=np.float64), self._center, self._tpr,
                                      self._tmin, self._tmax, *self._jit_goal, buf)
            if m > 0:
                self._send(buf[:m].tobytes(), "the goal sync write")
                return
        ticks = self.rad_to_ticks(servo_rad)
        rec = self._sw_rec
        rec["v"] = self._goal_words(ticks)
        pkt = None if self.port.is_using else self._sync_write_packet(rec.tobytes())
        if pkt is not None:
            # fast path: the packet the SDK would send, built once per tick without per-servo
            # Python work (tests/test_hw_stream_fast.py compares it with the SDK's bytes)
            self._send(pkt, "the goal sync write")
            return
        sw = self._sync_write
        enc = self._encode_goal
        for i, t in zip(self.ids, ticks.tolist()):
            sw.changeParam(i, enc(t))
        comm = self._call(sw.txPacket)
        if comm is not None and not self._ok(comm):
            raise PortLostError(f"the goal sync write failed on {self.port_name} "
                                f"({self.ph.getTxRxResult(comm)}); check the port")

    def request_positions(self, indices: Sequence[int] | None = None) -> None:
        """Send a read request for the present position of servos ``indices`` (default all);
        the replies are collected by :meth:`collect_positions`."""
        ids = self.ids if indices is None else tuple(self.ids[k] for k in indices)
        port = self.port
        cached = self._request_cache.get(ids)
        if cached is None:
            mask = np.zeros(256, dtype=bool)
            mask[list(ids)] = True
            cached = self._request_cache[ids] = (self._request_packet(ids), mask)
        fast, self._pending_mask = cached
        if fast is not None and not port.is_using:
            # fast path: what the SDK's txPacket + setPacketTimeout do, with the packet built
            # once per id set (tests/test_hw_stream_fast.py compares it with the SDK's bytes)
            pkt, reply_bytes = fast
            port.is_using = True
            self._send(pkt, "the position request")
            port.setPacketTimeout(reply_bytes)
            self._pending = ids
            return
        comm = self._call(self._request, ids, self._pos_reg)
        if not self._ok(comm):
            self.recover()
            raise PortLostError(f"the position request failed on {self.port_name} ({self.ph.getTxRxResult(comm)})")
        self._pending = ids

    def collect_positions(self) -> PositionReadout:
        """Parse the replies to the last request with the SDK's own packet parser; never waits
        beyond the (stream) packet timeout that started when the request was sent."""
        n = len(self.ids)
        ticks = np.full(n, np.nan)
        want = set(self._pending)
        got: set[int] = set()
        hw: dict[int, int] = {}
        size = self._pos_reg.size
        timeout = self._sdk().COMM_RX_TIMEOUT
        L = self._pos_reply_len
        if want and L:
            # fast path: take every reply that has arrived in one read and accept, all at once,
            # the leading ones that are exactly as expected; the first unusual packet (stuffed,
            # corrupt, foreign, repeated or partial) and all after it go back to the port, and
            # the SDK's parser takes over from there
            buf = self._call(self.port.readPort, L * len(want))
            k = len(buf) // L
            stop = 0
            acc_ids: list[int] = []
            acc_errs = None                  # (stop,) error bytes of the accepted replies
            if k and self._jit is not None:
                # compiled fast path (stream_jit.accept_replies): the checks below in one call
                # (k <= len(want): the read asked for at most that many replies)
                stop = self._jit.accept_replies(np.frombuffer(bytearray(buf), dtype=np.uint8), k, L,
                                                self.protocol == tables.DXL2, size, self._jit_enc,
                                                self._ID_IDX, self._ERR_IDX, self._PARAM_IDX, self._pending_mask,
                                                self._id_index, ticks, self._jit_ids, self._jit_errs,
                                                self._jit_nerr)
                acc_ids = self._jit_ids[:stop].tolist()
                if self._jit_nerr[0]:
                    acc_errs = self._jit_errs[:stop]
            elif k:
                rows = np.frombuffer(bytes(buf[:k * L]), dtype=np.uint8).reshape(k, L)
                sids = rows[:, self._ID_IDX]
                ok = self._replies_ok(rows, size)
                ok &= self._pending_mask[sids]
                stop = int(np.argmin(ok)) if not ok.all() else k
                if stop and len(set(sids[:stop].tolist())) != stop:    # a repeated id: one by one
                    seen: set[int] = set()
                    for r, sid in enumerate(sids[:stop].tolist()):
                        if sid in seen:
                            stop = r
                            break
                        seen.add(sid)
                if stop:
                    acc = rows[:stop]
                    kk = self._id_index[sids[:stop]]
                    ticks[kk] = self._decode_rows(acc[:, self._PARAM_IDX:self._PARAM_IDX + size])
                    acc_ids = sids[:stop].tolist()
                    if acc[:, self._ERR_IDX].any():
                        acc_errs = acc[:, self._ERR_IDX]
            got.update(acc_ids)
            if acc_errs is not None:
                for sid, err in zip(acc_ids, acc_errs.tolist()):
                    if err and self.hardware_flags(sid, err):
                        hw[sid] = err
            if stop * L < len(buf):
                self.port.unread(buf[stop * L:])
        for _ in range(2 * len(want) + 2):
            if not want - got:
                break
            pkt, comm = self._call(self._rx_packet)
            if comm == timeout:
                pkt, comm = self._call(self._rx_packet)      # last look (see read_bytes)
                if comm == timeout:
                    break
            if not self._ok(comm):
                continue
            sid = pkt[self._ID_IDX]
            if sid not in want or len(pkt) != self._PARAM_IDX + size + self._TRAILER:
                continue                     # another servo, or a late reply to a different read
            k = self.index[sid]
            m = self.servos[k][1]
            ticks[k] = m.decode_position(pkt[self._PARAM_IDX:self._PARAM_IDX + size])
            got.add(sid)
            err = pkt[self._ERR_IDX]
            if self.hardware_flags(sid, err):
                hw[sid] = err
        self.port.is_using = False
        requested = self._pending
        self._pending = ()
        missing = tuple(i for i in requested if i not in got)
        return PositionReadout(self.ticks_to_rad(ticks), requested, missing, hw)

    def _decode_rows(self, params: np.ndarray) -> np.ndarray:
        """(k,) float64 ticks of the position parameters ``params`` ((k, size) uint8)."""
        if self._pos_decode is None:
            return np.array([self.servos[0][1].decode_position(r.tobytes()) for r in params], dtype=np.float64)
        dtype, sm15 = self._pos_decode
        v = np.ascontiguousarray(params).view(dtype)[:, 0]
        if sm15:
            v = np.where(v & 0x8000, -(v & 0x7FFF).astype(np.int64), v)
        return v.astype(np.float64)

    # ---- torque, status -------------------------------------------------------------------
    def set_torque(self, on: bool, ids: Iterable[int] | None = None) -> list[int]:
        """Torque on/off with acknowledged writes; returns the ids that did not answer."""
        failed = []
        for i in (self.ids if ids is None else ids):
            try:
                self.write(i, "torque_enable", 1 if on else 0)
            except ServoSilentError:
                failed.append(i)
        return failed

    def _status_block(self, servo_id: int) -> tuple[int, int]:
        """(address, length) of the register block a status read takes (voltage, temperature, ...)."""
        raise NotImplementedError

    def _status_from_block(self, servo_id: int, data: bytes, err: int, *, retries: int | None = None) -> HardwareStatus:
        """The status in ``data`` (the block of :meth:`_status_block`) and the reply's error byte."""
        raise NotImplementedError

    def _read_packet(self, servo_id: int, addr: int, size: int) -> bytes:
        """A read instruction exactly as the SDK's ``readTx`` sends it."""
        raise NotImplementedError

    def read_status(self, servo_id: int, *, retries: int | None = None) -> HardwareStatus:
        """Blocking status read (voltage, temperature, hardware error flags). Raises ServoSilentError."""
        addr, size = self._status_block(servo_id)
        data, err = self.read_bytes(servo_id, addr, size, retries=retries)
        if data is None:
            raise ServoSilentError(f"servo {servo_id} did not answer a status read on {self.port_name}")
        return self._status_from_block(servo_id, data, err, retries=retries)

    # ---- split status read: the stream loop's health poll, which must never wait ---------------
    def request_status(self, servo_id: int) -> None:
        """Send a status read of ``servo_id`` without waiting; :meth:`collect_status` takes the
        reply later. Send it only when the bus is idle (the position replies are over): the
        bus is half duplex. The RX buffer is not cleared (replies may be waiting in it)."""
        addr, size = self._status_block(servo_id)
        if self._PARAM_IDX + size + self._TRAILER == self._pos_reply_len:
            size += 1                        # never the length of a position reply (see collect_positions)
        self._send(self._read_packet(servo_id, addr, size), "a status request", clear=False)
        self._status_pending = (servo_id, size)

    def collect_status(self) -> HardwareStatus | None:
        """The status reply to the last :meth:`request_status` when it has arrived clean; None when
        it has not (late, lost or corrupt: the position replies are what detects a silent servo).
        Never waits. Call it after :meth:`collect_positions` (the reply comes after theirs)."""
        if self._status_pending is None:
            return None
        sid, size = self._status_pending
        self._status_pending = None
        n = self._PARAM_IDX + size + self._TRAILER
        buf = bytes(self._call(self.port.readPort, n))
        if len(buf) != n or buf[self._ID_IDX] != sid or not self._reply_ok(buf, size):
            return None
        return self._status_from_block(sid, buf[self._PARAM_IDX:self._PARAM_IDX + size], buf[self._ERR_IDX])

    # ---- baud rates the vendor SDK opens (its PortHandler.setBaudRate refuses the others) -------
    sdk_name = "vendor SDK"
    _COMMON_BAUDS = (4800, 9600, 14400, 19200, 38400, 57600, 115200, 128000, 230400, 250000, 460800, 500000,
                     576000, 921600, 1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000,
                     4500000, 6000000, 10500000)

    def _sdk_takes(self, baud: int) -> bool:
        # asked of the SDK itself (PortHandler.getCFlagBaud, what openPort checks): no port is opened
        return self._sdk().PortHandler(self.port_name).getCFlagBaud(int(baud)) > 0

    def sdk_accepts_baud(self) -> bool:
        return self._sdk_takes(self.baud)

    def sdk_bauds(self) -> tuple[int, ...]:
        """The usual rates the SDK opens (for messages)."""
        return tuple(b for b in self._COMMON_BAUDS if self._sdk_takes(b))

    # ---- timing estimates (bytes on the wire, 10 bits per byte) ------------------------------
    def byte_time_s(self, n_bytes: int) -> float:
        return n_bytes * 10.0 / self.baud

    def write_bytes_per_tick(self) -> int:
        raise NotImplementedError

    def read_bytes_per_servo(self) -> int:
        raise NotImplementedError

    def request_overhead_bytes(self) -> int:
        raise NotImplementedError

    def max_read_group(self) -> int:
        """How many servos one pipelined position request may cover (protocol limit)."""
        return len(self.ids)
