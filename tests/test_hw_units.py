"""Ticks <-> radians per joint (sign, offset, resolution), register codecs, control tables."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robodance.errors import ProfileError
from robodance.hardware import tables
from robodance.hardware.joint_map import JointMap
from robodance.robot.profile import load_profile, parse_profile

MODEL_NAMES = sorted(tables.MODELS)


def tiny_profile(model: str, *, sign=1, offset_deg=0.0, lo=-60.0, hi=60.0, kind=None, protocol=None, extra_bus=None):
    m = tables.model(model)
    if kind is None:
        kind, protocol = {tables.DXL2: ("dynamixel", 2.0), tables.DXL1: ("dynamixel", 1.0),
                          tables.STS: ("feetech", 0), tables.SCS: ("feetech", 1)}[m.protocol]
    raw = {
        "robot": {"name": "tiny", "mjcf": "none.xml"},
        "bus": {"kind": kind, "protocol": protocol, "baud": 1_000_000, **(extra_bus or {})},
        "joints": [
            {"name": "a", "group": "arms", "id": 1, "model": model, "sign": sign, "offset_deg": offset_deg,
             "min_deg": lo, "max_deg": hi, "max_velocity_rad_s": 3.0, "max_acceleration_rad_s2": 20.0},
            {"name": "b", "group": "arms", "id": 2, "model": model, "sign": -sign, "offset_deg": -offset_deg,
             "min_deg": lo, "max_deg": hi, "max_velocity_rad_s": 3.0, "max_acceleration_rad_s2": 20.0},
        ],
    }
    return parse_profile(raw)


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_every_tick_round_trips(name):
    m = tables.model(name)
    t = np.arange(m.min_tick, m.max_tick + 1)
    assert np.array_equal(m.rad_to_ticks(m.ticks_to_rad(t)), t)
    assert m.ticks_to_rad(m.center_tick) == 0.0


def test_degree_convention_is_360_over_4096():
    xm = tables.model("XM430-W350")
    assert xm.ticks_to_rad(2048 + 1024) == pytest.approx(math.pi / 2)   # a quarter turn is 1024 ticks
    ax = tables.model("AX-12A")
    assert ax.ticks_to_rad(1024) - ax.ticks_to_rad(0) == pytest.approx(math.radians(300.0))


@settings(max_examples=200, deadline=None)
@given(name=st.sampled_from(MODEL_NAMES), sign=st.sampled_from([1, -1]),
       offset_deg=st.floats(-20, 20), frac=st.lists(st.floats(0, 1), min_size=2, max_size=2),
       cal_deg=st.floats(-10, 10))
def test_joint_ticks_joint_round_trip(name, sign, offset_deg, frac, cal_deg):
    p = tiny_profile(name, sign=sign, offset_deg=offset_deg)
    jm = JointMap.from_profile(p, calibration_rad={"a": math.radians(cal_deg)})
    lo = np.array([j.min_rad for j in p.joints])
    hi = np.array([j.max_rad for j in p.joints])
    q = lo + (hi - lo) * np.array(frac)
    back = jm.from_ticks(jm.to_ticks(q))
    half_tick = 0.5 / np.array([m.ticks_per_rad for m in jm.models])
    assert np.all(np.abs(back - q) <= half_tick + 1e-12)
    # ticks -> joint -> ticks is exact
    t = jm.to_ticks(q)
    assert np.array_equal(jm.to_ticks(jm.from_ticks(t)), t)


def test_sign_and_offset_direction():
    p = tiny_profile("XM430-W350", sign=-1, offset_deg=10.0)
    jm = JointMap.from_profile(p)
    t = jm.to_ticks(np.radians([20.0, 20.0]))
    # joint a: servo = -20 + 10 = -10 deg; joint b: sign +1, offset -10: servo = 20 - 10 = +10 deg
    assert t.tolist() == [2048 - round(10 / 360 * 4096), 2048 + round(10 / 360 * 4096)]


@given(v=st.integers(-0x7FFF, 0x7FFF))
def test_sign_magnitude_matches_the_feetech_sdk(v):
    from scservo_sdk import SCS_TOHOST, SCS_TOSCS

    sts = tables.model("STS3215")
    raw = sts.encode(v, 2, signed_kind="sm15")
    assert int.from_bytes(bytes(raw), "little") == SCS_TOSCS(v, 15)
    assert sts.decode(raw, signed_kind="sm15") == SCS_TOHOST(SCS_TOSCS(v, 15), 15) == v


@given(v=st.integers(-(1 << 31), (1 << 31) - 1))
def test_int32_two_complement(v):
    xm = tables.model("XM430-W350")
    assert xm.decode(xm.encode(v, 4, signed_kind="int"), signed_kind="int") == v


def test_scs_positions_are_big_endian():
    scs = tables.model("SCS0009")
    assert scs.encode_position(0x0123) == [0x01, 0x23]
    assert tables.model("STS3215").encode_position(0x0123) == [0x23, 0x01]


def test_builtin_profiles_map_into_their_servos():
    for name in ("op3", "sts_kit"):
        p = load_profile(name)
        jm = JointMap.from_profile(p)
        lo = jm.to_ticks(np.array([j.min_rad for j in p.joints]))
        hi = jm.to_ticks(np.array([j.max_rad for j in p.joints]))
        for m, a, b in zip(jm.models, lo, hi):
            assert m.min_tick <= min(a, b) and max(a, b) <= m.max_tick


def test_limits_outside_the_servo_range_are_refused():
    p = tiny_profile("AX-12A", lo=-160.0, hi=60.0)       # AX spans +-150 deg
    with pytest.raises(ProfileError, match="outside the AX-12A range"):
        JointMap.from_profile(p)


def test_wrong_protocol_model_is_refused():
    p = tiny_profile("STS3215", kind="dynamixel", protocol=2.0)
    with pytest.raises(ProfileError, match="speaks sts"):
        JointMap.from_profile(p)


def test_bus_spec_streaming_fields_parse_with_defaults():
    p = tiny_profile("XM430-W350")
    assert p.bus.return_delay_us == 0 and p.bus.watchdog_ms == 100
    assert p.bus.max_clamp_change_rad == pytest.approx(math.radians(10.0))
    q = tiny_profile("XM430-W350", extra_bus={"watchdog_ms": 0, "max_clamp_change_deg": 5, "sit_pose_deg": {"a": 10}})
    assert q.bus.watchdog_ms == 0 and q.bus.sit_pose_rad == (("a", math.radians(10)),)
    with pytest.raises(ProfileError, match="unknown joints"):
        tiny_profile("XM430-W350", extra_bus={"sit_pose_deg": {"zz": 1}})


def test_tables_agree_with_the_sdk_model_files():
    """X-series addresses against dynamixel-sdk's machine-readable control tables."""
    from pathlib import Path

    import dynamixel_easy_sdk

    base = Path(dynamixel_easy_sdk.__file__).parent / "control_table"
    files = {"XM430-W350": "xm430_w350.model", "XL430-W250": "xl430_w250.model", "XL330-M288": "xl330_m288.model",
             "XM430-W210": "xm430_w210.model", "XL330-M077": "xl330_m077.model"}
    names = {"Model Number": "model_number", "Return Delay Time": "return_delay", "Operating Mode": "operating_mode",
             "Torque Enable": "torque_enable", "Hardware Error Status": "hardware_error_status",
             "Profile Acceleration": "profile_acceleration", "Profile Velocity": "profile_velocity",
             "Goal Position": "goal_position", "Present Position": "present_position",
             "Present Input Voltage": "present_voltage", "Present Temperature": "present_temperature",
             "Max Position Limit": "max_position_limit", "Min Position Limit": "min_position_limit",
             "Bus Watchdog": "bus_watchdog", "BUS Watchdog": "bus_watchdog", "Drive Mode": "drive_mode"}
    numbers = {}
    for line in (base / "dynamixel.model").read_text().splitlines()[1:]:
        num, fname = line.split("\t")
        numbers[fname] = int(num)
    for model_name, fname in files.items():
        m = tables.model(model_name)
        assert numbers[fname] == m.model_number
        text = (base / fname).read_text().split("[control table]")[1]
        seen = 0
        for line in text.strip().splitlines()[1:]:
            addr, size, name = line.split("\t")
            if name in names:
                r = m.reg(names[name])
                assert (r.addr, r.size) == (int(addr), int(size)), (model_name, name)
                seen += 1
        assert seen >= 14
