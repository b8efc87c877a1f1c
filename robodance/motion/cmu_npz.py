"""CMU motion retargeted to the 15-joint AMP humanoid (``cmu_55_01_dance.npz``) -> canonical.

Arrays (see ../shared/data/README.md): ``joint_positions_m`` (T, 15, 3) world metres,
Z up, feet on z = 0; ``local_rotations_xyzw`` (T, 15, 4) rotation of each body relative
to its parent (x, y, z, w); ``root_translation_m`` (T, 3); ``joint_names`` (15,);
``parents`` (15,); ``bone_offsets_m`` (15, 3); ``fps`` (). The positions are body
origins of the AMP humanoid (IsaacGymEnvs ``amp_humanoid.xml``): pelvis, torso
(lower chest), head (base of the skull), upper/lower arm (shoulder/elbow), hand
(wrist), thigh/shin/foot (hip/knee/ankle).

Mapping: pelvis = midpoint of the thighs, chest = midpoint of the upper arms; the
neck, head centre, nose and toes are rigid points in the head and foot frames (global
rotations chained from the local ones, G_j = G_parent L_j), placed from the AMP
humanoid's geometry as we read it (head sphere centre ~0.175 m above the head body's
origin, foot box ~0.13 m ahead of and ~0.045 m below the ankle); these offsets are
approximate, the joints that carry the motion are the file's own positions.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np

from robodance.errors import MotionError
from robodance.motion.convert import canonicalize, quat_wxyz_to_matrix
from robodance.motion.pose import canonical
from robodance.motion.skeleton import JOINT_INDEX, JOINT_NAMES
from robodance.types import PoseSequence

log = logging.getLogger(__name__)

__all__ = ["load_cmu_npz", "AMP_JOINTS"]

AMP_JOINTS = (
    "pelvis", "torso", "head", "right_upper_arm", "right_lower_arm", "right_hand",
    "left_upper_arm", "left_lower_arm", "left_hand", "right_thigh", "right_shin",
    "right_foot", "left_thigh", "left_shin", "left_foot",
)

# Rigid points in a body's frame (x forward, y left, z up at the bind pose), metres.
_NECK_IN_HEAD = np.array([0.0, 0.0, 0.06])
_HEAD_IN_HEAD = np.array([0.0, 0.0, 0.175])
_NOSE_IN_HEAD = np.array([0.10, 0.0, 0.175])
_TOE_IN_FOOT = np.array([0.13, 0.0, -0.045])

_DIRECT = {
    "l_shoulder": "left_upper_arm", "l_elbow": "left_lower_arm", "l_wrist": "left_hand",
    "r_shoulder": "right_upper_arm", "r_elbow": "right_lower_arm", "r_wrist": "right_hand",
    "l_hip": "left_thigh", "l_knee": "left_shin", "l_ankle": "left_foot",
    "r_hip": "right_thigh", "r_knee": "right_shin", "r_ankle": "right_foot",
}


def load_cmu_npz(path: str | os.PathLike, *, center_xy: bool = True) -> PoseSequence:
    """Load a CMU/AMP-humanoid .npz clip as a canonical PoseSequence (float32, (T, 19, 3))."""
    path = Path(path)
    if not path.is_file():
        raise MotionError(f"motion file {path} does not exist")
    need = ("joint_positions_m", "local_rotations_xyzw", "joint_names", "parents", "fps")
    try:
        with np.load(path, allow_pickle=False) as d:
            missing = [k for k in need if k not in d.files]
            if missing:
                raise MotionError(
                    f"{path}: not a CMU/AMP humanoid clip; missing arrays {missing} (found {sorted(d.files)})"
                )
            pos = np.asarray(d["joint_positions_m"], dtype=np.float64)
            quat = np.asarray(d["local_rotations_xyzw"], dtype=np.float64)
            names = tuple(str(n) for n in d["joint_names"])
            parents = tuple(int(p) for p in d["parents"])
            fps = float(d["fps"])
    except MotionError:
        raise
    except Exception as exc:
        raise MotionError(f"{path}: cannot read as .npz ({exc})") from exc
    if set(AMP_JOINTS) - set(names):
        raise MotionError(f"{path}: joints {sorted(set(AMP_JOINTS) - set(names))} missing; expected {AMP_JOINTS}")
    t, n = pos.shape[:2]
    if pos.shape != (t, len(names), 3) or quat.shape != (t, len(names), 4) or t < 1:
        raise MotionError(
            f"{path}: joint_positions_m {pos.shape} and local_rotations_xyzw {quat.shape} do not match "
            f"{len(names)} joints"
        )
    if not (np.isfinite(pos).all() and np.isfinite(quat).all()):
        raise MotionError(f"{path}: non-finite positions or rotations")
    if not np.isfinite(fps) or fps <= 0:
        raise MotionError(f"{path}: fps {fps} must be > 0")
    local = quat_wxyz_to_matrix(quat[..., [3, 0, 1, 2]])
    glob = np.zeros_like(local)
    for j, p in enumerate(parents):
        glob[:, j] = local[:, j] if p < 0 else glob[:, p] @ local[:, j]
    ix = {nm: i for i, nm in enumerate(names)}

    def at(body: str) -> np.ndarray:
        return pos[:, ix[body]]

    def rigid(body: str, offset: np.ndarray) -> np.ndarray:
        return at(body) + np.einsum("fij,j->fi", glob[:, ix[body]], offset)

    out = np.zeros((t, len(JOINT_NAMES), 3))
    j = JOINT_INDEX
    out[:, j["pelvis"]] = 0.5 * (at("left_thigh") + at("right_thigh"))
    out[:, j["chest"]] = 0.5 * (at("left_upper_arm") + at("right_upper_arm"))
    out[:, j["neck"]] = rigid("head", _NECK_IN_HEAD)
    out[:, j["head"]] = rigid("head", _HEAD_IN_HEAD)
    out[:, j["nose"]] = rigid("head", _NOSE_IN_HEAD)
    for canon, body in _DIRECT.items():
        out[:, j[canon]] = at(body)
    out[:, j["l_toe"]] = rigid("left_foot", _TOE_IN_FOOT)
    out[:, j["r_toe"]] = rigid("right_foot", _TOE_IN_FOOT)
    out = canonicalize(out, center_xy=center_xy)
    return canonical(out, fps=fps)
