"""The stream loop's fast paths send and accept exactly what the SDK paths do.

``SdkBus.write_goals_rad`` builds the goal sync write without the SDK's per-servo work and
``collect_positions`` accepts clean replies without the SDK's parser; both hand anything
unusual (a packet needing byte stuffing, a corrupt / junk-prefixed / partial reply) to the
SDK paths. These tests compare the bytes on the wire and the readouts with the SDK's.
"""

from __future__ import annotations

import numpy as np
import pytest

from robodance.hardware import tables
from robodance.hardware.bus import crc16, crc16_position_table, crc16_rows
from robodance.hardware.clock import VirtualClock
from robodance.hardware.dynamixel import DynamixelBus
from robodance.hardware.emulator import EmulatedBus, EmulatedSerial, EmulatedServo, Fault
from robodance.hardware.feetech import FeetechBus

CASES = [  # (emulator protocol, model, driver factory)
    (tables.DXL2, "XM430-W350", lambda **kw: DynamixelBus("emu", protocol=2.0, **kw)),
    (tables.DXL1, "MX-28", lambda **kw: DynamixelBus("emu", protocol=1.0, **kw)),
    (tables.STS, "STS3215", lambda **kw: FeetechBus("emu", protocol_end=0, **kw)),
    (tables.SCS, "SCS0009", lambda **kw: FeetechBus("emu", protocol_end=1, **kw)),
]


def _bus(proto, name, make, *, faults=(), n=6, jit=True):
    clock = VirtualClock()
    m = tables.model(name)
    emu = EmulatedBus(proto, [EmulatedServo(i, m, memory={"return_delay": 0}) for i in range(1, n + 1)],
                      clock=clock, faults=faults)
    ser = EmulatedSerial(emu)
    bus = make(baud=1_000_000, servos=[(i, m) for i in range(1, n + 1)], serial_factory=lambda *a: ser, clock=clock)
    bus.open()
    assert bus._jit is not None                  # the compiled kernels load (numba comes with librosa)
    if not jit:
        bus._jit = None                          # the numpy paths
    return bus, ser, emu, m


def test_crc16_matches_the_sdk():
    from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

    rng = np.random.default_rng(0)
    for n in (0, 1, 7, 40, 200):
        data = rng.integers(0, 256, n).tolist()
        assert crc16(data) == Protocol2PacketHandler().updateCRC(0, data, n)


def test_crc16_by_position_table_matches_the_byte_loop():
    rng = np.random.default_rng(2)
    for m in (1, 2, 13, 112):
        rows = rng.integers(0, 256, (9, m)).astype(np.uint8)
        rows[0] = 0
        rows[1] = 255
        got = crc16_rows(rows, crc16_position_table(m))
        assert got.tolist() == [crc16(r.tolist()) for r in rows]


@pytest.mark.parametrize("proto,name,make", [CASES[0], CASES[2]], ids=[CASES[0][1], CASES[2][1]])
def test_fast_position_request_sends_the_sdk_bytes(proto, name, make, monkeypatch):
    bus, ser, emu, m = _bus(proto, name, make)
    bus.set_stream_timeouts(True)
    sent = {}
    for path in ("fast", "sdk"):
        if path == "sdk":
            monkeypatch.setattr(bus, "_request_packet", lambda ids: None)
            bus._request_cache.clear()
        out = []
        for idx in (None, [0, 2, 3], [5, 1]):
            n0 = len(ser.tx_log)
            bus.request_positions(idx)
            out.append((ser.tx_log[n0:], bus.port.packet_timeout, bus.port.is_using))
            emu.clock.advance(0.005)
            r = bus.collect_positions()
            assert r.missing == () and len(r.requested) == (len(bus.ids) if idx is None else len(idx))
        sent[path] = out
    assert sent["fast"] == sent["sdk"]


def _raw_replies(proto, name, make):
    """(bus, emulator, model, the bytes of the position replies to one request, read off the port)."""
    bus, _, emu, m = _bus(proto, name, make)
    bus.set_stream_timeouts(True)
    bus.request_positions(None if bus.max_read_group() >= len(bus.ids) else [0])
    emu.clock.advance(0.005)
    raw = bytes(bus.port.readPort(1000))
    bus.port.is_using = False
    return bus, emu, m, raw


@pytest.mark.parametrize("proto,name,make", CASES, ids=[c[1] for c in CASES])
def test_vectorised_reply_check_agrees_with_the_per_packet_check(proto, name, make):
    bus, emu, m, raw = _raw_replies(proto, name, make)
    size = bus._pos_reg.size
    L = bus._pos_reply_len
    rows = np.frombuffer(raw, dtype=np.uint8).reshape(-1, L).copy()
    rng = np.random.default_rng(3)
    variants = [rows]
    for _ in range(30):                     # one byte flipped somewhere in one packet
        v = rows.copy()
        v[rng.integers(len(v)), rng.integers(L)] ^= np.uint8(1 << rng.integers(8))
        variants.append(v)
    for v in variants:
        want = [bus._reply_ok(r.tobytes(), size) for r in v]
        assert bus._replies_ok(v, size).tolist() == want
        # the compiled check accepts exactly the leading rows that pass (all ids were asked)
        stop = _accept(bus, v)[0]
        assert stop == (want.index(False) if False in want else len(want))


def _accept(bus, rows, pending_ids=None):
    """stream_jit.accept_replies over ``rows`` ((k, L) uint8): (accepted rows, ticks by joint, ids, errors)."""
    k, L = rows.shape
    mask = np.zeros(256, dtype=bool)
    mask[list(bus.ids if pending_ids is None else pending_ids)] = True
    ticks = np.full(len(bus.ids), np.nan)
    ids, errs, nerr = np.zeros(k, dtype=np.int64), np.zeros(k, dtype=np.int64), np.zeros(1, dtype=np.int64)
    stop = bus._jit.accept_replies(np.ascontiguousarray(rows).reshape(-1), k, L, bus.protocol == tables.DXL2,
                                   bus._pos_reg.size, bus._jit_enc, bus._ID_IDX, bus._ERR_IDX, bus._PARAM_IDX,
                                   mask, bus._id_index, ticks, ids, errs, nerr)
    return stop, ticks, ids[:stop].tolist(), errs[:stop].tolist()


@pytest.mark.parametrize("proto,name,make", CASES, ids=[c[1] for c in CASES])
def test_compiled_reply_check_decodes_every_value_and_refuses_repeats_and_strangers(proto, name, make):
    """The compiled kernel decodes the extremes of each encoding as the model does, stops at a
    repeated id or a servo that was not asked, and reports the error bytes."""
    from robodance.hardware.bus import with_checksum

    bus, emu, m, raw = _raw_replies(proto, name, make)
    size = bus._pos_reg.size
    row = np.frombuffer(raw, dtype=np.uint8)[:bus._pos_reply_len].copy()
    lo, hi = {"int32": (-(1 << 31), (1 << 31) - 1), "sm15": (-0x7FFF, 0x7FFF), "uint16": (0, 0xFFFF)}[m.position_encoding]
    vals = [lo, hi, 0, 1, -1 if lo < 0 else 2, 2048]

    def reply(sid, value, err=0):
        r = row.copy()
        r[bus._ID_IDX], r[bus._ERR_IDX] = sid, err
        r[bus._PARAM_IDX:bus._PARAM_IDX + size] = m.encode_position(value)
        body = r[:len(r) - bus._TRAILER].tobytes()
        if bus.protocol == tables.DXL2:
            c = crc16(body)
            return np.frombuffer(body + bytes((c & 0xFF, c >> 8)), dtype=np.uint8)
        return np.frombuffer(with_checksum(body), dtype=np.uint8)

    rows = np.stack([reply(bus.ids[k], v, err=(k == 2) * 0x20) for k, v in enumerate(vals)])
    stop, ticks, ids, errs = _accept(bus, rows)
    assert stop == len(vals) and ids == list(bus.ids[:len(vals)])
    assert ticks[:len(vals)].tolist() == [float(v) for v in vals] and np.isnan(ticks[len(vals):]).all()
    assert errs == [0, 0, 0x20, 0, 0, 0]
    # a repeated id, or a servo not asked, ends the accepted run
    rep = np.stack([reply(bus.ids[0], 5), reply(bus.ids[1], 6), reply(bus.ids[0], 7)])
    assert _accept(bus, rep)[0] == 2
    assert _accept(bus, rep, pending_ids=[bus.ids[1]])[0] == 0
    assert all(bus._replies_ok(rows, size))


@pytest.mark.parametrize("proto,name,make", CASES, ids=[c[1] for c in CASES])
def test_vectorised_position_decoding_matches_the_model(proto, name, make):
    bus, ser, emu, m = _bus(proto, name, make)
    size = bus._pos_reg.size
    lo, hi = {"int32": (-(1 << 31), (1 << 31) - 1), "sm15": (-0x7FFF, 0x7FFF), "uint16": (0, 0xFFFF)}[m.position_encoding]
    vals = [lo, hi, 0, 1, -1 if lo < 0 else 2, 2048, 4095]
    params = np.array([m.encode_position(v) for v in vals], dtype=np.uint8).reshape(-1, size)
    assert bus._decode_rows(params).tolist() == [float(v) for v in vals]


@pytest.mark.parametrize("jit", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("proto,name,make", CASES, ids=[c[1] for c in CASES])
def test_fast_goal_write_sends_the_sdk_bytes(proto, name, make, jit, monkeypatch):
    bus, ser, emu, m = _bus(proto, name, make, jit=jit)
    rng = np.random.default_rng(1)
    lo, hi = m.tick_range_rad()
    goals = [rng.uniform(lo, hi, len(bus.ids)) for _ in range(20)] + [np.full(len(bus.ids), lo),
                                                                      np.full(len(bus.ids), hi)]
    fast = []
    for g in goals:
        n0 = len(ser.tx_log)
        bus.write_goals_rad(g)
        fast += ser.tx_log[n0:]
    monkeypatch.setattr(bus, "_sync_write_packet", lambda params: None)     # the SDK path
    monkeypatch.setattr(bus, "_jit", None)
    sdk = []
    for g in goals:
        n0 = len(ser.tx_log)
        bus.write_goals_rad(g)
        sdk += ser.tx_log[n0:]
    assert len(fast) == len(sdk) == len(goals)
    assert fast == sdk
    # and the servos got the last goal
    want = bus.rad_to_ticks(goals[-1])
    for k, i in enumerate(bus.ids):
        assert emu.servo(i).get("goal_position") == want[k]


def test_p2_goal_needing_byte_stuffing_takes_the_sdk_path(monkeypatch):
    """Extended position mode: tick -131073 is int32 FF FF FD FF, which must go out stuffed;
    the fast path declines and the SDK path with the stuffing fix sends it (without the fix
    the goal is lost, so the SDK path is what carried it)."""
    from robodance.hardware import sdk_fixes

    def run(with_fix):
        monkeypatch.setitem(sdk_fixes.WORKAROUNDS, "p2_tx_stuffing", with_fix)
        clock = VirtualClock()
        m = tables.model("XM430-W350")
        s1 = EmulatedServo(1, m, memory={"return_delay": 0, "operating_mode": 4})
        s2 = EmulatedServo(2, m, memory={"return_delay": 0})
        emu = EmulatedBus(tables.DXL2, [s1, s2], clock=clock)
        ser = EmulatedSerial(emu)
        bus = DynamixelBus("emu", protocol=2.0, baud=1_000_000, servos=[(1, m), (2, m)],
                           serial_factory=lambda *a: ser, clock=clock)
        bus.open()
        bus._tmin = np.array([-(1 << 20), 0])          # extended range for servo 1
        bus.write_goals_rad(bus.ticks_to_rad(np.array([-131073, 2000])))
        return s1.get("goal_position"), s2.get("goal_position"), ser.tx_log[-1]

    g1, g2, wire = run(True)
    assert (g1, g2) == (-131073, 2000)
    assert b"\xff\xff\xfd\xfd" in wire
    assert run(False)[0] != -131073


@pytest.mark.parametrize("jit", [True, False], ids=["compiled", "numpy"])
@pytest.mark.parametrize("proto,name,make", CASES, ids=[c[1] for c in CASES])
@pytest.mark.parametrize("kind", ["corrupt", "junk", "drop"])
def test_fast_collect_hands_unusual_replies_to_the_sdk(proto, name, make, kind, jit):
    bus, ser, emu, m = _bus(proto, name, make, faults=[Fault(kind, servo_id=3, count=1)], jit=jit)
    bus.set_stream_timeouts(True)
    idx = None if bus.max_read_group() >= len(bus.ids) else [0]
    # first readout: servo 3 hit by the fault (when it is asked)
    bus.request_positions(idx)
    emu.clock.advance(0.005)
    r = bus.collect_positions()
    asked = bus.ids if idx is None else (bus.ids[0],)
    assert r.requested == tuple(asked)
    expect_missing = (3,) if (3 in asked and kind in ("corrupt", "drop")) else ()
    if kind == "junk":
        expect_missing = ()            # the SDK parser skips junk before a header
    assert r.missing == expect_missing
    present = np.array([emu.servo(i).get("present_position") for i in bus.ids], dtype=np.float64)
    for k, i in enumerate(bus.ids):
        if i in asked and i not in r.missing:
            assert r.servo_rad[k] == pytest.approx(bus.ticks_to_rad(present)[k])
        else:
            assert np.isnan(r.servo_rad[k])
    # next readout is clean again
    bus.request_positions(idx)
    emu.clock.advance(0.005)
    r = bus.collect_positions()
    assert r.missing == ()


def test_a_partial_reply_is_completed_by_the_sdk_parser():
    """The fast path reads what has arrived; a reply still on the wire is finished by the SDK."""
    bus, ser, emu, m = _bus(*CASES[0], n=4)
    bus.set_stream_timeouts(True)
    bus.request_positions(None)
    # let only part of the replies arrive before the collect starts
    emu.clock.advance(bus.byte_time_s(14 + 4 + 2 * 15 + 7))
    r = bus.collect_positions()
    assert r.missing == ()
    assert np.all(np.isfinite(r.servo_rad))


@pytest.mark.parametrize("proto,name,make", CASES, ids=[c[1] for c in CASES])
def test_split_status_read_matches_the_blocking_read_and_never_waits(proto, name, make):
    bus, ser, emu, m = _bus(proto, name, make)
    bus.set_stream_timeouts(True)
    emu.servo(4).mem[m.reg("present_temperature").addr] = 47
    want = bus.read_status(4)
    assert want.temperature_c == 47.0
    # a position request, then (once its replies are over) a status request: both collected
    idx = None if bus.max_read_group() >= len(bus.ids) else [0]
    bus.request_positions(idx)
    emu.clock.advance(0.004)
    bus.request_status(4)
    emu.clock.advance(0.002)
    r = bus.collect_positions()
    assert r.missing == ()
    st = bus.collect_status()
    assert st == want
    # nothing has arrived: None at once (one empty read: one emulated poll step, no busy wait)
    bus.request_status(5)
    t = emu.clock.now_s()
    assert bus.collect_status() is None
    assert emu.clock.now_s() - t <= ser.poll_step_s + 1e-12
    # a corrupt reply: None
    emu.faults.append(Fault("corrupt", servo_id=6, count=1))
    bus.request_status(6)
    emu.clock.advance(0.002)
    assert bus.collect_status() is None
    assert bus.collect_status() is None            # nothing pending


def test_compiled_tracking_check_matches_the_numpy_lines():
    """stream_jit.track does what live.LiveRun._check_readout's numpy path does: present from
    the finite replies, a per-joint count of ticks off track, the first joint at the limit."""
    from robodance.hardware import stream_jit
    from robodance.hardware.live import TRACKING_ERROR_RAD, TRACKING_TICKS

    rng = np.random.default_rng(7)
    n = 12
    offset, sign = rng.uniform(-1, 1, n), rng.choice([-1.0, 1.0], n)
    present_a = np.full(n, np.nan)
    off_a = np.zeros(n, dtype=np.int64)
    present_b, off_b = present_a.copy(), off_a.copy()
    firsts = set()
    for step in range(300):
        prev = rng.uniform(-1, 1, n)
        servo = sign * prev + offset + rng.choice([0.0, 0.01, 0.5], n, p=[0.5, 0.3, 0.2])
        servo[rng.random(n) < 0.2] = np.nan                       # missing replies
        k = stream_jit.track(servo, offset, sign, present_a, prev, off_a, TRACKING_ERROR_RAD, TRACKING_TICKS)
        fin = np.isfinite(servo)
        present_b = np.where(fin, (servo - offset) * sign, present_b)
        off = fin & (np.abs(present_b - prev) > TRACKING_ERROR_RAD)
        off_b = np.where(off, off_b + 1, np.where(fin, 0, off_b))
        bad = np.flatnonzero(off_b >= TRACKING_TICKS)
        assert k == (int(bad[0]) if bad.size else -1)
        np.testing.assert_array_equal(present_a, present_b)
        np.testing.assert_array_equal(off_a, off_b)
        firsts.add(k)
        if k >= 0:                                               # as the live loop would stop: start over
            off_a[:] = 0
            off_b[:] = 0
    assert -1 in firsts and len(firsts) > 2                      # both outcomes were exercised
