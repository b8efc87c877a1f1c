"""Importers: a BVH with known answers written here, and the real files in ../shared/data."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from robodance.errors import MotionError
from robodance.motion import load_motion
from robodance.motion.bvh import bvh_forward_kinematics, load_bvh, parse_bvh
from robodance.motion.convert import choose_unit, heading_vectors
from robodance.motion.pose import bone_lengths, neutral_pose, save_npz
from robodance.motion.skeleton import JOINT_INDEX as J
from robodance.types import PoseSequence

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "motion"
FEET = [J["l_ankle"], J["l_toe"], J["r_ankle"], J["r_toe"]]


def need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"shared data not present: {path} (../shared/data beside the repository)")
    return path


# ---------------------------------------------------------------------------
# Parser known answers

TWO_JOINT = """HIERARCHY
ROOT Base
{
  OFFSET 1 2 3
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Arm
  {
    OFFSET 10 0 0
    CHANNELS 3 {order}
    End Site
    {
      OFFSET 10 0 0
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.04
0 0 0 0 0 0 0 0 0
5 0 0 0 0 0 90 90 0
0 0 0 90 0 0 0 0 0
"""


def test_bvh_two_joint_rotation_known_answer():
    clip = parse_bvh(TWO_JOINT.replace("{order}", "Zrotation Xrotation Yrotation"))
    assert clip.names == ("Base", "Arm", "Arm_end")
    assert clip.frame_time_s == pytest.approx(0.04)
    assert clip.motion.shape == (3, 9)
    pos, rot = bvh_forward_kinematics(clip)
    # frame 0: rest (root position channel replaces the offset: at the origin)
    np.testing.assert_allclose(pos[0], [[0, 0, 0], [10, 0, 0], [20, 0, 0]], atol=1e-12)
    # frame 1: root at x=5; Arm R = Rz(90) Rx(90): end offset (10,0,0) -> Rz(90)(10,0,0) = (0,10,0)
    np.testing.assert_allclose(pos[1, 2], [15, 10, 0], atol=1e-9)
    # frame 2: root Zrotation 90 turns the whole chain: Arm at (0,10,0), end at (0,20,0)
    np.testing.assert_allclose(pos[2, 1], [0, 10, 0], atol=1e-9)
    np.testing.assert_allclose(pos[2, 2], [0, 20, 0], atol=1e-9)


def test_bvh_channel_order_matters():
    clip = parse_bvh(TWO_JOINT.replace("{order}", "Xrotation Zrotation Yrotation"))
    # the same numbers now mean R = Rx(90) Rz(90): (10,0,0) -> Rx(90)(0,10,0) = (0,0,10)
    pos, _ = bvh_forward_kinematics(clip)
    np.testing.assert_allclose(pos[1, 2], [15, 0, 10], atol=1e-9)


@pytest.mark.parametrize(
    "text, match",
    [
        ("garbage", "not a BVH"),
        ("HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 1 Wrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n0\n",
         "unknown channel"),
        ("HIERARCHY\nROOT A\n{\n OFFSET 0 0\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n", "line"),
        ("HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 3\nFrame Time: 0.1\n0 1\n",
         "truncated"),
        ("HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\n", "MOTION"),
        ("HIERARCHY\nROOT A\n{\n OFFSET 0 0 0\n CHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0\n0\n",
         "Frame Time"),
    ],
)
def test_bvh_bad_input_raises_motion_error(text, match):
    with pytest.raises(MotionError, match=match):
        parse_bvh(text)


# ---------------------------------------------------------------------------
# A CMU-named BVH built from the canonical neutral pose: load_bvh must give it back.

def _cmu_bvh_from_neutral(*, yaw_deg: float, units_per_m: float, frames: int = 4) -> str:
    """A cgspeed-style BVH (Y up, facing +Z, ZYX channels) whose pose is neutral_pose()."""
    p = neutral_pose().astype(np.float64)
    to_bvh = lambda v: np.array([v[1], v[2], v[0]]) * units_per_m  # (left, up, forward)  # noqa: E731
    head_lo = p[J["head"]] - [0, 0, 0.05]
    head_hi = p[J["head"]] + [0, 0, 0.05]
    pts = {
        "Hips": p[J["pelvis"]], "LeftUpLeg": p[J["l_hip"]], "LeftLeg": p[J["l_knee"]],
        "LeftFoot": p[J["l_ankle"]], "LeftToeBase": p[J["l_toe"]],
        "RightUpLeg": p[J["r_hip"]], "RightLeg": p[J["r_knee"]], "RightFoot": p[J["r_ankle"]],
        "RightToeBase": p[J["r_toe"]], "Spine1": p[J["chest"]], "Neck1": p[J["neck"]], "Head": head_lo,
        "LeftArm": p[J["l_shoulder"]], "LeftForeArm": p[J["l_elbow"]], "LeftHand": p[J["l_wrist"]],
        "RightArm": p[J["r_shoulder"]], "RightForeArm": p[J["r_elbow"]], "RightHand": p[J["r_wrist"]],
    }
    tree = {
        "Hips": ["LeftUpLeg", "RightUpLeg", "Spine1"], "LeftUpLeg": ["LeftLeg"], "LeftLeg": ["LeftFoot"],
        "LeftFoot": ["LeftToeBase"], "RightUpLeg": ["RightLeg"], "RightLeg": ["RightFoot"],
        "RightFoot": ["RightToeBase"], "Spine1": ["Neck1", "LeftArm", "RightArm"], "Neck1": ["Head"],
        "LeftArm": ["LeftForeArm"], "LeftForeArm": ["LeftHand"], "RightArm": ["RightForeArm"],
        "RightForeArm": ["RightHand"],
    }
    order = []
    lines = ["HIERARCHY"]

    def emit(name, parent, depth):
        ind = "  " * depth
        off = to_bvh(pts[name] - pts[parent]) if parent else np.zeros(3)
        lines.append(f"{ind}{'ROOT' if parent is None else 'JOINT'} {name}")
        lines.append(f"{ind}{{")
        lines.append(f"{ind}  OFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}")
        if parent is None:
            lines.append(f"{ind}  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation")
        else:
            lines.append(f"{ind}  CHANNELS 3 Zrotation Yrotation Xrotation")
        order.append(name)
        for c in tree.get(name, []):
            emit(c, name, depth + 1)
        if name == "Head":
            e = to_bvh(head_hi - head_lo)
            lines.append(f"{ind}  End Site\n{ind}  {{\n{ind}    OFFSET {e[0]:.6f} {e[1]:.6f} {e[2]:.6f}\n{ind}  }}")
        elif name not in tree:
            lines.append(f"{ind}  End Site\n{ind}  {{\n{ind}    OFFSET 0 0 1\n{ind}  }}")
        lines.append(f"{ind}}}")

    emit("Hips", None, 0)
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.0083333"]
    root = to_bvh(p[J["pelvis"]])
    for f in range(frames):
        vals = [root[0] + 3.0 * f, root[1], root[2] - 2.0 * f, 0.0, yaw_deg, 0.0] + [0.0] * (3 * (len(order) - 1))
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize("yaw_deg, units_per_m", [(0.0, 100.0), (37.0, 1 / 0.0254), (-120.0, 1.0)])
def test_load_bvh_recovers_a_known_pose(tmp_path, yaw_deg, units_per_m):
    path = tmp_path / "neutral.bvh"
    path.write_text(_cmu_bvh_from_neutral(yaw_deg=yaw_deg, units_per_m=units_per_m))
    seq = load_bvh(path)
    assert seq.fps == pytest.approx(120.0, rel=1e-4)
    assert seq.positions_m.shape == (4, 19, 3)
    want = neutral_pose()
    # frame 0 is the neutral pose exactly (units, Y-up -> Z-up, facing, floor all undone)
    np.testing.assert_allclose(seq.positions_m[0], want, atol=2e-4)
    # the root moved in the file; the pose itself is rigid
    np.testing.assert_allclose(bone_lengths(seq.positions_m), bone_lengths(want[None]).repeat(4, 0), atol=2e-4)


def test_load_bvh_explicit_scale_and_joint_map(tmp_path):
    path = tmp_path / "neutral.bvh"
    path.write_text(_cmu_bvh_from_neutral(yaw_deg=0.0, units_per_m=100.0))
    half = load_bvh(path, scale_m=0.005, up_axis="y")
    assert half.positions_m[0, J["pelvis"], 2] == pytest.approx(0.5 * neutral_pose()[J["pelvis"], 2], abs=1e-3)
    jm = {"neck": "Neck1", "head": "Head", "l_shoulder": "LeftArm", "l_elbow": "LeftForeArm",
          "l_wrist": "LeftHand", "r_shoulder": "RightArm", "r_elbow": "RightForeArm", "r_wrist": "RightHand",
          "l_hip": "LeftUpLeg", "l_knee": "LeftLeg", "l_ankle": "LeftFoot", "r_hip": "RightUpLeg",
          "r_knee": "RightLeg", "r_ankle": "RightFoot"}
    seq = load_bvh(path, joint_map=jm)  # toes synthesised from the foot frame
    p = seq.positions_m[0]
    assert p[J["l_toe"], 0] > p[J["l_ankle"], 0] + 0.1 and p[J["l_toe"], 2] < p[J["l_ankle"], 2]
    with pytest.raises(MotionError, match="lacks"):
        load_bvh(path, joint_map={"head": "Head"})
    with pytest.raises(MotionError, match="does not have"):
        load_bvh(path, joint_map={**jm, "head": "Skull"})


def test_unknown_skeleton_and_unsupported_files(tmp_path):
    path = tmp_path / "two.bvh"
    path.write_text(TWO_JOINT.replace("{order}", "Zrotation Xrotation Yrotation"))
    with pytest.raises(MotionError, match="joint_map"):
        load_bvh(path)
    with pytest.raises(MotionError, match="unsupported"):
        (tmp_path / "x.fbx").write_bytes(b"x")
        load_motion(tmp_path / "x.fbx")
    with pytest.raises(MotionError, match="does not exist"):
        load_motion(tmp_path / "missing.bvh")
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(MotionError, match="Frames"):
        load_motion(tmp_path / "bad.json")
    np.savez(tmp_path / "other.npz", foo=np.zeros(3))
    with pytest.raises(MotionError, match="layout"):
        load_motion(tmp_path / "other.npz")


def test_load_motion_reads_robodance_npz(tmp_path):
    seq = PoseSequence(np.tile(neutral_pose(), (3, 1, 1)), 30.0)
    save_npz(tmp_path / "p.npz", seq)
    back = load_motion(tmp_path / "p.npz")
    np.testing.assert_array_equal(back.positions_m, seq.positions_m)


def test_choose_unit():
    assert choose_unit(170.0)[0] == "cm"
    assert choose_unit(1.72)[0] == "m"
    assert choose_unit(67.0)[0] == "inch"
    assert choose_unit(1700.0)[0] == "mm"
    with pytest.raises(MotionError):
        choose_unit(0.0)


# ---------------------------------------------------------------------------
# Real files


def check_canonical(seq: PoseSequence, *, name: str, heading_min: float = 0.0) -> None:
    x = seq.positions_m.astype(np.float64)
    assert x.shape[1:] == (19, 3) and np.isfinite(x).all(), name
    assert seq.positions_m.dtype == np.float32
    # stature plausible: shin + thigh + spine + neck + head bones, + ankle height and the top of the head
    bl = bone_lengths(x)
    chain = [J["l_ankle"], J["l_knee"], J["chest"], J["neck"], J["head"]]
    stature = np.median(bl[:, chain].sum(1)) + 0.07 + 0.10
    assert 1.4 <= stature <= 2.0, (name, stature)
    # and the head does reach a standing height above the floor
    assert np.percentile(x[:, J["head"], 2] - x[:, FEET, 2].min(1), 95) > 0.7 * stature, name
    # Z up: the head is above the pelvis above the feet in most frames
    assert np.mean(x[:, J["head"], 2] > x[:, J["pelvis"], 2]) > 0.9, name
    assert np.mean(x[:, J["pelvis"], 2] > x[:, FEET, 2].max(1)) > 0.9, name
    # feet near z = 0
    low = x[:, FEET, 2].min(1)
    assert abs(np.median(low)) < 0.06, (name, np.median(low))
    assert np.percentile(low, 2) > -0.05, name
    # facing +X on average, left is +Y
    h = heading_vectors(x).mean(0)
    assert h[0] > heading_min and abs(h[1]) < 1e-3 * max(1.0, abs(h[0])), (name, h)
    # bone lengths constant
    assert np.ptp(bl, axis=0).max() < 1e-4, name
    assert 0.3 < np.median(bl[:, J["l_knee"]]) < 0.55 and 0.3 < np.median(bl[:, J["l_ankle"]]) < 0.55, name


@pytest.mark.shared_data
def test_cmu_01_01_bvh():
    seq = load_motion(need(SHARED / "cmu" / "01_01.bvh"))
    assert seq.fps == pytest.approx(120.0, rel=1e-3)
    assert seq.n_frames == 2752
    check_canonical(seq, name="01_01")


@pytest.mark.shared_data
def test_every_bandai_bvh():
    files = sorted(need(SHARED / "bandai-1" / "data").glob("*.bvh"))
    assert len(files) >= 100
    for f in files:
        seq = load_motion(f)
        assert seq.fps == pytest.approx(30.0, rel=1e-3), f.name
        check_canonical(seq, name=f.name, heading_min=0.2)


@pytest.mark.shared_data
def test_bandai_walks_go_where_they_face():
    d = need(SHARED / "bandai-1" / "data")
    walk = load_motion(d / "dataset-1_walk_normal_001.bvh").positions_m
    back = load_motion(d / "dataset-1_walk-back_normal_001.bvh").positions_m
    left = load_motion(d / "dataset-1_walk-left_normal_001.bvh").positions_m
    assert walk[-1, 0, 0] - walk[0, 0, 0] > 1.0
    assert back[-1, 0, 0] - back[0, 0, 0] < -0.5
    assert left[-1, 0, 1] - left[0, 0, 1] > 0.5


@pytest.mark.shared_data
def test_cmu_55_01_npz():
    seq = load_motion(need(SHARED / "cmu" / "cmu_55_01_dance.npz"))
    assert seq.fps == 60.0 and seq.n_frames == 902
    check_canonical(seq, name="cmu_55_01")


@pytest.mark.shared_data
@pytest.mark.parametrize("clip", ["humanoid3d_dance_a.txt", "humanoid3d_dance_b.txt"])
def test_deepmimic_dances(clip):
    seq = load_motion(need(SHARED / "deepmimic" / clip))
    assert seq.fps == pytest.approx(60.0, rel=1e-3)
    check_canonical(seq, name=clip)


@pytest.mark.shared_data
def test_deepmimic_walk_goes_forward():
    x = load_motion(need(SHARED / "deepmimic" / "humanoid3d_walk.txt")).positions_m
    assert x[-1, 0, 0] - x[0, 0, 0] > 0.8
    assert abs(x[-1, 0, 1] - x[0, 0, 1]) < 0.2
    # the nose is ahead of the head, the toes ahead of the ankles
    assert np.mean(x[:, J["nose"], 0] - x[:, J["head"], 0]) > 0.07
    assert np.mean(x[:, J["l_toe"], 0] - x[:, J["l_ankle"], 0]) > 0.07
