"""The emulated servo bus against the golden byte vectors of servo-buses.md §4, driven
through the unmodified vendor SDKs, plus its servo behaviour (motion, EEPROM access,
watchdog, stuffing, fast sync read, bulk read, Feetech encodings)."""

from __future__ import annotations

import pytest

from robodance.hardware import sdk_fixes, tables
from robodance.hardware.clock import VirtualClock
from robodance.hardware.emulator import (EmulatedBus, EmulatedSerial, EmulatedServo, Fault, crc16, p1_packet,
                                         p2_packet, stuff)


def H(s: str) -> bytes:
    return bytes.fromhex(s)


def make(protocol, servos, *, faults=()):
    clock = VirtualClock()
    bus = EmulatedBus(protocol, servos, clock=clock, faults=faults)
    ser = EmulatedSerial(bus)
    return bus, ser, clock


def port_for(ser, clock, sdk, *, feetech=False):
    port = sdk_fixes.make_port_handler(sdk.PortHandler, "emulated", serial_factory=lambda *a: ser, clock=clock,
                                       feetech=feetech)
    port.baudrate = 1_000_000
    assert port.openPort()
    return port


def servo(sid, name, **mem):
    mem.setdefault("return_delay", 0)
    return EmulatedServo(sid, tables.model(name), memory=mem)


# --------------------------------------------------------------------------- checksums


def test_crc16_matches_the_sdk_and_the_golden_vectors():
    from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

    ph = Protocol2PacketHandler()
    for hexs in ("FFFFFD0001030001194E", "FFFFFD000107005500060426655D", "FFFFFD000109005500FFFFFDFDFFDA9E"):
        pkt = H(hexs)
        assert crc16(pkt[:-2]) == pkt[-2] | pkt[-1] << 8
        assert ph.updateCRC(0, list(pkt[:-2]), len(pkt) - 2) == crc16(pkt[:-2])


def test_p2_packet_builder_and_stuffing():
    assert p2_packet(1, 0x01, b"") == H("FFFFFD0001030001194E")
    assert p2_packet(1, 0x55, H("00FFFFFDFF")) == H("FFFFFD000109005500FFFFFDFDFFDA9E")
    assert stuff(H("FFFFFDFF")) == H("FFFFFDFDFF")
    assert p1_packet(1, 0x01, b"") == H("FFFF010201FB")


# --------------------------------------------------------------------------- Protocol 2.0


@pytest.fixture
def p2():
    import dynamixel_sdk as sdk

    s1 = servo(1, "XM430-W210", firmware=38)
    s2 = servo(2, "XM430-W350")
    bus, ser, clock = make(tables.DXL2, [s1, s2])
    port = port_for(ser, clock, sdk)
    return bus, ser, clock, port, sdk_fixes.protocol2_packet_handler(), sdk


def test_p2_ping(p2):
    bus, ser, clock, port, ph, _ = p2
    model, comm, err = ph.ping(port, 1)
    assert ser.tx_log[-1] == H("FFFFFD0001030001194E")
    assert (model, comm, err) == (1030, 0, 0)
    # the emulator's reply is the golden one
    bus.out.clear()
    bus.host_write(H("FFFFFD0001030001194E"))
    clock.advance(0.01)
    assert bus.host_read(100) == H("FFFFFD000107005500060426655D")


def test_p2_read_present_position(p2):
    bus, ser, clock, port, ph, _ = p2
    bus.servo(1).set_present_ticks(166)
    value, comm, err = ph.read4ByteTxRx(port, 1, 132)
    assert ser.tx_log[-1] == H("FFFFFD0001070002840004001D15")
    assert (value, comm, err) == (166, 0, 0)
    bus.host_write(H("FFFFFD0001070002840004001D15"))
    clock.advance(0.01)
    assert bus.host_read(100) == H("FFFFFD0001080055 00A6000000 8CC0".replace(" ", ""))


def test_p2_write_goal_and_ack(p2):
    bus, ser, clock, port, ph, _ = p2
    comm, err = ph.write4ByteTxRx(port, 1, 116, 512)
    assert ser.tx_log[-1] == H("FFFFFD00010900037400000200 00CA89".replace(" ", ""))
    assert (comm, err) == (0, 0)
    assert bus.servo(1).get("goal_position") == 512
    bus.host_write(H("FFFFFD0001090003740000020000CA89"))
    clock.advance(0.01)
    assert bus.host_read(100) == H("FFFFFD0001040055 00A10C".replace(" ", ""))


def test_p2_sync_write_sync_read_bulk_read_vectors(p2):
    bus, ser, clock, port, ph, sdk = p2
    sw = sdk.GroupSyncWrite(port, ph, 116, 4)
    sw.addParam(1, [150, 0, 0, 0])
    sw.addParam(2, [170, 0, 0, 0])
    assert sw.txPacket() == 0
    assert ser.tx_log[-1] == H("FFFFFD00FE1100837400040001960000 0002AA0000008287".replace(" ", ""))
    assert bus.servo(1).get("goal_position") == 150 and bus.servo(2).get("goal_position") == 170
    assert not bus.out                                    # sync write: no reply

    bus.servo(1).set_present_ticks(1000)
    bus.servo(2).set_present_ticks(-5)                    # signed int32
    sr = sdk.GroupSyncRead(port, ph, 132, 4)
    sr.addParam(1)
    sr.addParam(2)
    assert sr.txRxPacket() == 0
    assert ser.tx_log[-1] == H("FFFFFD00FE0900828400040001 02CEFA".replace(" ", ""))
    assert sr.getData(1, 132, 4) == 1000
    assert tables.model("XM430-W350").decode(sr.getData(2, 132, 4).to_bytes(4, "little"), signed_kind="int") == -5

    br = sdk.GroupBulkRead(port, ph)
    br.addParam(1, 144, 2)
    br.addParam(2, 146, 1)
    assert br.txRxPacket() == 0
    assert ser.tx_log[-1] == H("FFFFFD00FE0D00920190000200029200 01001A05".replace(" ", ""))
    assert br.getData(1, 144, 2) == 120 and br.getData(2, 146, 1) == 30


def test_p2_clear_reboot_broadcast_torque_vectors(p2):
    bus, ser, clock, port, ph, _ = p2
    assert ph.clearMultiTurn(port, 1) == (0, 0)
    assert ser.tx_log[-1] == H("FFFFFD000108001001 44584C22B1DC".replace(" ", ""))
    bus.servo(1).raise_error(5)
    assert ph.reboot(port, 1)[0] == 0
    assert ser.tx_log[-1] == H("FFFFFD00010300082F4E")
    assert bus.servo(1).hw_error == 0
    ph.write1ByteTxRx(port, 2, 64, 1)
    assert bus.servo(2).torque
    assert ph.write1ByteTxOnly(port, 0xFE, 64, 0) == 0
    assert ser.tx_log[-1] == H("FFFFFD00FE06000340 00002E16".replace(" ", ""))
    assert not bus.servo(2).torque and not bus.out        # broadcast write: no reply


def test_p2_stuffed_status_is_decoded_by_the_sdk(p2):
    bus, ser, clock, port, ph, _ = p2
    bus.servo(1).mem[11] = 4                              # extended position mode
    bus.servo(1).set_present_ticks(-131073)               # int32 0xFFFDFFFF
    bus.host_write(H("FFFFFD0001070002840004001D15"))
    clock.advance(0.01)
    assert bus.host_read(100) == H("FFFFFD000109005500FFFFFDFDFFDA9E")
    value, comm, _ = ph.read4ByteTxRx(port, 1, 132)
    assert comm == 0 and value == 0xFFFDFFFF


def test_p2_receiver_loses_an_unstuffed_packet():
    """A real receiver takes an unstuffed FF FF FD for a header: the goal is lost."""
    s1 = servo(1, "XM430-W350", operating_mode=4)
    bus, ser, clock = make(tables.DXL2, [s1])
    bus.host_write(H("FFFFFD00010900037400FFFFFDFFCB05"))        # what the stock SDK sends
    assert s1.get("goal_position") != -131073 and bus.packets_lost == 1
    bus.host_write(H("FFFFFD0001 0A00037400FFFFFDFDFF23E5".replace(" ", "")))
    assert s1.get("goal_position") == -131073


def test_p2_broadcast_ping_and_fast_sync_read(p2):
    bus, ser, clock, port, ph, sdk = p2
    found, comm = ph.broadcastPing(port)
    assert comm == 0 and found == {1: [1030, 38], 2: [1020, 46]}
    bus.servo(1).set_present_ticks(2100)
    bus.servo(2).set_present_ticks(1900)
    sr = sdk.GroupSyncRead(port, ph, 132, 4)
    sr.addParam(1)
    sr.addParam(2)
    assert sr.fastSyncRead() == 0
    assert sr.getData(1, 132, 4) == 2100 and sr.getData(2, 132, 4) == 1900


def test_p2_eeprom_needs_torque_off_and_goal_limits(p2):
    bus, ser, clock, port, ph, _ = p2
    assert ph.write1ByteTxRx(port, 1, 9, 0) == (0, 0)      # return delay, torque off: fine
    ph.write1ByteTxRx(port, 1, 64, 1)
    assert ph.write1ByteTxRx(port, 1, 9, 10) == (0, 7)     # Access Error with torque on
    assert ph.write4ByteTxRx(port, 1, 116, 5000) == (0, 6)  # beyond Max Position Limit 4095: Data Limit


def test_p2_motion_at_profile_velocity_and_torque():
    s1 = servo(1, "XM430-W350")
    bus, ser, clock = make(tables.DXL2, [s1])
    s1.set_present_ticks(2048)
    bus.host_write(p2_packet(1, 0x03, bytes([112, 0]) + (100).to_bytes(4, "little")))   # profile velocity 100 units
    bus.host_write(p2_packet(1, 0x03, bytes([116, 0]) + (3048).to_bytes(4, "little")))  # goal, torque still off
    clock.advance(0.5)
    bus.host_write(p2_packet(1, 0x02, bytes([132, 0, 4, 0])))
    assert s1.present == 2048                                                            # no torque, no motion
    bus.host_write(p2_packet(1, 0x03, bytes([64, 0, 1])))
    clock.advance(0.5)
    bus.host_write(p2_packet(1, 0x02, bytes([132, 0, 4, 0])))
    v = 100 * 0.229 * 2 * 3.141592653589793 / 60 * 4096 / (2 * 3.141592653589793)       # ticks/s
    assert s1.present == pytest.approx(2048 + v * 0.5, rel=1e-3)


def test_p2_bus_watchdog_trips_and_refuses_goals():
    s1 = servo(1, "XM430-W350")
    bus, ser, clock = make(tables.DXL2, [s1])
    bus.host_write(p2_packet(1, 0x03, bytes([64, 0, 1])))
    bus.host_write(p2_packet(1, 0x03, bytes([98, 0, 5])))          # 100 ms
    clock.advance(0.05)
    bus.host_write(p2_packet(1, 0x02, bytes([98, 0, 1, 0])))
    assert not s1.watchdog_tripped
    clock.advance(0.2)
    bus.host_write(p2_packet(1, 0x02, bytes([98, 0, 1, 0])))
    assert s1.watchdog_tripped and s1.mem[98] == 0xFF and s1.get("profile_velocity") == 0
    assert s1.write(116, (100).to_bytes(4, "little"), clock.now_s()) == 4   # Data Range Error
    s1.write(98, b"\x00", clock.now_s())
    assert not s1.watchdog_tripped


def test_p2_alert_bit_in_status_packets():
    s1 = servo(1, "XM430-W350")
    bus, ser, clock = make(tables.DXL2, [s1], faults=Fault.parse("alert:id=1,error=overload"))
    bus.host_write(p2_packet(1, 0x02, bytes([70, 0, 1, 0])))
    clock.advance(0.01)
    reply = bus.host_read(100)
    assert reply[8] & 0x80 and reply[9] == 0x20                    # alert flag, Hardware Error Status = overload


# --------------------------------------------------------------------------- Protocol 1.0


@pytest.fixture
def p1():
    import dynamixel_sdk as sdk
    from dynamixel_sdk.protocol1_packet_handler import Protocol1PacketHandler

    s0, s1 = servo(0, "MX-28"), servo(1, "AX-12A", present_temperature=32)
    bus, ser, clock = make(tables.DXL1, [s0, s1])
    return bus, ser, clock, port_for(ser, clock, sdk), Protocol1PacketHandler(), sdk


def test_p1_ping_and_read_vectors(p1):
    bus, ser, clock, port, ph, sdk = p1
    model, comm, err = ph.ping(port, 1)
    assert ser.tx_log[-2] == H("FFFF010201FB") and (model, comm, err) == (12, 0, 0)
    bus.host_write(H("FFFF010201FB"))
    clock.advance(0.01)
    assert bus.host_read(100) == H("FFFF010200FC")
    value, comm, err = ph.read1ByteTxRx(port, 1, 43)
    assert ser.tx_log[-1] == H("FFFF010402 2B01CC".replace(" ", "")) and value == 32
    bus.host_write(H("FFFF0104022B01CC"))
    clock.advance(0.01)
    assert bus.host_read(100) == H("FFFF01030020DB")


def test_p1_sync_write_vector(p1):
    bus, ser, clock, port, ph, sdk = p1
    sw = sdk.GroupSyncWrite(port, ph, 30, 4)
    sw.addParam(0, [0x10, 0x00, 0x50, 0x01])
    sw.addParam(1, [0x20, 0x02, 0x60, 0x03])
    assert sw.txPacket() == 0
    assert ser.tx_log[-1] == H("FFFFFE0E831E0400100050010120026003 67".replace(" ", ""))
    assert bus.servo(0).get("goal_position") == 0x010 and bus.servo(1).get("goal_position") == 0x220
    assert bus.servo(1).get("moving_speed") == 0x360


def test_p1_angle_limit_error_bit(p1):
    bus, ser, clock, port, ph, sdk = p1
    comm, err = ph.write2ByteTxRx(port, 1, 30, 2000)           # AX range is 0..1023
    assert comm == 0 and err & 0x02


# --------------------------------------------------------------------------- Feetech


def test_sts_sync_write_and_read_vectors():
    import scservo_sdk as sdk

    s1, s2 = servo(1, "STS3215"), servo(2, "STS3215")
    bus, ser, clock = make(tables.STS, [s1, s2])
    port = port_for(ser, clock, sdk, feetech=True)
    ph = sdk.PacketHandler(0)
    sw = sdk.GroupSyncWrite(port, ph, 42, 6)
    sw.addParam(1, [0x00, 0x08, 0, 0, 0xE8, 0x03])
    sw.addParam(2, [0x00, 0x04, 0, 0, 0xE8, 0x03])
    sw.txPacket()
    assert ser.tx_log[-1] == H("FFFFFE12832A06010008 0000E803020004 0000E80357".replace(" ", ""))
    assert s1.get("goal_position") == 2048 and s2.get("goal_position") == 1024 and s1.get("goal_speed") == 1000
    s1.set_present_ticks(-100)                                 # sign-magnitude bit 15
    value, comm, err = ph.read2ByteTxRx(port, 1, 56)
    assert ser.tx_log[-1] == H("FFFF01040238 02BE".replace(" ", ""))
    assert comm == 0 and value == 0x8064 and sdk.SCS_TOHOST(value, 15) == -100
    sr = sdk.GroupSyncRead(port, ph, 56, 2)
    sr.addParam(1)
    sr.addParam(2)
    s2.set_present_ticks(3000)
    assert sr.txRxPacket() == 0 and sr.getData(2, 56, 2) == 3000


def test_scs_is_big_endian():
    import scservo_sdk as sdk

    s1 = servo(1, "SCS0009")
    bus, ser, clock = make(tables.SCS, [s1])
    port = port_for(ser, clock, sdk, feetech=True)
    ph = sdk.PacketHandler(1)
    try:
        s1.set_present_ticks(0x0123)
        assert s1.mem[56:58] == b"\x01\x23"
        value, comm, _ = ph.read2ByteTxRx(port, 1, 56)
        assert comm == 0 and value == 0x0123
        model, comm, _ = ph.ping(port, 1)
        assert comm == 0 and model == 1284
    finally:
        sdk.PacketHandler(0)                                   # the SDK's byte order is a module global


def test_feetech_corrupt_and_junk_faults():
    import scservo_sdk as sdk

    s1 = servo(1, "STS3215")
    bus, ser, clock = make(tables.STS, [s1], faults=Fault.parse("corrupt:id=1,count=1;junk:id=1,count=1"))
    port = port_for(ser, clock, sdk, feetech=True)
    ph = sdk.PacketHandler(0)
    _, comm, _ = ph.read2ByteTxRx(port, 1, 56)
    assert comm == sdk.COMM_RX_CORRUPT
    _, comm, _ = ph.read2ByteTxRx(port, 1, 56)
    assert comm == 0                                           # the SDK skips junk before a header


def test_fault_spec_parsing():
    f = Fault.parse("silent:id=5,after=2.5;drop:id=3,count=2,after_writes=10;vanish:after=1;latency:ms=40")
    assert [x.kind for x in f] == ["silent", "drop", "vanish", "latency"]
    assert f[0].servo_id == 5 and f[0].after_s == 2.5 and f[1].count == 2 and f[1].after_writes == 10
    assert f[3].latency_ms == 40
    from robodance.errors import InputError

    with pytest.raises(InputError):
        Fault.parse("explode:id=1")
    with pytest.raises(InputError):
        Fault.parse("drop:idd=1")


def test_p2_profile_velocity_above_the_velocity_limit_is_refused():
    s1 = servo(1, "XM430-W350", velocity_limit=100)
    bus, ser, clock = make(tables.DXL2, [s1])
    assert s1.write(112, (150).to_bytes(4, "little"), 0.0) == 6
    assert s1.write(112, (90).to_bytes(4, "little"), 0.0) == 0
