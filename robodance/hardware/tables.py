"""Control tables of the supported servo models (addresses, sizes, units, encodings).

Sources (servo-buses.md §3): the ROBOTIS e-Manual and the ``.model`` files of
dynamixel-sdk 4.x (``dynamixel_easy_sdk/control_table``) for the X series, the
e-Manual for the Protocol 1.0 AX-12A and MX-28 (firmware 1.0), and the official
Feetech SDK constants plus huggingface/lerobot ``motors/feetech/tables.py`` for the
STS3215 and SCS0009 (entries only in LeRobot are marked [L]). Only the registers
robodance reads or writes are listed; the emulator keeps the whole memory.

Ticks exist only here and in the bus drivers: :meth:`ServoModel.rad_to_ticks` and
:meth:`ServoModel.ticks_to_rad` convert the *servo* angle (0 rad = the centre tick);
the joint convention (sign, offset, calibration) lives in ``joint_map``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from robodance.errors import ProfileError

# Wire protocols. Each bus speaks exactly one.
DXL2 = "dxl2"      # Dynamixel Protocol 2.0 (CRC-16, byte stuffing)
DXL1 = "dxl1"      # Dynamixel Protocol 1.0 (checksum)
STS = "sts"        # Feetech SMS/STS (P1-style framing, little-endian, sign-magnitude)
SCS = "scs"        # Feetech SCS (P1-style framing, big-endian, unsigned)

_RPM = 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class Register:
    addr: int
    size: int           # bytes: 1, 2 or 4


@dataclass(frozen=True)
class ServoModel:
    """One servo model: its registers and the units of the values robodance uses.

    Position: ``servo_rad = (ticks - center_tick) * span_rad / resolution``.
    ``position_encoding``: "int32" (two's complement, X series), "uint16" (P1, SCS),
    "sm15" (sign-magnitude with the sign in bit 15, STS/SMS).
    """

    name: str
    protocol: str                     # DXL2 | DXL1 | STS | SCS
    model_number: int
    resolution: int                   # ticks over span_rad
    span_rad: float
    center_tick: int
    min_tick: int                     # goal range in position mode
    max_tick: int
    position_encoding: str
    byteorder: str                    # "little" | "big" (multi-byte registers)
    max_speed_rad_s: float            # no-load speed at nominal voltage (emulator dynamics)
    speed_unit_rad_s: float           # one unit of the speed register (profile velocity / moving / goal speed)
    speed_register: str               # which register caps the speed
    speed_max_units: int
    accel_unit_rad_s2: float = 0.0    # one unit of the acceleration register (0: none)
    accel_register: str = ""
    accel_max_units: int = 0
    voltage_unit_v: float = 0.1
    eeprom_end: int = 0               # addresses below this are EEPROM (X: torque off to write)
    has_watchdog: bool = False
    registers: dict[str, Register] = field(default_factory=dict)
    defaults: dict[str, int] = field(default_factory=dict)   # emulator power-on values

    @property
    def ticks_per_rad(self) -> float:
        return self.resolution / self.span_rad

    def reg(self, name: str) -> Register:
        try:
            return self.registers[name]
        except KeyError:
            raise KeyError(f"servo model {self.name} has no register {name!r}") from None

    def has(self, name: str) -> bool:
        return name in self.registers

    # ---- position -----------------------------------------------------------
    def rad_to_ticks(self, servo_rad: np.ndarray | float) -> np.ndarray:
        """Servo angle (rad, any shape) -> nearest tick (int64, same shape)."""
        return np.rint(self.center_tick + np.asarray(servo_rad, dtype=np.float64) * self.ticks_per_rad).astype(np.int64)

    def ticks_to_rad(self, ticks: np.ndarray | int) -> np.ndarray:
        """Ticks (any shape) -> servo angle (rad, float64)."""
        return (np.asarray(ticks, dtype=np.float64) - self.center_tick) / self.ticks_per_rad

    def tick_range_rad(self) -> tuple[float, float]:
        """Servo-angle range reachable in position mode, rad."""
        return float(self.ticks_to_rad(self.min_tick)), float(self.ticks_to_rad(self.max_tick))

    # ---- raw register codecs (wire <-> int) ---------------------------------
    def encode(self, value: int, size: int, *, signed_kind: str | None = None) -> list[int]:
        """Integer -> register bytes. ``signed_kind`` overrides the encoding of signed values
        ("int" two's complement, "sm15" sign-magnitude bit 15, None unsigned)."""
        value = int(value)
        if signed_kind == "sm15":
            if abs(value) > 0x7FFF:
                raise ValueError(f"{value} does not fit a sign-magnitude 15-bit register")
            value = (-value) | 0x8000 if value < 0 else value
        elif value < 0:
            value &= (1 << (8 * size)) - 1       # two's complement
        if not 0 <= value < (1 << (8 * size)):
            raise ValueError(f"{value} does not fit {size} bytes")
        return list(value.to_bytes(size, self.byteorder))

    def decode(self, data: bytes | list[int], *, signed_kind: str | None = None) -> int:
        value = int.from_bytes(bytes(data), self.byteorder)
        size = len(data)
        if signed_kind == "sm15":
            return -(value & 0x7FFF) if value & 0x8000 else value
        if signed_kind == "int" and value >= 1 << (8 * size - 1):
            return value - (1 << (8 * size))
        return value

    @property
    def position_signed_kind(self) -> str | None:
        return {"int32": "int", "sm15": "sm15", "uint16": None}[self.position_encoding]

    def encode_position(self, ticks: int) -> list[int]:
        size = self.reg("goal_position").size
        return self.encode(int(ticks), size, signed_kind=self.position_signed_kind)

    def decode_position(self, data: bytes | list[int]) -> int:
        return self.decode(data, signed_kind=self.position_signed_kind)


def _xseries(name: str, number: int, speed_rpm: float, *, current: bool) -> ServoModel:
    regs = {
        "model_number": Register(0, 2), "firmware": Register(6, 1), "id": Register(7, 1),
        "baud_rate": Register(8, 1), "return_delay": Register(9, 1), "drive_mode": Register(10, 1),
        "operating_mode": Register(11, 1), "homing_offset": Register(20, 4),
        "temperature_limit": Register(31, 1), "max_voltage_limit": Register(32, 2),
        "min_voltage_limit": Register(34, 2), "velocity_limit": Register(44, 4),
        "max_position_limit": Register(48, 4), "min_position_limit": Register(52, 4),
        "shutdown": Register(63, 1), "torque_enable": Register(64, 1), "status_return_level": Register(68, 1),
        "hardware_error_status": Register(70, 1), "bus_watchdog": Register(98, 1),
        "profile_acceleration": Register(108, 4), "profile_velocity": Register(112, 4),
        "goal_position": Register(116, 4), "moving": Register(122, 1),
        ("present_current" if current else "present_load"): Register(126, 2),
        "present_velocity": Register(128, 4), "present_position": Register(132, 4),
        "present_voltage": Register(144, 2), "present_temperature": Register(146, 1),
    }
    return ServoModel(
        name=name, protocol=DXL2, model_number=number, resolution=4096, span_rad=2 * math.pi,
        center_tick=2048, min_tick=0, max_tick=4095, position_encoding="int32", byteorder="little",
        max_speed_rad_s=speed_rpm * _RPM, speed_unit_rad_s=0.229 * _RPM, speed_register="profile_velocity",
        speed_max_units=32767, accel_unit_rad_s2=214.577 * 2 * math.pi / 3600.0,
        accel_register="profile_acceleration", accel_max_units=32767, eeprom_end=64, has_watchdog=True,
        registers=regs,
        defaults={"model_number": number, "firmware": 46, "baud_rate": 1, "return_delay": 250,
                  "operating_mode": 3, "temperature_limit": 72 if current else 72,
                  "max_voltage_limit": 160 if current else 140, "min_voltage_limit": 95 if current else 60,
                  "velocity_limit": int(speed_rpm / 0.229), "max_position_limit": 4095, "min_position_limit": 0,
                  "shutdown": 52, "status_return_level": 2, "present_voltage": 120, "present_temperature": 30},
    )


def _p1(name: str, number: int, *, resolution: int, span_deg: float, speed_rpm: float,
        unit_rpm: float, mx: bool) -> ServoModel:
    regs = {
        "model_number": Register(0, 2), "firmware": Register(2, 1), "id": Register(3, 1),
        "baud_rate": Register(4, 1), "return_delay": Register(5, 1),
        "min_position_limit": Register(6, 2), "max_position_limit": Register(8, 2),   # CW / CCW angle limits
        "temperature_limit": Register(11, 1), "min_voltage_limit": Register(12, 1),
        "max_voltage_limit": Register(13, 1), "max_torque": Register(14, 2),
        "status_return_level": Register(16, 1), "alarm_led": Register(17, 1), "shutdown": Register(18, 1),
        "torque_enable": Register(24, 1), "goal_position": Register(30, 2), "moving_speed": Register(32, 2),
        "torque_limit": Register(34, 2), "present_position": Register(36, 2), "present_speed": Register(38, 2),
        "present_load": Register(40, 2), "present_voltage": Register(42, 1),
        "present_temperature": Register(43, 1), "moving": Register(46, 1),
    }
    if mx:
        regs["goal_acceleration"] = Register(73, 1)
    return ServoModel(
        name=name, protocol=DXL1, model_number=number, resolution=resolution, span_rad=math.radians(span_deg),
        center_tick=resolution // 2, min_tick=0, max_tick=resolution - 1, position_encoding="uint16",
        byteorder="little", max_speed_rad_s=speed_rpm * _RPM, speed_unit_rad_s=unit_rpm * _RPM,
        speed_register="moving_speed", speed_max_units=1023, voltage_unit_v=0.1, registers=regs,
        defaults={"model_number": number, "firmware": 36, "baud_rate": 1 if not mx else 34, "return_delay": 250,
                  "min_position_limit": 0, "max_position_limit": resolution - 1, "temperature_limit": 70,
                  "min_voltage_limit": 60, "max_voltage_limit": 140, "max_torque": 1023,
                  "status_return_level": 2, "alarm_led": 36, "shutdown": 36, "torque_limit": 1023,
                  "present_voltage": 120, "present_temperature": 30},
    )


def _feetech(name: str, number: int, *, sts: bool) -> ServoModel:
    regs = {
        "model_number": Register(3, 2), "id": Register(5, 1), "baud_rate": Register(6, 1),
        "return_delay": Register(7, 1), "min_position_limit": Register(9, 2), "max_position_limit": Register(11, 2),
        "torque_enable": Register(40, 1), "goal_position": Register(42, 2), "goal_time": Register(44, 2),
        "goal_speed": Register(46, 2), "present_position": Register(56, 2), "present_speed": Register(58, 2),
        "present_load": Register(60, 2), "present_voltage": Register(62, 1), "present_temperature": Register(63, 1),
        "moving": Register(66, 1),
    }
    if sts:
        regs.update({
            "status_return_level": Register(8, 1),           # [L]
            "temperature_limit": Register(13, 1), "max_voltage_limit": Register(14, 1),   # [L]
            "min_voltage_limit": Register(15, 1),            # [L]
            "homing_offset": Register(31, 2), "mode": Register(33, 1), "acceleration": Register(41, 1),
            "lock": Register(55, 1), "status": Register(65, 1),  # status [L]
            "present_current": Register(69, 2),
        })
        return ServoModel(
            name=name, protocol=STS, model_number=number, resolution=4096, span_rad=2 * math.pi,
            center_tick=2048, min_tick=0, max_tick=4095, position_encoding="sm15", byteorder="little",
            max_speed_rad_s=4.7, speed_unit_rad_s=2 * math.pi / 4096, speed_register="goal_speed",
            speed_max_units=3400, accel_unit_rad_s2=100 * 2 * math.pi / 4096, accel_register="acceleration",
            accel_max_units=254, registers=regs,
            defaults={"model_number": number, "baud_rate": 0, "return_delay": 250, "status_return_level": 1,
                      "min_position_limit": 0, "max_position_limit": 4095, "temperature_limit": 70,
                      "max_voltage_limit": 140, "min_voltage_limit": 40, "lock": 1,
                      "present_voltage": 120, "present_temperature": 30},
        )
    regs["lock"] = Register(48, 1)
    return ServoModel(
        name=name, protocol=SCS, model_number=number, resolution=1024, span_rad=math.radians(300.0),
        center_tick=512, min_tick=0, max_tick=1023, position_encoding="uint16", byteorder="big",
        max_speed_rad_s=6.98, speed_unit_rad_s=math.radians(300.0) / 1024,   # [unconfirmed]
        speed_register="goal_speed", speed_max_units=1500, registers=regs,
        defaults={"model_number": number, "baud_rate": 0, "return_delay": 250, "min_position_limit": 0,
                  "max_position_limit": 1023, "lock": 1, "present_voltage": 60, "present_temperature": 30},
    )


MODELS: dict[str, ServoModel] = {
    m.name: m
    for m in (
        _xseries("XM430-W350", 1020, 46.0, current=True),
        _xseries("XM430-W210", 1030, 77.0, current=True),
        _xseries("XL430-W250", 1060, 57.0, current=False),
        _xseries("XL330-M288", 1200, 103.0, current=True),
        _xseries("XL330-M077", 1190, 383.0, current=True),
        _p1("AX-12A", 12, resolution=1024, span_deg=300.0, speed_rpm=59.0, unit_rpm=0.111, mx=False),
        _p1("MX-28", 29, resolution=4096, span_deg=360.0, speed_rpm=55.0, unit_rpm=0.114, mx=True),
        _feetech("STS3215", 777, sts=True),
        _feetech("SCS0009", 1284, sts=False),
    )
}

#: Stall torque (N*m) at each model's recommended voltage, from the datasheets (ROBOTIS e-Manual
#: specification tables; Feetech's STS3215 12 V spec, 30 kg*cm; ../shared/reference/retargeting-and-safety.md
#: section 6 for XM430, XL330, XL430 and STS3215). The simulation's actuators may be no stronger than this
#: (sim/simulate.py). Models missing here are not in those sources: the simulation keeps the MJCF's limit
#: and says so.
STALL_TORQUE_NM: dict[str, float] = {
    "XM430-W350": 4.1,     # 12 V
    "XL430-W250": 1.4,     # 11.1 V
    "XL330-M288": 0.52,    # 5 V
    "XL330-M077": 0.215,   # 5 V
    "AX-12A": 1.5,         # 12 V
    "MX-28": 2.5,          # 12 V
    "STS3215": 2.94,       # 12 V (C018)
}

# Hardware error flags, per protocol: bit -> name.
# X series Hardware Error Status (70) bits; the status-packet error byte carries 0x80 (alert).
DXL2_HW_ERROR_BITS = {0: "input voltage", 2: "overheating", 3: "motor encoder", 4: "electrical shock", 5: "overload"}
DXL2_ALERT = 0x80
# Protocol 1.0 status error byte.
DXL1_ERROR_BITS = {0: "input voltage", 1: "angle limit", 2: "overheating", 3: "range", 4: "checksum",
                   5: "overload", 6: "instruction"}
DXL1_HARDWARE_MASK = 0x01 | 0x04 | 0x20        # voltage, overheat, overload
# Feetech status error byte (and STS Status register 65).
FEETECH_ERROR_BITS = {0: "input voltage", 1: "angle sensor", 2: "overheating", 3: "over-current", 5: "overload"}
FEETECH_HARDWARE_MASK = 0x01 | 0x02 | 0x04 | 0x08 | 0x20


def error_names(bits: int, table: dict[int, str]) -> tuple[str, ...]:
    return tuple(name for b, name in sorted(table.items()) if bits & (1 << b))


def model(name: str) -> ServoModel:
    """The ServoModel called ``name`` (case-insensitive)."""
    for k, m in MODELS.items():
        if k.lower() == str(name).lower():
            return m
    raise ProfileError(f"unknown servo model {name!r}; supported: {', '.join(MODELS)}")


def model_by_number(protocol: str, number: int) -> ServoModel | None:
    for m in MODELS.values():
        if m.protocol == protocol and m.model_number == number:
            return m
    return None


def protocol_of(kind: str, protocol: float) -> str:
    """Map a profile's BusSpec (kind, protocol) to one of DXL2/DXL1/STS/SCS."""
    if kind == "dynamixel":
        if protocol == 2.0:
            return DXL2
        if protocol == 1.0:
            return DXL1
        raise ProfileError(f"Dynamixel protocol must be 1.0 or 2.0, found {protocol}")
    if kind == "feetech":
        if protocol == 0:
            return STS
        if protocol == 1:
            return SCS
        raise ProfileError(f"Feetech protocol must be 0 (STS/SMS) or 1 (SCS), found {protocol}")
    raise ProfileError(f"unknown bus kind {kind!r}")
