"""Each SDK workaround of robodance.hardware.sdk_fixes, with a test that fails without it
(the ``off`` runs switch the workaround off and show the SDK defect is real)."""

from __future__ import annotations

import numpy as np
import pytest

from robodance.hardware import sdk_fixes, tables
from robodance.hardware.bus import ServoSilentError
from robodance.hardware.clock import VirtualClock
from robodance.hardware.dynamixel import DynamixelBus
from robodance.hardware.emulator import EmulatedBus, EmulatedSerial, EmulatedServo, Fault
from robodance.hardware.feetech import FeetechBus


def H(s: str) -> bytes:
    return bytes.fromhex(s.replace(" ", ""))


def emulated(protocol, servos, *, faults=()):
    clock = VirtualClock()
    bus = EmulatedBus(protocol, servos, clock=clock, faults=faults)
    return bus, EmulatedSerial(bus), clock


def servo(sid, name, **mem):
    mem.setdefault("return_delay", 0)
    return EmulatedServo(sid, tables.model(name), memory=mem)


@pytest.fixture
def workaround_off(monkeypatch):
    def off(name):
        assert name in sdk_fixes.WORKAROUNDS
        monkeypatch.setitem(sdk_fixes.WORKAROUNDS, name, False)

    return off


# --------------------------------------------------------------------------- 1. P2 TX byte stuffing

WRONG = H("FFFFFD00010900037400FFFFFDFFCB05")          # what dynamixel-sdk 4.1.0 sends
RIGHT = H("FFFFFD0001 0A00037400FFFFFDFDFF23E5")       # correctly stuffed (servo-buses.md §4.1)


def _p2_port(ser, clock):
    import dynamixel_sdk as sdk

    port = sdk_fixes.make_port_handler(sdk.PortHandler, "emu", serial_factory=lambda *a: ser, clock=clock,
                                       feetech=False)
    assert port.openPort()
    return port


def test_p2_stuffing_on_the_wire():
    bus, ser, clock = emulated(tables.DXL2, [servo(1, "XM430-W350")])
    port = _p2_port(ser, clock)
    sdk_fixes.protocol2_packet_handler().write4ByteTxOnly(port, 1, 116, 0xFFFDFFFF)
    assert ser.tx_log[-1] == RIGHT


def test_p2_stuffing_sdk_defect_is_real(workaround_off):
    workaround_off("p2_tx_stuffing")
    bus, ser, clock = emulated(tables.DXL2, [servo(1, "XM430-W350")])
    port = _p2_port(ser, clock)
    sdk_fixes.protocol2_packet_handler().write4ByteTxOnly(port, 1, 116, 0xFFFDFFFF)
    assert ser.tx_log[-1] == WRONG


def _extended_goal_write(with_fix: bool, monkeypatch) -> int | None:
    monkeypatch.setitem(sdk_fixes.WORKAROUNDS, "p2_tx_stuffing", with_fix)
    s1 = servo(1, "XM430-W350", operating_mode=4)
    bus, ser, clock = emulated(tables.DXL2, [s1])
    dxl = DynamixelBus("emu", protocol=2.0, baud=1_000_000, servos=[(1, tables.model("XM430-W350"))],
                       serial_factory=lambda *a: ser, clock=clock, retries=0)
    dxl.open()
    try:
        dxl.write(1, "goal_position", -131073)           # int32 0xFFFDFFFF: bytes FF FF FD FF
    except ServoSilentError:
        pass
    return s1.get("goal_position")


def test_p2_negative_extended_goal_reaches_the_servo(monkeypatch):
    assert _extended_goal_write(True, monkeypatch) == -131073


def test_p2_negative_extended_goal_is_lost_without_the_workaround(monkeypatch):
    assert _extended_goal_write(False, monkeypatch) != -131073


def test_p2_stuffing_keeps_ordinary_packets_byte_identical():
    """For packets that need no stuffing the fixed handler sends exactly what the SDK sends."""
    import dynamixel_sdk as sdk

    for value in (0, 512, 4095, 0x7FFFFFFF):
        out = []
        for fixed in (True, False):
            bus, ser, clock = emulated(tables.DXL2, [servo(1, "XM430-W350")])
            port = _p2_port(ser, clock)
            ph = sdk_fixes.protocol2_packet_handler() if fixed else sdk.PacketHandler(2.0)
            ph.write4ByteTxOnly(port, 1, 116, value)
            out.append(ser.tx_log[-1])
        assert out[0] == out[1]


# --------------------------------------------------------------------------- 2. P1 bulk read


def _mx_bus():
    s1, s2 = servo(1, "MX-28"), servo(2, "MX-28")
    s1.set_present_ticks(1000)
    s2.set_present_ticks(3000)
    bus, ser, clock = emulated(tables.DXL1, [s1, s2])
    mx = tables.model("MX-28")
    dxl = DynamixelBus("emu", protocol=1.0, baud=1_000_000, servos=[(1, mx), (2, mx)],
                       serial_factory=lambda *a: ser, clock=clock)
    dxl.open()
    return dxl, mx


def test_p1_bulk_read_of_positions():
    dxl, mx = _mx_bus()
    dxl.set_stream_timeouts(True)
    dxl.request_positions()
    r = dxl.collect_positions()
    assert r.missing == ()
    np.testing.assert_allclose(r.servo_rad, mx.ticks_to_rad(np.array([1000, 3000])))


def test_p1_bulk_read_fails_without_the_workaround(workaround_off):
    workaround_off("p1_bulk_read")
    dxl, _ = _mx_bus()
    with pytest.raises(TypeError):
        dxl.request_positions()


# --------------------------------------------------------------------------- 3. Feetech timeout


def _sts_with_latency():
    s1 = servo(1, "STS3215")
    bus, ser, clock = emulated(tables.STS, [s1], faults=Fault.parse("latency:ms=40"))
    fb = FeetechBus("emu", protocol_end=0, baud=1_000_000, servos=[(1, tables.model("STS3215"))],
                    serial_factory=lambda *a: ser, clock=clock, retries=0)
    fb.open()
    return fb


def test_feetech_slow_adapter_answers_with_the_wider_timeout():
    info = _sts_with_latency().ping(1)
    assert info is not None and info.model_name == "STS3215"


def test_feetech_slow_adapter_times_out_without_the_workaround(workaround_off):
    workaround_off("feetech_timeout")
    assert _sts_with_latency().ping(1) is None


# --------------------------------------------------------------------------- stream timeouts


def test_a_silent_servo_costs_a_few_ms_not_34_in_stream_mode():
    """In setup mode a missing reply busy-waits the SDK's ~34 ms; in stream mode ~tx + 3 ms."""
    xm = tables.model("XM430-W350")
    s1, s2 = servo(1, "XM430-W350"), servo(2, "XM430-W350")
    bus, ser, clock = emulated(tables.DXL2, [s1, s2], faults=Fault.parse("silent:id=2"))
    dxl = DynamixelBus("emu", protocol=2.0, baud=1_000_000, servos=[(1, xm), (2, xm)],
                       serial_factory=lambda *a: ser, clock=clock, retries=0)
    dxl.open()
    t = clock.now_s()
    assert dxl.read_bytes(2, 132, 4)[0] is None
    setup_cost = clock.now_s() - t
    dxl.set_stream_timeouts(True)
    t = clock.now_s()
    assert dxl.read_bytes(2, 132, 4)[0] is None
    stream_cost = clock.now_s() - t
    assert setup_cost > 0.030 and stream_cost < 0.005
    # pipelined: the collect after a period costs no waiting at all
    dxl.request_positions()
    clock.advance(0.010)
    t = clock.now_s()
    r = dxl.collect_positions()
    assert r.missing == (2,) and np.isfinite(r.servo_rad[0]) and clock.now_s() - t < 1e-3
