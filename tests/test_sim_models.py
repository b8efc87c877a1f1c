"""The built-in MJCF robots: compile, names, axes, ranges, masses, standing geometry."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from robodance.robot.profile import load_profile
from robodance.sim import build_mjcf

ROBOTS = ["op3", "sts_kit"]

# The ROBOTIS OP3 axis table (retargeting-and-safety.md section 7), typed in again here
# on purpose so the test does not trust the generator's own table.
OP3_AXES = {
    "head_pan": (0, 0, 1), "head_tilt": (0, -1, 0),
    "l_sho_pitch": (0, 1, 0), "l_sho_roll": (-1, 0, 0), "l_el": (1, 0, 0),
    "r_sho_pitch": (0, -1, 0), "r_sho_roll": (-1, 0, 0), "r_el": (1, 0, 0),
    "l_hip_yaw": (0, 0, -1), "l_hip_roll": (-1, 0, 0), "l_hip_pitch": (0, 1, 0),
    "l_knee": (0, 1, 0), "l_ank_pitch": (0, -1, 0), "l_ank_roll": (1, 0, 0),
    "r_hip_yaw": (0, 0, -1), "r_hip_roll": (-1, 0, 0), "r_hip_pitch": (0, -1, 0),
    "r_knee": (0, -1, 0), "r_ank_pitch": (0, 1, 0), "r_ank_roll": (1, 0, 0),
}
MASS_KG = {"op3": (2.9, 3.4), "sts_kit": (2.0, 3.0)}
STALL_NM = {"op3": 4.1, "sts_kit": 2.94}


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request):
    p = load_profile(request.param)
    m = mujoco.MjModel.from_xml_path(str(p.mjcf_path()))
    return p, m


def _hinges(m):
    return [m.joint(j).name for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE]


def test_joint_and_actuator_names_in_profile_order(robot):
    p, m = robot
    assert _hinges(m) == list(p.joint_names)
    assert [m.actuator(a).name for a in range(m.nu)] == list(p.joint_names)
    for a in range(m.nu):
        assert m.joint(int(m.actuator_trnid[a, 0])).name == p.joint_names[a]
    assert (p.name == "sts_kit") == ("l_hip_yaw" not in p.joint_names)
    assert len(p.joint_names) == {"op3": 20, "sts_kit": 18}[p.name]


def test_axes_follow_the_op3_table(robot):
    p, m = robot
    for name in p.joint_names:
        np.testing.assert_allclose(m.joint(name).axis, OP3_AXES[name], atol=1e-12, err_msg=name)


def test_ranges_match_the_profile(robot):
    p, m = robot
    for j in p.joints:
        mj = m.joint(j.name)
        assert mj.limited[0] == 1, j.name
        np.testing.assert_allclose(mj.range, [j.min_rad, j.max_rad], atol=1e-8, err_msg=j.name)
        a = m.actuator(j.name)
        np.testing.assert_allclose(a.ctrlrange, [j.min_rad, j.max_rad], atol=1e-8, err_msg=j.name)


def test_free_base_gravity_floor_camera_and_timestep(robot):
    p, m = robot
    assert m.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -9.81])
    assert m.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE
    assert m.camera("track").mode == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    assert 0.002 <= m.opt.timestep <= 0.005
    steps = 1.0 / (p.bus.rate_hz * m.opt.timestep)
    # the simulator runs whole steps per tick; the written timestep may be rounded (1/300 s)
    assert abs(steps - round(steps)) < 1e-4, "the profile's streaming rate must be a whole number of steps"


def test_mass_inertia_and_servo_model(robot):
    p, m = robot
    lo, hi = MASS_KG[p.name]
    total = float(m.body_subtreemass[1])
    assert lo <= total <= hi, total
    assert m.ngeom and not any(m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH for g in range(m.ngeom))
    assert np.all(m.body_mass[1:] > 0) and np.all(m.body_inertia[1:] > 0)
    stall = STALL_NM[p.name]
    np.testing.assert_allclose(m.actuator_forcerange, np.tile([-stall, stall], (m.nu, 1)))
    if p.name == "op3":
        np.testing.assert_allclose(m.actuator_gainprm[:, 0], 21.1)
        np.testing.assert_allclose(m.dof_armature[6:], 0.045)
        np.testing.assert_allclose(m.dof_damping[6:], 1.084)
        np.testing.assert_allclose(m.dof_frictionloss[6:], 0.03)
        np.testing.assert_allclose(2 * m.geom("l_foot").size[:2], [0.127, 0.056])
    else:
        np.testing.assert_allclose(m.dof_armature[6:], 0.1)


def test_zero_pose_arms_sideways_legs_down(robot):
    p, m = robot
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    for side, sy in (("l", 1), ("r", -1)):
        arm = d.site(f"{side}_hand").xpos - d.body(f"{side}_sho_roll_link").xpos
        assert arm[1] * sy > 0.15 and abs(arm[0]) < 1e-9 and abs(arm[2]) < 1e-9
        leg = d.site(f"{side}_sole").xpos - d.body(f"{side}_hip_pitch_link").xpos
        assert leg[2] < -0.2 and abs(leg[0]) < 1e-9


def test_stand_pose_is_upright_flat_footed_and_collision_free(robot):
    """The bent stand of the profile: feet flat and level, no robot-robot contact, ~0.45-0.55 m tall."""
    p, m = robot
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    np.testing.assert_allclose(d.qpos[7:], p.stand_pose_rad, atol=1e-8)
    mujoco.mj_forward(m, d)
    for side in ("l", "r"):
        np.testing.assert_allclose(d.geom(f"{side}_foot").xmat.reshape(3, 3), np.eye(3), atol=1e-9)
        assert abs(d.site(f"{side}_sole").xpos[2]) < 1e-3
    robot_geoms = m.body_rootid[m.geom_bodyid] == 1
    for c in d.contact[: d.ncon] if d.ncon else []:
        assert not (robot_geoms[c.geom1] and robot_geoms[c.geom2]), (m.geom(c.geom1).name, m.geom(c.geom2).name)
    # total height at qpos 0 (legs straight) about 0.45-0.55 m
    d.qpos[7:] = 0
    mujoco.mj_kinematics(m, d)
    top = d.geom("head").xpos[2] + m.geom("head").size[2]
    low = min(d.site("l_sole").xpos[2], d.site("r_sole").xpos[2])
    assert 0.45 <= top - low <= 0.56, top - low


def test_committed_xml_is_what_the_generator_writes(robot):
    p, _ = robot
    assert p.mjcf_path().read_text(encoding="utf-8") == build_mjcf.generate(p.name), (
        "sim/*.xml is out of date: run `python -m robodance.sim.build_mjcf`")


def test_bent_stand_signs_match_the_retargeting_formulas():
    """l_knee > 0, r_knee < 0, l_el < 0, r_el > 0 bend the limbs the human way (section 2)."""
    p = load_profile("op3")
    m = mujoco.MjModel.from_xml_path(str(p.mjcf_path()))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    mujoco.mj_kinematics(m, d)
    for side in ("l", "r"):
        hip = d.body(f"{side}_hip_pitch_link").xpos
        knee = d.body(f"{side}_knee_link").xpos
        ankle = d.body(f"{side}_ank_pitch_link").xpos
        assert knee[0] > hip[0] + 0.03 and knee[0] > ankle[0] + 0.03   # knee forward
        sho = d.body(f"{side}_sho_roll_link").xpos
        el = d.body(f"{side}_el_link").xpos
        hand = d.site(f"{side}_hand").xpos
        assert el[2] < sho[2] and hand[2] < el[2]                      # arms down
        assert el[0] > sho[0]                                          # shoulder pitch forward
    # a flat foot needs ank_pitch = hip_pitch + knee (MJCF values, both sides)
    q = dict(zip(p.joint_names, p.stand_pose_rad))
    for side in ("l", "r"):
        assert math.isclose(q[f"{side}_ank_pitch"], q[f"{side}_hip_pitch"] + q[f"{side}_knee"], abs_tol=1e-3)
