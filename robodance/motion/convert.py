"""Shared conversion helpers for the importers: rotations, up-axis change, facing,
floor and unit detection, into the canonical world frame (Z up, facing +X, left +Y,
metres, feet on z = 0).
"""

from __future__ import annotations

import logging

import numpy as np

from robodance.errors import MotionError
from robodance.motion.skeleton import JOINT_INDEX

log = logging.getLogger(__name__)

#: Candidate length units for unit detection, metres per file unit.
UNIT_CANDIDATES_M: dict[str, float] = {
    "m": 1.0,
    "dm": 0.1,
    "cm": 0.01,
    "mm": 0.001,
    "inch": 0.0254,
    # CMU ASF/AMC length unit (":length 0.45" = 1/0.45 inch), kept by the cgspeed BVHs.
    "cmu_asf": 0.0254 / 0.45,
    "foot": 0.3048,
}

TYPICAL_HEIGHT_M = 1.7


def axis_rotation(axis: str, angle_rad: np.ndarray) -> np.ndarray:
    """(..., 3, 3) right-handed rotation about 'X', 'Y' or 'Z' by ``angle_rad`` (...)."""
    a = np.asarray(angle_rad, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    ax = axis.upper()
    if ax == "X":
        rows = [[o, z, z], [z, c, -s], [z, s, c]]
    elif ax == "Y":
        rows = [[c, z, s], [z, o, z], [-s, z, c]]
    elif ax == "Z":
        rows = [[c, -s, z], [s, c, z], [z, z, o]]
    else:
        raise ValueError(f"axis must be X, Y or Z; got {axis!r}")
    return np.stack([np.stack(r, -1) for r in rows], -2)


def quat_wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (w, x, y, z), normalised here, -> (..., 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-9):
        raise MotionError("a rotation quaternion has zero length; the motion file is corrupt")
    w, x, y, z = np.moveaxis(q / n, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


#: Rotation taking a Y-up frame to Z-up (x, y, z) -> (z, x, y): proper (det +1); the
#: heading is fixed afterwards by :func:`align_facing`.
Y_UP_TO_Z_UP = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def to_z_up(points: np.ndarray, up_axis: str) -> np.ndarray:
    """(..., 3) points with the given up axis ('y' or 'z') -> Z up (proper rotation)."""
    up = up_axis.lower()
    if up == "z":
        return np.asarray(points, dtype=np.float64)
    if up == "y":
        return np.asarray(points, dtype=np.float64) @ Y_UP_TO_Z_UP.T
    raise MotionError(f"up axis must be 'y' or 'z'; found {up_axis!r}")


def choose_unit(height_units: float, *, target_m: float = TYPICAL_HEIGHT_M) -> tuple[str, float]:
    """The unit (name, metres per unit) that makes ``height_units`` closest to ``target_m``.

    The candidates (:data:`UNIT_CANDIDATES_M`) are >= 1.7x apart, so a body measure
    that is within ~30 % of its adult value picks the right unit.
    """
    if not np.isfinite(height_units) or height_units <= 0:
        raise MotionError(
            f"cannot detect the length unit: the skeleton height is {height_units!r} file units; "
            "pass scale_m (metres per file unit) explicitly"
        )
    best = min(UNIT_CANDIDATES_M.items(), key=lambda kv: abs(np.log(height_units * kv[1] / target_m)))
    return best


def heading_vectors(positions_m: np.ndarray) -> np.ndarray:
    """(T, 2) horizontal forward unit vectors (Z-up canonical joints).

    forward = left x up, with left taken from the hips and the shoulders (r -> l).
    """
    j = JOINT_INDEX
    p = np.asarray(positions_m, dtype=np.float64)
    left = (p[:, j["l_hip"]] - p[:, j["r_hip"]]) + (p[:, j["l_shoulder"]] - p[:, j["r_shoulder"]])
    fwd = np.cross(left, np.array([0.0, 0.0, 1.0]))[:, :2]
    n = np.linalg.norm(fwd, axis=-1, keepdims=True)
    return np.divide(fwd, n, out=np.zeros_like(fwd), where=n > 1e-9)


def align_facing(positions_m: np.ndarray) -> tuple[np.ndarray, float]:
    """Rotate about Z so the mean heading is +X; returns (positions, applied yaw rad).

    The mean heading is the direction of the summed per-frame forward unit vectors
    (a circular mean), so a dancer that turns around is aligned by its average.
    """
    h = heading_vectors(positions_m).sum(axis=0)
    if np.linalg.norm(h) < 1e-6:
        log.warning("facing is ambiguous (headings cancel); leaving the yaw unchanged")
        return np.asarray(positions_m, dtype=np.float64), 0.0
    yaw = -float(np.arctan2(h[1], h[0]))
    rot = axis_rotation("Z", np.array(yaw))
    return np.asarray(positions_m, dtype=np.float64) @ rot.T, yaw


def put_on_floor(positions_m: np.ndarray, *, percentile: float = 5.0, center_xy: bool = True) -> np.ndarray:
    """Shift so the feet stand on z = 0 and (optionally) frame 0's pelvis is above the origin.

    The floor is the ``percentile`` of the per-frame lowest foot keypoint (ankles and
    toes), so jumps and a few bad frames do not lift it.
    """
    j = JOINT_INDEX
    p = np.array(positions_m, dtype=np.float64)
    feet = [j["l_ankle"], j["l_toe"], j["r_ankle"], j["r_toe"]]
    floor = float(np.percentile(p[:, feet, 2].min(axis=1), percentile))
    p[..., 2] -= floor
    if center_xy:
        p[..., :2] -= p[0, j["pelvis"], :2]
    return p


def canonicalize(positions_m: np.ndarray, *, center_xy: bool = True, fix_bone_lengths: bool = True) -> np.ndarray:
    """Z-up canonical-joint positions -> facing +X on average, feet on z = 0.

    With ``fix_bone_lengths`` every bone is rescaled to its median length over the clip
    (keeping its direction): the canonical skeleton is rigid, while a multi-segment
    source spine or clavicle makes e.g. pelvis-chest vary by a few millimetres.
    """
    from robodance.motion.pose import bone_lengths, restore_bone_lengths

    p = np.asarray(positions_m, dtype=np.float64)
    if fix_bone_lengths:
        p = restore_bone_lengths(p, np.median(bone_lengths(p), axis=0))
    p, _ = align_facing(p)
    return put_on_floor(p, center_xy=center_xy)


def local_direction(rot: np.ndarray, world_dir: np.ndarray) -> np.ndarray:
    """(3,) unit vector in a joint's frame that best matches ``world_dir`` over the clip.

    rot: (F, 3, 3) global joint rotations; world_dir: (F, 3) or (3,) directions. The
    normalised mean of R^T w: e.g. the head's "forward" from the body's heading, for
    skeletons whose bind pose says nothing about facing (Bandai's bones all lie on x).
    """
    w = np.broadcast_to(np.asarray(world_dir, dtype=np.float64), (rot.shape[0], 3))
    v = np.einsum("fji,fj->i", rot, w)
    n = np.linalg.norm(v)
    if n < 1e-9:
        raise MotionError("cannot find a joint's forward direction: it points every way over the clip")
    return v / n
