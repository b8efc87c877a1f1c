"""Pose helpers and the authoring forward kinematics (no shared data needed)."""

from __future__ import annotations

import numpy as np
import pytest

from robodance.errors import MotionError
from robodance.motion.kinematics import BODY, CHANNELS, forward_kinematics
from robodance.motion.pose import (
    bone_lengths,
    load_npz,
    neutral_pose,
    resample,
    restore_bone_lengths,
    save_npz,
    validate,
)
from robodance.motion.skeleton import JOINT_INDEX as J
from robodance.motion.skeleton import JOINT_NAMES, PARENTS
from robodance.types import PoseSequence


def _angle_deg(u, v):
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v)), np.dot(u, v)))


def test_neutral_pose_is_a_standing_adult_facing_plus_x():
    p = neutral_pose()
    assert p.shape == (19, 3) and p.dtype == np.float32
    assert np.isfinite(p).all()
    # feet on the floor: toes at z = 0, ankles at the ankle height, nothing below
    assert p[J["l_toe"], 2] == pytest.approx(0.0, abs=1e-6)
    assert p[J["r_toe"], 2] == pytest.approx(0.0, abs=1e-6)
    assert p[J["l_ankle"], 2] == pytest.approx(BODY.ankle_height_m, abs=1e-6)
    assert p[:, 2].min() >= -1e-6
    assert 0.85 <= p[J["pelvis"], 2] <= 0.95
    assert 1.55 <= p[J["head"], 2] + 0.10 <= 1.85  # top of the head ~1.7 m
    # facing +X, left +Y
    assert p[J["nose"], 0] > p[J["head"], 0] + 0.05
    assert p[J["l_toe"], 0] > p[J["l_ankle"], 0]
    assert p[J["l_hip"], 1] > 0 > p[J["r_hip"], 1]
    assert p[J["l_shoulder"], 1] > 0 > p[J["r_shoulder"], 1]
    # left-right mirror symmetric
    mirror = {n: n.replace("l_", "#").replace("r_", "l_").replace("#", "r_") for n in JOINT_NAMES}
    for n in JOINT_NAMES:
        a, b = p[J[n]], p[J[mirror[n]]]
        np.testing.assert_allclose(a * [1, -1, 1], b, atol=1e-6)
    # knees slightly bent (20 deg), arms ~45 deg out to the sides
    knee = _angle_deg(p[J["l_knee"]] - p[J["l_hip"]], p[J["l_ankle"]] - p[J["l_knee"]])
    assert knee == pytest.approx(BODY.neutral_knee_bend_deg, abs=0.01)
    arm = p[J["l_elbow"]] - p[J["l_shoulder"]]
    assert 40 <= _angle_deg(arm, np.array([0, 0, -1.0])) <= 55
    assert p[J["l_knee"], 0] > p[J["l_hip"], 0]  # the knee bends forward


def test_neutral_bone_lengths_match_the_documented_body():
    bl = bone_lengths(neutral_pose()[None])[0]
    expect = {
        "chest": BODY.spine_m, "neck": BODY.neck_m, "head": BODY.head_m, "nose": BODY.nose_m,
        "l_shoulder": BODY.shoulder_half_width_m, "l_elbow": BODY.upper_arm_m, "l_wrist": BODY.forearm_m,
        "l_hip": BODY.hip_half_width_m, "l_knee": BODY.thigh_m, "l_ankle": BODY.shin_m,
        "l_toe": float(np.hypot(BODY.toe_forward_m, BODY.ankle_height_m)),
    }
    for n, length in expect.items():
        assert bl[J[n]] == pytest.approx(length, abs=1e-5), n
        assert bl[J[n.replace("l_", "r_")]] == pytest.approx(length, abs=1e-5)


def test_fk_channels_move_the_right_body_parts():
    t = 5
    base = forward_kinematics({})
    # a straight arm at roll 90 points sideways horizontally, whatever the pitch
    p = forward_kinematics({"l_sho_roll": np.full(t, 90.0), "l_elbow": np.zeros(t), "l_sho_pitch": np.linspace(-60, 60, t)})
    d = p[:, J["l_wrist"]] - p[:, J["l_shoulder"]]
    np.testing.assert_allclose(d / np.linalg.norm(d, axis=-1, keepdims=True), np.tile([0, 1, 0], (t, 1)), atol=1e-9)
    # pitch 90 roll 0: the arm points forward
    p = forward_kinematics({"r_sho_pitch": np.array([90.0]), "r_sho_roll": np.array([0.0]), "r_elbow": np.array([0.0])})
    d = p[0, J["r_wrist"]] - p[0, J["r_shoulder"]]
    np.testing.assert_allclose(d, [BODY.upper_arm_m + BODY.forearm_m, 0, 0], atol=1e-9)
    # a pelvis drop bends the knees but leaves the feet where they are
    p = forward_kinematics({"pelvis_dz": np.array([-0.04])})
    for n in ("l_ankle", "l_toe", "r_ankle", "r_toe"):
        np.testing.assert_allclose(p[0, J[n]], base[0, J[n]], atol=1e-12)
    knee = _angle_deg(p[0, J["l_knee"]] - p[0, J["l_hip"]], p[0, J["l_ankle"]] - p[0, J["l_knee"]])
    assert knee > BODY.neutral_knee_bend_deg + 5
    # head yaw +: the nose turns to the left (+Y)
    p = forward_kinematics({"head_yaw": np.array([30.0])})
    assert p[0, J["nose"], 1] > 0.04
    # a toe lift raises the toe, keeps the ankle
    p = forward_kinematics({"l_toe_lift": np.array([0.03])})
    assert p[0, J["l_toe"], 2] == pytest.approx(0.03, abs=1e-9)
    np.testing.assert_allclose(p[0, J["l_ankle"]], base[0, J["l_ankle"]])
    with pytest.raises(KeyError):
        forward_kinematics({"l_sho_yaw": np.zeros(2)})
    assert set(CHANNELS) >= {"l_sho_pitch", "l_sho_roll", "l_elbow"}


def test_validate_rejects_bad_sequences():
    good = PoseSequence(np.tile(neutral_pose(), (3, 1, 1)), 60.0)
    assert validate(good) is good
    bad = np.tile(neutral_pose(), (3, 1, 1))
    bad[1, 4, 2] = np.nan
    with pytest.raises(MotionError, match="non-finite"):
        validate(PoseSequence(bad, 60.0))
    with pytest.raises(MotionError, match=r"\(T, J, 3\)"):
        validate(PoseSequence(np.zeros((3, 19)), 60.0))
    with pytest.raises(MotionError, match="joint_names"):
        validate(PoseSequence(np.zeros((3, 18, 3)), 60.0))
    with pytest.raises(MotionError, match="fps"):
        validate(PoseSequence(np.zeros((3, 19, 3)), 0.0))
    with pytest.raises(MotionError, match="no frames"):
        validate(PoseSequence(np.zeros((0, 19, 3)), 30.0))


def test_npz_round_trip_is_exact_and_atomic(tmp_path):
    rng = np.random.default_rng(1)
    pos = (neutral_pose()[None] + 0.01 * rng.standard_normal((7, 19, 3))).astype(np.float32)
    path = tmp_path / "clip.pose"  # no .npz suffix added
    save_npz(path, PoseSequence(pos, 30.0))
    assert path.is_file() and not list(tmp_path.glob("*.tmp"))
    back = load_npz(path)
    np.testing.assert_array_equal(back.positions_m, pos)
    assert back.fps == 30.0 and back.joint_names == JOINT_NAMES and back.parents == PARENTS
    with np.load(path) as d:
        assert d["positions_m"].dtype == np.float32 and set(d.files) == {"positions_m", "fps", "joint_names", "parents"}
    # overwrite keeps a valid file
    save_npz(path, PoseSequence(pos[:2], 30.0))
    assert load_npz(path).n_frames == 2
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(MotionError):
        load_npz(tmp_path / "junk.npz")
    with pytest.raises(MotionError, match="does not exist"):
        load_npz(tmp_path / "missing.npz")


def test_resample_keeps_time_span_and_bone_lengths():
    # a whole-arm rotation at 30 fps -> 60 fps and -> 20 fps
    t = 31
    ch = {"l_sho_roll": np.linspace(0, 140, t), "l_sho_pitch": np.linspace(-60, 80, t)}
    src = PoseSequence(forward_kinematics(ch).astype(np.float32), 30.0)
    for fps in (60.0, 20.0, 47.0):
        out = resample(src, fps=fps)
        assert out.fps == fps
        assert out.n_frames == int(np.floor((t - 1) / 30.0 * fps + 1e-9)) + 1
        np.testing.assert_allclose(out.positions_m[0], src.positions_m[0], atol=1e-6)
        bl = bone_lengths(out.positions_m)
        assert np.ptp(bl, axis=0).max() < 1e-5
    up = resample(src, fps=60.0)
    np.testing.assert_allclose(up.positions_m[::2], src.positions_m, atol=1e-5)
    with pytest.raises(MotionError):
        resample(src, fps=-1.0)


def test_restore_bone_lengths_rescales_along_the_bone():
    p = neutral_pose()[None].astype(np.float64)
    lengths = bone_lengths(p)[0]
    stretched = p.copy()
    stretched[0, J["l_wrist"]] += 0.05 * (p[0, J["l_wrist"]] - p[0, J["l_elbow"]])
    fixed = restore_bone_lengths(stretched, lengths)
    np.testing.assert_allclose(fixed, p, atol=1e-9)
