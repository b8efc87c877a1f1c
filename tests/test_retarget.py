"""Retargeting: known-answer poses built by hand in the canonical frame, and a round trip
through an independent forward kinematics of the OP3 axis table (retargeting-and-safety.md §7)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robodance.errors import MotionError, ProfileError
from robodance.motion.skeleton import JOINT_INDEX, JOINT_NAMES
from robodance.robot.profile import load_profile, parse_profile
from robodance.robot.retarget import (
    OP3_JOINTS,
    HumanReference,
    RetargetConfig,
    human_reference,
    lowpass_keypoints,
    retarget,
    retarget_angles,
)
from robodance.types import PoseSequence

D = math.radians
J = JOINT_INDEX
NO_FILTER = RetargetConfig(lowpass_hz=None, clip_to_limits=False)
COPY = RetargetConfig(lowpass_hz=None, clip_to_limits=False, leg_mode="copy")
REF = HumanReference(knee_bend_rad=D(20.0), hip_roll_rad=0.0, foot_heading_rad=0.0,
                     head_pan_rad=0.0, head_tilt_rad=0.0)


@pytest.fixture(scope="module")
def op3():
    return load_profile("op3")


@pytest.fixture(scope="module")
def sts():
    return load_profile("sts_kit")


# ------------------------------------------------------------------------------------
# hand-built canonical poses (world frame Z up, facing +X, left +Y, metres)
# ------------------------------------------------------------------------------------

def _u(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def make_pose(*, l_upper=(0, 1, -1), l_fore=None, r_upper=(0, -1, -1), r_fore=None,
              knee_bend_deg=(20.0, 20.0), face=(1, 0, 0), l_thigh=None, r_thigh=None,
              toe_dir=((1, 0, 0), (1, 0, 0))) -> np.ndarray:
    """(19, 3) pose: upright torso at the origin, given bone directions (world = torso frame)."""
    p = np.zeros((19, 3))
    p[J["pelvis"]] = (0, 0, 0.9)
    p[J["chest"]] = (0, 0, 1.4)
    p[J["neck"]] = (0, 0, 1.5)
    p[J["head"]] = (0, 0, 1.6)
    p[J["nose"]] = p[J["head"]] + 0.1 * _u(face)
    for side, s, upper, fore in (("l", 1, l_upper, l_fore), ("r", -1, r_upper, r_fore)):
        sh = np.array([0, s * 0.18, 1.4])
        p[J[f"{side}_shoulder"]] = sh
        p[J[f"{side}_elbow"]] = sh + 0.29 * _u(upper)
        p[J[f"{side}_wrist"]] = p[J[f"{side}_elbow"]] + 0.26 * _u(upper if fore is None else fore)
    for k, (side, s, thigh) in enumerate((("l", 1, l_thigh), ("r", -1, r_thigh))):
        hip = np.array([0, s * 0.09, 0.9])
        b = D(knee_bend_deg[k])
        th = _u((math.sin(b / 2), 0, -math.cos(b / 2))) if thigh is None else _u(thigh)
        sh_dir = _rot_y(th, b)   # shank: the thigh turned back by the bend (knee forward)
        p[J[f"{side}_hip"]] = hip
        p[J[f"{side}_knee"]] = hip + 0.43 * th
        p[J[f"{side}_ankle"]] = p[J[f"{side}_knee"]] + 0.42 * sh_dir
        p[J[f"{side}_toe"]] = p[J[f"{side}_ankle"]] + 0.14 * _u(toe_dir[k]) + np.array([0, 0, -0.07])
    return p


def _rot_y(v: np.ndarray, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([c * v[0] + s * v[2], v[1], -s * v[0] + c * v[2]])


def angles(p, **kw) -> dict[str, float]:
    cfg = kw.pop("config", NO_FILTER)
    q = retarget_angles(np.asarray(p)[None], fps=50.0, config=cfg, reference=REF, **kw)
    return {k: float(v[0]) for k, v in q.items()}


# ------------------------------------------------------------------------------------
# known answers
# ------------------------------------------------------------------------------------

def test_arms_straight_down():
    q = angles(make_pose(l_upper=(0, 0, -1), r_upper=(0, 0, -1)))
    assert q["l_sho_roll"] == pytest.approx(D(90), abs=1e-9)
    assert q["l_sho_pitch"] == pytest.approx(0.0, abs=1e-9)
    assert q["r_sho_roll"] == pytest.approx(-D(90), abs=1e-9)
    assert q["r_sho_pitch"] == pytest.approx(0.0, abs=1e-9)
    assert q["l_el"] == pytest.approx(0.0, abs=1e-7) and q["r_el"] == pytest.approx(0.0, abs=1e-7)


def test_arms_straight_forward():
    q = angles(make_pose(l_upper=(1, 0, 0), r_upper=(1, 0, 0)))
    assert q["l_sho_roll"] == pytest.approx(D(90), abs=1e-9)
    assert q["l_sho_pitch"] == pytest.approx(-D(90), abs=1e-9)   # axis +y: negative pitch = forward
    assert q["r_sho_roll"] == pytest.approx(-D(90), abs=1e-9)
    assert q["r_sho_pitch"] == pytest.approx(D(90), abs=1e-9)    # axis -y: mirrored


def test_arms_sideways_horizontal_holds_pitch():
    # T-pose: roll 0, pitch undefined -> the stand pitch (no earlier frame to hold)
    q = angles(make_pose(l_upper=(0, 1, 0), r_upper=(0, -1, 0)), stand_rad={"l_sho_pitch": -0.3, "r_sho_pitch": 0.3})
    assert q["l_sho_roll"] == pytest.approx(0.0, abs=1e-9)
    assert q["r_sho_roll"] == pytest.approx(0.0, abs=1e-9)
    assert q["l_sho_pitch"] == pytest.approx(-0.3, abs=1e-9)
    assert q["r_sho_pitch"] == pytest.approx(0.3, abs=1e-9)


def test_arms_straight_up_takes_the_raised_branch():
    q = angles(make_pose(l_upper=(0, 0, 1), r_upper=(0, 0, 1)))
    # (r, p) = (90, 180) breaks the pitch limit; (-90, 0) is the branch that fits better
    assert q["l_sho_roll"] == pytest.approx(-D(90), abs=1e-9)
    assert q["l_sho_pitch"] == pytest.approx(0.0, abs=1e-9)
    assert q["r_sho_roll"] == pytest.approx(D(90), abs=1e-9)
    assert q["r_sho_pitch"] == pytest.approx(0.0, abs=1e-9)


def test_arms_straight_up_clipped_by_profile(op3):
    p = make_pose(l_upper=(0, 0, 1), r_upper=(0, 0, 1))
    tr = retarget(PoseSequence(np.repeat(p[None], 3, 0).astype(np.float32), 50.0), op3,
                  config=RetargetConfig(lowpass_hz=None), reference=REF)
    q = dict(zip(op3.joint_names, tr.positions_rad[0]))
    assert q["l_sho_roll"] == pytest.approx(op3.joint("l_sho_roll").min_rad)   # -54 deg: as high as it goes
    assert q["r_sho_roll"] == pytest.approx(op3.joint("r_sho_roll").max_rad)


def test_arm_45_down_forward():
    # 45 deg below horizontal in the sagittal plane: roll 90, pitch -45 (left)
    q = angles(make_pose(l_upper=(1, 0, -1), r_upper=(1, 0, -1)))
    assert q["l_sho_roll"] == pytest.approx(D(90), abs=1e-9)
    assert q["l_sho_pitch"] == pytest.approx(-D(45), abs=1e-9)
    assert q["r_sho_pitch"] == pytest.approx(D(45), abs=1e-9)
    # 45 deg down in the frontal plane: roll 45, pitch 0
    q = angles(make_pose(l_upper=(0, 1, -1), r_upper=(0, -1, -1)))
    assert q["l_sho_roll"] == pytest.approx(D(45), abs=1e-9)
    assert q["r_sho_roll"] == pytest.approx(-D(45), abs=1e-9)
    assert q["l_sho_pitch"] == pytest.approx(0.0, abs=1e-9)


def test_elbow_90_degrees_op3_signs():
    # fixed §2 signs
    fixed = RetargetConfig(lowpass_hz=None, clip_to_limits=False, elbow_mode="op3_sign")
    q = angles(make_pose(l_upper=(0, 1, 0), l_fore=(1, 0, 0), r_upper=(0, -1, 0), r_fore=(1, 0, 0)), config=fixed)
    assert q["l_el"] == pytest.approx(-D(90), abs=1e-9)
    assert q["r_el"] == pytest.approx(D(90), abs=1e-9)
    q = angles(make_pose(l_upper=(0, 0, -1), l_fore=(1, 1, -1)), config=fixed)
    assert q["l_el"] == pytest.approx(-math.acos(1 / math.sqrt(3)), abs=1e-9)
    # projected (default): arms hanging down, forearms folded toward the body's midline
    # lie in the OP3 elbow plane -> the same OP3 signs, full angle
    q = angles(make_pose(l_upper=(0, 0, -1), l_fore=(0, -1, 0), r_upper=(0, 0, -1), r_fore=(0, 1, 0)))
    assert q["l_el"] == pytest.approx(-D(90), abs=1e-9)
    assert q["r_el"] == pytest.approx(D(90), abs=1e-9)


def test_elbow_projected_onto_the_robot_plane():
    # "goal post": upper arms 20 deg below horizontal out to the side, forearms straight up:
    # the bend is the opposite of the OP3 rest bend -> positive l_el, negative r_el
    q = angles(make_pose(l_upper=(0, math.cos(D(20)), -math.sin(D(20))), l_fore=(0, 0, 1),
                         r_upper=(0, -math.cos(D(20)), -math.sin(D(20))), r_fore=(0, 0, 1)))
    assert q["l_el"] == pytest.approx(D(110), abs=1e-9)
    assert q["r_el"] == pytest.approx(-D(110), abs=1e-9)
    # arm hanging down, forearm pointing forward: out of the OP3 elbow plane (frontal),
    # the robot keeps the arm straight instead of folding the forearm into its hip
    q = angles(make_pose(l_upper=(0, 0, -1), l_fore=(1, 0, 0)))
    assert q["l_el"] == pytest.approx(0.0, abs=1e-9)
    # half-way: 45 deg between the plane and its normal -> cos 45 of the bend
    q = angles(make_pose(l_upper=(0, 0, -1), l_fore=(1, -1, 0)))
    assert q["l_el"] == pytest.approx(-D(90) * math.cos(D(45)), abs=1e-9)


def test_elbow_near_straight_is_well_conditioned():
    # 1e-4 rad in-plane bend: arccos of the dot product would lose it, atan2 keeps it
    eps = 1e-4
    q = angles(make_pose(l_upper=(0, 0, -1), l_fore=(0, -math.sin(eps), -math.cos(eps))))
    assert q["l_el"] == pytest.approx(-eps, rel=1e-6)


def test_head_pan_and_tilt():
    a = D(30)
    q = angles(make_pose(face=(math.cos(a), math.sin(a), 0)))
    assert q["head_pan"] == pytest.approx(a, abs=1e-9) and q["head_tilt"] == pytest.approx(0, abs=1e-9)
    b = D(20)
    q = angles(make_pose(face=(math.cos(b), 0, -math.sin(b))))   # looking down
    assert q["head_tilt"] == pytest.approx(-b, abs=1e-9)          # axis 0 -1 0: negative = down
    assert q["head_pan"] == pytest.approx(0, abs=1e-9)


def test_torso_frame_follows_the_dancer():
    # the same body turned 90 deg to the left and leaning: joint angles unchanged
    p = make_pose(l_upper=(1, 0.3, -0.5), l_fore=(1, 1, 0), face=(1, 0.5, -0.2))
    a = D(90)
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    b = D(25)
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    p2 = (p - p[0]) @ (rz @ ry).T + np.array([1.0, -2.0, 0.3])
    q1, q2 = angles(p, config=COPY), angles(p2, config=COPY)
    for k in OP3_JOINTS:
        assert q2[k] == pytest.approx(q1[k], abs=1e-9), k


# ------------------------------------------------------------------------------------
# legs
# ------------------------------------------------------------------------------------

def test_neutral_maps_to_stand(op3):
    p = make_pose()
    tr = retarget(PoseSequence(np.repeat(p[None], 5, 0).astype(np.float32), 50.0), op3,
                  config=RetargetConfig(lowpass_hz=None), reference=REF)
    q = dict(zip(op3.joint_names, tr.positions_rad[0]))
    stand = dict(zip(op3.joint_names, op3.stand_pose_rad))
    for n in op3.joint_names:
        if op3.joint(n).group == "legs" or n.startswith("head"):
            assert q[n] == pytest.approx(stand[n], abs=1e-6), n
    # arms 45 deg down to the sides, elbows straight: the arm mapping is absolute, so
    # only near the bent stand (roll 50.4, pitch -30.6, elbow -36 deg)
    for n in ("l_sho_roll", "r_sho_roll", "l_sho_pitch", "r_sho_pitch", "l_el", "r_el"):
        assert abs(q[n] - stand[n]) < D(40), n


def test_motion_neutral_pose_maps_near_stand(op3):
    pose = pytest.importorskip("robodance.motion.pose")
    p = pose.neutral_pose()
    ref = human_reference(p)
    tr = retarget(PoseSequence(np.repeat(p[None], 5, 0), 50.0), op3, config=RetargetConfig(lowpass_hz=None),
                  reference=ref)
    err = np.abs(tr.positions_rad[0] - np.array(op3.stand_pose_rad))
    assert err.max() < D(15)


def test_knee_bend_relative_to_neutral_feet_flat(op3):
    stand = dict(zip(op3.joint_names, op3.stand_pose_rad))
    q = angles(make_pose(knee_bend_deg=(40.0, 40.0)), stand_rad=stand)
    dk = 0.8 * D(20)                       # knee_gain * (40 - 20 deg)
    assert q["l_knee"] == pytest.approx(stand["l_knee"] + dk, abs=1e-9)
    assert q["r_knee"] == pytest.approx(stand["r_knee"] - dk, abs=1e-9)
    assert q["l_hip_pitch"] == pytest.approx(stand["l_hip_pitch"] - dk / 2, abs=1e-9)
    assert q["r_hip_pitch"] == pytest.approx(stand["r_hip_pitch"] + dk / 2, abs=1e-9)
    for s in ("l", "r"):
        assert q[f"{s}_ank_pitch"] == pytest.approx(q[f"{s}_hip_pitch"] + q[f"{s}_knee"], abs=1e-12)
        assert q[f"{s}_ank_roll"] == pytest.approx(q[f"{s}_hip_roll"], abs=1e-12)
    # a deep human squat is clipped to the band around the stand
    q = angles(make_pose(knee_bend_deg=(120.0, 120.0)), stand_rad=stand)
    assert q["l_knee"] == pytest.approx(stand["l_knee"] + 0.35, abs=1e-9)
    # hips stay above the ankles (equal OP3 thigh and shank): foot x offset in the sagittal plane
    for bend in (0.0, 35.0, 80.0):
        q = angles(make_pose(knee_bend_deg=(bend, bend)), stand_rad=stand)
        hip_to_ankle_x = 0.11 * (-math.sin(q["l_hip_pitch"]) - math.sin(q["l_hip_pitch"] + q["l_knee"]))
        stand_x = 0.11 * (-math.sin(stand["l_hip_pitch"]) - math.sin(stand["l_hip_pitch"] + stand["l_knee"]))
        assert abs(hip_to_ankle_x - stand_x) < 0.004   # < 4 mm drift of the CoM over the foot


def test_weight_shift_is_a_small_parallel_hip_roll():
    # pelvis shifted to the left over planted feet: both thighs point down and to the right
    shift = _u((0, -0.1, -1))
    q = angles(make_pose(l_thigh=shift, r_thigh=shift))
    assert q["l_hip_roll"] == pytest.approx(q["r_hip_roll"])
    cap = RetargetConfig().max_sway_rad
    assert 0 < q["l_hip_roll"] <= cap + 1e-12       # positive roll: feet to the right of the hips
    big = _u((0, -0.6, -1))
    q = angles(make_pose(l_thigh=big, r_thigh=big))
    assert q["l_hip_roll"] == pytest.approx(cap)    # clipped to max_sway_rad


# ------------------------------------------------------------------------------------
# round trip through an independent forward kinematics of the OP3 axis table
# ------------------------------------------------------------------------------------

def _rot(axis, a: float) -> np.ndarray:
    """Right-handed rotation about a unit axis (Rodrigues)."""
    k = np.asarray(axis, dtype=np.float64)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(a) * kx + (1 - math.cos(a)) * kx @ kx


OP3_AXES = {
    "head_pan": (0, 0, 1), "head_tilt": (0, -1, 0),
    "l_sho_pitch": (0, 1, 0), "l_sho_roll": (-1, 0, 0), "l_el": (1, 0, 0),
    "r_sho_pitch": (0, -1, 0), "r_sho_roll": (-1, 0, 0), "r_el": (1, 0, 0),
    "l_hip_yaw": (0, 0, -1), "l_hip_roll": (-1, 0, 0), "l_hip_pitch": (0, 1, 0), "l_knee": (0, 1, 0),
    "l_ank_pitch": (0, -1, 0), "l_ank_roll": (1, 0, 0),
    "r_hip_yaw": (0, 0, -1), "r_hip_roll": (-1, 0, 0), "r_hip_pitch": (0, -1, 0), "r_knee": (0, -1, 0),
    "r_ank_pitch": (0, 1, 0), "r_ank_roll": (1, 0, 0),
}


def op3_fk(q: dict[str, float]):
    """Keypoints (19, 3) of a body whose bones point like the OP3's links at q, and the
    foot rotations. Torso frame = world frame."""
    r = {n: _rot(OP3_AXES[n], q.get(n, 0.0)) for n in OP3_AXES}
    ey, ez, ex = np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), np.array([1.0, 0, 0])
    dirs = {}
    for s, base in (("l", ey), ("r", -ey)):
        ra = r[f"{s}_sho_pitch"] @ r[f"{s}_sho_roll"]
        dirs[f"{s}_upper"] = ra @ base
        dirs[f"{s}_fore"] = ra @ r[f"{s}_el"] @ base
        rl = r[f"{s}_hip_yaw"] @ r[f"{s}_hip_roll"] @ r[f"{s}_hip_pitch"]
        dirs[f"{s}_thigh"] = rl @ -ez
        rk = rl @ r[f"{s}_knee"]
        dirs[f"{s}_shank"] = rk @ -ez
        dirs[f"{s}_foot_rot"] = rk @ r[f"{s}_ank_pitch"] @ r[f"{s}_ank_roll"]
    face = r["head_pan"] @ r["head_tilt"] @ ex
    p = np.zeros((19, 3))
    p[J["pelvis"]] = (0, 0, 0.9)
    p[J["chest"]] = (0, 0, 1.4)
    p[J["neck"]] = (0, 0, 1.5)
    p[J["head"]] = (0, 0, 1.6)
    p[J["nose"]] = p[J["head"]] + 0.1 * face
    for s, y in (("l", 1), ("r", -1)):
        p[J[f"{s}_shoulder"]] = (0, 0.18 * y, 1.4)
        p[J[f"{s}_elbow"]] = p[J[f"{s}_shoulder"]] + 0.29 * dirs[f"{s}_upper"]
        p[J[f"{s}_wrist"]] = p[J[f"{s}_elbow"]] + 0.26 * dirs[f"{s}_fore"]
        p[J[f"{s}_hip"]] = (0, 0.09 * y, 0.9)
        p[J[f"{s}_knee"]] = p[J[f"{s}_hip"]] + 0.43 * dirs[f"{s}_thigh"]
        p[J[f"{s}_ankle"]] = p[J[f"{s}_knee"]] + 0.42 * dirs[f"{s}_shank"]
        p[J[f"{s}_toe"]] = p[J[f"{s}_ankle"]] + dirs[f"{s}_foot_rot"] @ np.array([0.14, 0, -0.07])
    return p, dirs


def test_fk_zero_pose_convention():
    p, d = op3_fk({})
    assert np.allclose(d["l_upper"], (0, 1, 0)) and np.allclose(d["r_upper"], (0, -1, 0))
    assert np.allclose(d["l_thigh"], (0, 0, -1))


def test_fk_bent_stand_looks_like_a_stand(op3):
    p, d = op3_fk(dict(zip(op3.joint_names, op3.stand_pose_rad)))
    for s in ("l", "r"):
        assert d[f"{s}_upper"][2] < -0.5 and d[f"{s}_upper"][0] > 0    # arms down, a little forward
        assert d[f"{s}_thigh"][0] > 0 and d[f"{s}_shank"][0] < 0         # knees forward
        assert np.allclose(d[f"{s}_foot_rot"], np.eye(3), atol=1e-3)    # soles flat (stand rounding)


@settings(max_examples=60, deadline=None)
@given(
    lp=st.floats(-D(70), D(70)), lr=st.floats(D(20), D(88)), le=st.floats(-D(88), D(88)),
    rp=st.floats(-D(70), D(70)), rr=st.floats(-D(88), -D(20)), re=st.floats(-D(88), D(88)),
    pan=st.floats(-D(80), D(80)), tilt=st.floats(-D(40), D(40)),
    yaw=st.floats(-D(40), D(40)), roll=st.floats(-D(30), D(30)), hp=st.floats(-D(70), D(30)),
    kn=st.floats(D(5), D(120)),
)
def test_round_trip_through_op3_fk(lp, lr, le, rp, rr, re, pan, tilt, yaw, roll, hp, kn):
    q_true = {
        "l_sho_pitch": lp, "l_sho_roll": lr, "l_el": le, "r_sho_pitch": rp, "r_sho_roll": rr, "r_el": re,
        "head_pan": pan, "head_tilt": tilt,
        "l_hip_yaw": yaw, "l_hip_roll": roll, "l_hip_pitch": hp, "l_knee": kn,
        "r_hip_yaw": -yaw, "r_hip_roll": -roll, "r_hip_pitch": -hp, "r_knee": -kn,
    }
    for s in ("l", "r"):
        q_true[f"{s}_ank_pitch"] = q_true[f"{s}_hip_pitch"] + q_true[f"{s}_knee"]
        q_true[f"{s}_ank_roll"] = q_true[f"{s}_hip_roll"]
    p, dirs = op3_fk(q_true)
    # the flat-foot formula really gives a sole parallel to the ground (yaw only)
    for s in ("l", "r"):
        rf = dirs[f"{s}_foot_rot"]
        assert np.allclose(rf[:, 2], (0, 0, 1), atol=1e-9)
    q = angles(p, config=COPY)
    for n, v in q_true.items():
        assert q[n] == pytest.approx(v, abs=1e-7), n


# ------------------------------------------------------------------------------------
# sequences, filtering, profiles, errors
# ------------------------------------------------------------------------------------

def test_arm_raise_through_horizontal_is_continuous():
    # left arm swings from 45 deg down to 45 deg up in the frontal plane
    frames = [make_pose(l_upper=(0, math.cos(a), math.sin(a))) for a in np.linspace(-D(45), D(45), 91)]
    q = retarget_angles(np.array(frames), fps=50.0, config=NO_FILTER, reference=REF)
    roll, pitch = q["l_sho_roll"], q["l_sho_pitch"]
    assert roll[0] == pytest.approx(D(45)) and roll[-1] == pytest.approx(-D(45))
    assert np.abs(np.diff(roll)).max() < D(1.5)
    assert np.abs(pitch).max() < 1e-6            # stays in the frontal plane, no branch flip


def test_pitch_held_through_the_singularity():
    # arm forward-down (pitch -30) swings to sideways horizontal and back down
    a = np.concatenate([np.linspace(D(60), 0, 40), np.linspace(0, D(60), 40)])
    frames = [make_pose(l_upper=_rot((0, 1, 0), -D(30)) @ _rot((-1, 0, 0), x) @ np.array([0, 1.0, 0]))
              for x in a]
    q = retarget_angles(np.array(frames), fps=50.0, config=NO_FILTER, reference=REF)
    assert np.all(np.isfinite(q["l_sho_pitch"]))
    assert np.allclose(q["l_sho_pitch"], -D(30), atol=1e-6)
    assert np.abs(np.diff(q["l_sho_roll"])).max() < D(2)


def test_pitch_change_across_the_axis_is_spread_over_the_pass():
    # arm circle through the pitch axis (the library's arm_circles): forward (pitch -90) swept
    # sideways in the horizontal plane (pitch stays -90), then down from the side (pitch 0).
    # The pitch must change by 90 deg while the arm passes the axis; spread over the pass
    # (frames within 15 deg of it: 30 here, 0.3 s at 100 fps), not held and snapped at its far
    # side (the old hold-then-blend did it over 11 frames at up to 8.3 deg per frame).
    fwd = [(math.cos(b), math.sin(b), 0.0) for b in np.radians(np.arange(0, 90, 1.0))]
    down = [(0.0, math.cos(c), -math.sin(c)) for c in np.radians(np.arange(0, 91, 1.0))]
    frames = [make_pose(l_upper=u) for u in fwd + down]
    q = retarget_angles(np.array(frames), fps=100.0, config=NO_FILTER, reference=REF)
    pitch, roll = q["l_sho_pitch"], q["l_sho_roll"]
    assert pitch[0] == pytest.approx(-D(90)) and pitch[-1] == pytest.approx(0.0, abs=1e-9)
    assert np.abs(np.diff(pitch)).max() < D(5)
    assert np.all(np.diff(pitch[60:120]) >= -1e-12)          # monotone: no overshoot
    # outside the pass the arm direction is exact
    u = np.array(fwd + down)
    far = np.hypot(u[:, 0], u[:, 2]) >= math.sin(D(15)) + 1e-9
    fk = np.stack([-np.sin(roll) * np.sin(pitch), np.cos(roll), -np.sin(roll) * np.cos(pitch)], 1)
    assert np.abs(fk[far] - u[far]).max() < 1e-9


def test_arm_held_on_the_axis_keeps_its_pitch_then_turns_within_the_limit():
    # a bent arm held out sideways for 2 s (the pitch also sets the elbow's bend plane, so it
    # must not drift during the hold), then swung forward: the pitch turns over the last
    # pitch_turn_max_s (0.4 s) of the stretch, not across the whole hold nor in one frame
    fps = 50.0
    low = [(0.0, math.cos(c), -math.sin(c)) for c in np.radians(np.arange(40, 0, -2.0))]
    hold = [(0.0, 1.0, -0.02)] * 100         # just below the axis (exactly on it, p_a is atan2(-0, -0))
    fwd = [(math.sin(b), math.cos(b), 0.0) for b in np.radians(np.arange(2, 90, 2.0))]
    ups = low + hold + fwd
    frames = [make_pose(l_upper=u, l_fore=(0.0, 0.0, 1.0)) for u in ups]
    q = retarget_angles(np.array(frames), fps=fps, config=NO_FILTER, reference=REF)
    pitch = q["l_sho_pitch"]
    u = np.array(ups)
    free = np.flatnonzero(np.hypot(u[:, 0], u[:, 2]) < math.sin(D(15)))
    first, last = int(free[0]), int(free[-1])
    turn = int(round(0.4 * fps))
    assert np.allclose(pitch[first:last + 1 - turn], pitch[first - 1], atol=1e-12)     # held
    assert abs(pitch[last + 1] - pitch[first - 1]) > D(60)                              # it did turn
    assert np.abs(np.diff(pitch)).max() < 1.6 * abs(pitch[last + 1] - pitch[first - 1]) / turn


def test_branch_flip_between_defined_frames_carries_no_two_pi():
    # the arm comes down sideways from forward-and-up (branch B, pitch about -2 + pi) while the
    # roll falls below horizontal, where branch A fits: the pitch flips by slightly more than
    # pi between two well-defined frames. Unwrapping the defined pitches (session 12's first
    # version) added -2 pi to every frame after the flip; clipped, the arm then stayed at
    # -pi/2 for the rest of the move.
    rs, ps = np.linspace(1.5, 0.6, 120), np.linspace(-2.0, -1.9, 120)
    ups = [(-math.sin(r) * math.sin(p), math.cos(r), -math.sin(r) * math.cos(p)) for r, p in zip(rs, ps)]
    q = retarget_angles(np.array([make_pose(l_upper=u) for u in ups]), fps=60.0, config=NO_FILTER,
                        reference=REF)
    assert np.all(np.abs(q["l_sho_pitch"]) <= math.pi + 1e-9)
    pitch, roll = q["l_sho_pitch"], q["l_sho_roll"]
    fk = np.stack([-np.sin(roll) * np.sin(pitch), np.cos(roll), -np.sin(roll) * np.cos(pitch)], 1)
    assert np.abs(fk - np.array(ups)).max() < 1e-9      # every frame is well defined: exact


def test_lowpass_is_applied_to_keypoints_before_angles():
    rng = np.random.default_rng(1)
    base = np.repeat(make_pose(l_upper=(0.3, 1, -1))[None], 300, 0)
    noisy = base + 0.01 * rng.standard_normal(base.shape)
    raw = retarget_angles(noisy, fps=60.0, config=NO_FILTER, reference=REF)
    filt = retarget_angles(noisy, fps=60.0, config=RetargetConfig(lowpass_hz=4.0, clip_to_limits=False),
                           reference=REF)
    # equivalent to computing angles from the filtered keypoints
    pre = retarget_angles(lowpass_keypoints(noisy, fps=60.0, cutoff_hz=4.0), fps=60.0, config=NO_FILTER,
                          reference=REF)
    assert np.allclose(filt["l_sho_roll"], pre["l_sho_roll"])
    assert np.std(np.diff(filt["l_sho_roll"])) < 0.2 * np.std(np.diff(raw["l_sho_roll"]))
    # zero phase: a slow sine passes unshifted
    t = np.arange(300) / 60.0
    x = np.sin(2 * np.pi * 0.5 * t)[:, None, None] * np.ones((1, 19, 3))
    y = lowpass_keypoints(x, fps=60.0, cutoff_hz=4.0)
    assert np.abs(y - x)[30:-30].max() < 1e-3


def test_retarget_profiles_order_and_rate(op3, sts):
    frames = np.repeat(make_pose()[None], 20, 0).astype(np.float32)
    seq = PoseSequence(frames, 60.0)
    for prof in (op3, sts):
        tr = retarget(seq, prof)
        assert tr.joint_names == prof.joint_names
        assert tr.rate_hz == 60.0 and tr.positions_rad.shape == (20, prof.n_joints)
        assert tr.positions_rad.dtype == np.float64
        lo = np.array([j.min_rad for j in prof.joints])
        hi = np.array([j.max_rad for j in prof.joints])
        assert np.all(tr.positions_rad >= lo) and np.all(tr.positions_rad <= hi)
    assert "l_hip_yaw" not in sts.joint_names


def test_retarget_single_frame(op3):
    tr = retarget(PoseSequence(make_pose()[None].astype(np.float32), 30.0), op3)
    assert tr.positions_rad.shape == (1, op3.n_joints) and np.all(np.isfinite(tr.positions_rad))


def test_retarget_errors(op3):
    frames = np.repeat(make_pose()[None], 5, 0).astype(np.float32)
    bad = frames.copy()
    bad[2, 7, 1] = np.nan
    with pytest.raises(MotionError, match="non-finite"):
        retarget(PoseSequence(bad, 50.0), op3)
    with pytest.raises(MotionError, match="shape"):
        retarget(PoseSequence(frames[:, :10], 50.0, joint_names=JOINT_NAMES[:10], parents=(-1,) * 10), op3)
    raw = {
        "robot": {"name": "x", "mjcf": "x.xml"},
        "bus": {"kind": "dynamixel", "protocol": 2.0, "baud": 1000000},
        "joints": [{"name": "waist_yaw", "group": "torso", "id": 1, "model": "XM430-W350",
                    "min_deg": -10, "max_deg": 10, "max_velocity_rad_s": 1, "max_acceleration_rad_s2": 1}],
    }
    with pytest.raises(ProfileError, match="waist_yaw"):
        retarget(PoseSequence(frames, 50.0), parse_profile(raw))
