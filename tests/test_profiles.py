"""Every robot profile goes through the same checks (DESIGN.md §5)."""

from __future__ import annotations

import math

import pytest

from robodance.errors import ProfileError
from tests.conftest import REPO
from robodance.robot.profile import builtin_profiles, load_profile, parse_profile

PROFILES = builtin_profiles()

# Position range a servo can represent (rad): X-series/STS 4096 ticks per turn centred at 2048.
SERVO_SPAN_RAD = {"XM430-W350": math.pi, "STS3215": math.pi}


def test_there_are_two_builtin_robots():
    assert {"op3", "sts_kit"} <= set(PROFILES)


@pytest.mark.parametrize("name", PROFILES)
def test_profile_is_consistent(name):
    p = load_profile(name)
    assert p.name == name
    assert len(set(p.joint_names)) == p.n_joints
    assert len({j.servo_id for j in p.joints}) == p.n_joints
    for j, stand in zip(p.joints, p.stand_pose_rad):
        assert j.min_rad < j.max_rad
        assert j.min_rad <= stand <= j.max_rad
        span = SERVO_SPAN_RAD.get(j.servo_model, math.pi)
        # servo = sign * joint + offset must stay inside what the servo can represent
        for q in (j.min_rad, j.max_rad):
            assert abs(j.sign * q + j.offset_rad) < span, (j.name, q)
        assert 0 < j.max_velocity_rad_s < 10 and 0 < j.max_acceleration_rad_s2 < 1000
    assert p.mjcf_path().is_file(), f"{name}: MJCF {p.mjcf_path()} missing"


@pytest.mark.parametrize("name", PROFILES)
def test_profile_joint_names_match_its_mjcf(name):
    mujoco = pytest.importorskip("mujoco")
    p = load_profile(name)
    m = mujoco.MjModel.from_xml_path(str(p.mjcf_path()))
    hinge = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(m.njnt)
             if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert set(p.joint_names) == set(hinge)
    for j in p.joints:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j.name)
        assert m.jnt_limited[jid]
        lo, hi = m.jnt_range[jid]
        assert lo == pytest.approx(j.min_rad, abs=1e-3) and hi == pytest.approx(j.max_rad, abs=1e-3)


def _minimal(**over):
    raw = {
        "robot": {"name": "t", "mjcf": "op3.xml"},
        "bus": {"kind": "dynamixel", "protocol": 2.0, "baud": 1000000},
        "joints": [{"name": "a", "group": "arms", "id": 1, "model": "XM430-W350", "min_deg": -10, "max_deg": 10,
                    "max_velocity_rad_s": 3.0, "max_acceleration_rad_s2": 20.0}],
    }
    raw["joints"][0].update(over)
    return raw


@pytest.mark.parametrize("over, needle", [
    ({"min_deg": 10, "max_deg": -10}, "inverted"),
    ({"max_velocity_rad_s": 0}, "positive"),
    ({"sign": 2}, "sign"),
    ({"group": "tail"}, "group"),
    ({"id": 300}, "servo id"),
    ({"stand_deg": 40}, "outside"),
    ({"offset_deg": float("nan")}, "finite"),
    ({"min_deg": float("-inf")}, "finite"),
    ({"max_deg": 1e6}, "between"),
    ({"sign": True}, "sign"),
    ({"ofset_deg": 30}, "did you mean 'offset_deg'"),
    ({"id": 1.5}, "servo id"),
])
def test_bad_profiles_are_refused_with_a_reason(over, needle):
    with pytest.raises(ProfileError, match=needle):
        parse_profile(_minimal(**over))


@pytest.mark.parametrize("bus, needle", [
    ({"baud": -5}, "baud"),
    ({"baud": 1.7}, "baud"),
    ({"protocol": 7}, "protocol"),
    ({"rate_hz": 0}, "rate_hz"),
    ({"rate_hz": float("nan")}, "finite"),
    ({"ramp_speed_rad_s": float("inf")}, "finite"),
    ({"command_lead_ms": -5}, "command_lead_ms"),
    ({"command_lead_ms": 900}, "command_lead_ms"),
    ({"bauds": 1000000}, "did you mean 'baud'"),
])
def test_bad_bus_settings_are_refused(bus, needle):
    raw = _minimal()
    raw["bus"].update(bus)
    with pytest.raises(ProfileError, match=needle):
        parse_profile(raw)


def test_a_profile_whose_model_file_is_missing_is_refused(tmp_path):
    src = (REPO / "hardware" / "op3.toml").read_text().replace('mjcf = "op3.xml"', 'mjcf = "nosuch.xml"')
    p = tmp_path / "nomodel.toml"
    p.write_text(src)
    with pytest.raises(ProfileError, match="does not exist"):
        load_profile(p)


def test_missing_key_and_bad_toml(tmp_path):
    raw = _minimal()
    del raw["joints"][0]["min_deg"]
    with pytest.raises(ProfileError, match="min_deg"):
        parse_profile(raw)
    p = tmp_path / "x.toml"
    p.write_text("[robot\nname=")
    with pytest.raises(ProfileError, match="not valid TOML"):
        load_profile(p)


@pytest.mark.parametrize("old,new,needle", [
    ('model = "XM430-W350"', 'model = "XM999"', "unknown servo model 'XM999'"),
    ("max_velocity_rad_s = 3.3", "max_velocity_rad_s = 1e9", "faster than its XM430-W350 can turn"),
])
def test_a_profile_its_servos_cannot_follow_is_refused_without_a_port(tmp_path, old, new, needle):
    """The same checks with or without a port: a dry run must not pass what the bus would refuse."""
    src = (REPO / "hardware" / "op3.toml").read_text()
    assert old in src
    p = tmp_path / "bad.toml"
    p.write_text(src.replace(old, new, 1))
    with pytest.raises(ProfileError, match=needle):
        load_profile(p)


def test_limits_outside_the_servo_range_are_refused_without_a_port(tmp_path):
    src = (REPO / "hardware" / "op3.toml").read_text()
    i = src.index("min_deg")                 # the first joint's limits, far past an XM430's +-180 deg
    j = src.index("\n", src.index("max_deg", i))
    head = src[:i] + "min_deg = -200.0\nmax_deg = 200.0" + src[j:]
    p = tmp_path / "wide.toml"
    p.write_text(head)
    with pytest.raises(ProfileError, match="outside the XM430-W350 range"):
        load_profile(p)


def _op3_with_model(tmp_path, edit_xml):
    """A copy of the op3 profile whose model is sim/op3.xml edited by ``edit_xml``."""
    xml = (REPO / "sim" / "op3.xml").read_text()
    (tmp_path / "m.xml").write_text(edit_xml(xml))
    src = (REPO / "hardware" / "op3.toml").read_text().replace('mjcf = "op3.xml"', 'mjcf = "m.xml"', 1)
    p = tmp_path / "p.toml"
    p.write_text(src)
    return load_profile(p)


def test_a_profile_range_wider_than_its_model_is_refused(tmp_path):
    """The model's stops are the robot's: a dance planned for a wider range drives the joint into
    them. It was a log warning; check passed (WARN) and play streamed it (QA, session 12)."""
    from robodance.sim.simulate import check_model

    old = '<joint name="l_el" axis="1 0 0" range="-1.570796327 1.570796327"/>'
    prof = _op3_with_model(tmp_path, lambda x: x.replace(old, old.replace("-1.570796327 1.570796327", "-0.6 0.6")))
    with pytest.raises(ProfileError, match=r"joint 'l_el' may move -90.0..90.0 deg in the profile, but its model .* "
                                           r"stops it at -34.4..34.4 deg"):
        check_model(prof)


@pytest.mark.parametrize("actuator", ['<motor name="l_el" joint="l_el"/>',
                                      '<velocity name="l_el" joint="l_el" kv="1"/>',
                                      '<intvelocity name="l_el" joint="l_el" kp="10" actrange="-3 3"/>',
                                      '<position name="l_el" joint="l_el" class="robot" gear="2"/>',
                                      '<position name="l_el" joint="l_el" class="robot" gear="-1"/>',
                                      '<general name="l_el" joint="l_el" gainprm="21.1" biasprm="5 -21.1 0" '
                                      'biastype="affine"/>'])
def test_a_model_whose_actuator_is_not_a_position_servo_is_refused(tmp_path, actuator):
    """A <motor> or <velocity> actuator reads the position goal as a torque or a speed; the
    simulation then failed on self-collision or tracking instead of saying why (QA, session 12); a
    gear other than 1 settles at goal / gear (a 1 s hold tracked half the goal and PASSed), an
    integrating actuator reads it as a speed (review, session 12)."""
    from robodance.sim.simulate import check_model

    old = '<position name="l_el" joint="l_el" class="robot"/>'
    prof = _op3_with_model(tmp_path, lambda x: x.replace(old, actuator))
    with pytest.raises(ProfileError, match="the actuator of joint 'l_el' .* is not a position servo"):
        check_model(prof)
    check_model(_op3_with_model(tmp_path, lambda x: x))          # the unedited copy loads


def test_a_joint_with_two_actuators_is_refused_by_name(tmp_path):
    """A damper beside the servo was refused as 'actuates joints the profile does not list: l_el'."""
    from robodance.sim.simulate import check_model

    old = '<position name="l_el" joint="l_el" class="robot"/>'
    prof = _op3_with_model(tmp_path, lambda x: x.replace(old, old + '<velocity name="l_el_d" joint="l_el" kv="1"/>'))
    with pytest.raises(ProfileError, match="joint 'l_el' has 2 actuators"):
        check_model(prof)


def test_a_profile_that_leaves_out_an_actuated_joint_is_refused(tmp_path):
    """Dropping a joint from the profile would leave its servo uncommanded on the robot."""
    import numpy as np

    from robodance.sim.simulate import simulate
    from robodance.types import JointTrajectory

    src = (REPO / "hardware" / "op3.toml").read_text()
    i = src.index('[[joints]]\nname = "l_el"')
    j = src.index("[[joints]]", i + 1)
    p = tmp_path / "no_elbow.toml"
    p.write_text(src[:i] + src[j:])
    prof = load_profile(p)
    assert "l_el" not in prof.joint_names
    traj = JointTrajectory(prof.joint_names, 50.0, np.tile(np.array(prof.stand_pose_rad), (10, 1)))
    with pytest.raises(ProfileError, match=r"actuates joints the profile does not list: \['l_el'\]"):
        simulate(traj, prof, settle_s=0.1)


def test_a_watchdog_on_servos_without_one_is_refused_not_ignored():
    """Feetech (and Protocol 1.0) servos have no bus watchdog: a watchdog_ms set for them was
    silently ignored, and the user counted on a stop the servos never make."""
    raw = _minimal(model="STS3215")
    raw["bus"].update(kind="feetech", protocol=0, watchdog_ms=50)
    with pytest.raises(ProfileError, match="STS3215 servos have no bus watchdog"):
        parse_profile(raw)
    raw["bus"]["watchdog_ms"] = 0                       # 'off' is what they do anyway
    parse_profile(raw)
    raw = _minimal()
    raw["bus"]["watchdog_ms"] = 50                       # X series: kept
    assert parse_profile(raw).bus.watchdog_ms == 50


def test_a_servo_model_in_any_case_is_stored_as_the_tables_spell_it():
    """Written "sts3215", the model passed the profile check but missed every exact lookup after
    it: the simulation's stall-torque cap (PASS on 10x the real torque) and the watchdog refusal
    (QA, session 12)."""
    from robodance.hardware.tables import STALL_TORQUE_NM

    raw = _minimal(model="sts3215")
    raw["bus"].update(kind="feetech", protocol=0)
    p = parse_profile(raw)
    assert p.joints[0].servo_model == "STS3215" and "STS3215" in STALL_TORQUE_NM
    raw["bus"]["watchdog_ms"] = 50
    with pytest.raises(ProfileError, match="STS3215 servos have no bus watchdog"):
        parse_profile(raw)
    with pytest.raises(ProfileError, match="joint 'a': unknown servo model 'xm999'"):
        parse_profile(_minimal(model="xm999"))


def test_a_byte_order_mark_is_no_error_and_a_misplaced_key_is_named(tmp_path):
    src = (REPO / "hardware" / "op3.toml").read_text()
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + src.encode())           # some editors save one: 'not valid TOML (line 1)'
    assert load_profile(p).name == "op3"
    raw = _minimal()
    raw["bus"]["joints"] = 5                                 # 'joints = 5' written under [bus]
    del raw["joints"]
    with pytest.raises(ProfileError, match=r"\[bus\]: unknown key 'joints'"):
        parse_profile(raw)
