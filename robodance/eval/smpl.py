"""Canonical 19-joint skeleton -> the SMPL-24 joint layout the AIST++ features assume.

The kinetic and geometric features of the AIST++/Bailando protocol
(``reference/dance-metrics.md`` §1-3) index 24 SMPL joints in a **y-up** frame at
60 fps. robodance's canonical skeleton (``robodance.motion.skeleton``) has 19
keypoints in a **Z-up, facing +X, left +Y** frame. This module maps one onto the
other.

Mapping (SMPL index: name <- canonical):

====  ============  =====================================================
 0    root          pelvis
 1    lhip          l_hip
 2    rhip          r_hip
 3    belly         pelvis + 1/3 (chest - pelvis)          (interpolated)
 4    lknee         l_knee
 5    rknee         r_knee
 6    spine         pelvis + 2/3 (chest - pelvis)          (interpolated)
 7    lankle        l_ankle
 8    rankle        r_ankle
 9    chest         chest
10    ltoes         l_toe
11    rtoes         r_toe
12    neck          neck
13    linshoulder   chest + 0.5 (l_shoulder - chest)       (interpolated)
14    rinshoulder   chest + 0.5 (r_shoulder - chest)       (interpolated)
15    head          head
16    lshoulder     l_shoulder
17    rshoulder     r_shoulder
18    lelbow        l_elbow
19    relbow        r_elbow
20    lwrist        l_wrist
21    rwrist        r_wrist
22    lhand         l_wrist + 0.3 (l_wrist - l_elbow)      (extrapolated)
23    rhand         r_wrist + 0.3 (r_wrist - r_elbow)      (extrapolated)
====  ============  =====================================================

Consequences (state them next to any number computed through this map):

* The spine is one rigid segment: belly/spine/chest never bend relative to each
  other, the collar joints never move relative to the shoulders, and the hands
  never flex at the wrist. Their kinetic features are linear blends of their
  neighbours', so FID_k/FID_g on robodance data have less variance in those 15 of
  72 (and several of 32) dimensions than real SMPL motion.
* Bone lengths are the source skeleton's, not SMPL's mean body, while the
  geometric thresholds use SMPL's hard-coded humerus/shoulder/hip constants.
* **Absolute FID_k / FID_g numbers are therefore not comparable to published AIST++
  numbers**: only compare rows computed through this same map against the same
  reference set.

Axis change: SMPL ``(x, y, z) = (left, up, forward)`` = canonical ``(Y, Z, X)``, a
proper rotation (cyclic permutation, determinant +1), so handedness is preserved.
"""

from __future__ import annotations

import numpy as np

from robodance.errors import MotionError
from robodance.motion.skeleton import JOINT_INDEX, JOINT_NAMES

SMPL24_NAMES: tuple[str, ...] = (
    "root", "lhip", "rhip", "belly", "lknee", "rknee", "spine", "lankle", "rankle", "chest",
    "ltoes", "rtoes", "neck", "linshoulder", "rinshoulder", "head", "lshoulder", "rshoulder",
    "lelbow", "relbow", "lwrist", "rwrist", "lhand", "rhand",
)
SMPL24_INDEX: dict[str, int] = {n: i for i, n in enumerate(SMPL24_NAMES)}

# (smpl name) -> list of (canonical joint, weight); weights sum to 1.
_MAP: dict[str, tuple[tuple[str, float], ...]] = {
    "root": (("pelvis", 1.0),),
    "lhip": (("l_hip", 1.0),),
    "rhip": (("r_hip", 1.0),),
    "belly": (("pelvis", 2 / 3), ("chest", 1 / 3)),
    "lknee": (("l_knee", 1.0),),
    "rknee": (("r_knee", 1.0),),
    "spine": (("pelvis", 1 / 3), ("chest", 2 / 3)),
    "lankle": (("l_ankle", 1.0),),
    "rankle": (("r_ankle", 1.0),),
    "chest": (("chest", 1.0),),
    "ltoes": (("l_toe", 1.0),),
    "rtoes": (("r_toe", 1.0),),
    "neck": (("neck", 1.0),),
    "linshoulder": (("chest", 0.5), ("l_shoulder", 0.5)),
    "rinshoulder": (("chest", 0.5), ("r_shoulder", 0.5)),
    "head": (("head", 1.0),),
    "lshoulder": (("l_shoulder", 1.0),),
    "rshoulder": (("r_shoulder", 1.0),),
    "lelbow": (("l_elbow", 1.0),),
    "relbow": (("r_elbow", 1.0),),
    "lwrist": (("l_wrist", 1.0),),
    "rwrist": (("r_wrist", 1.0),),
    "lhand": (("l_wrist", 1.3), ("l_elbow", -0.3)),
    "rhand": (("r_wrist", 1.3), ("r_elbow", -0.3)),
}


def smpl24_weights() -> np.ndarray:
    """(24, 19) float64 matrix W with smpl_positions = W @ canonical_positions (per frame)."""
    w = np.zeros((len(SMPL24_NAMES), len(JOINT_NAMES)))
    for i, name in enumerate(SMPL24_NAMES):
        for cj, wt in _MAP[name]:
            w[i, JOINT_INDEX[cj]] += wt
    return w


def canonical_to_smpl24(positions_m: np.ndarray, *, joint_names: tuple[str, ...] = JOINT_NAMES) -> np.ndarray:
    """Map canonical Z-up positions to SMPL-24 joints in the y-up SMPL frame.

    positions_m: (T, 19, 3) metres, canonical frame (Z up, facing +X, left +Y),
    joints in ``joint_names`` order (must contain every canonical joint).
    Returns (T, 24, 3) float64 metres, SMPL axes (x left, y up, z forward).
    """
    p = np.asarray(positions_m, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise MotionError(f"expected poses of shape (T, J, 3), got {p.shape}")
    if tuple(joint_names) != JOINT_NAMES:
        try:
            order = [tuple(joint_names).index(n) for n in JOINT_NAMES]
        except ValueError:
            missing = [n for n in JOINT_NAMES if n not in joint_names]
            raise MotionError(
                f"poses lack canonical joints {missing}; convert them to the canonical skeleton first"
            ) from None
        p = p[:, order]
    elif p.shape[1] != len(JOINT_NAMES):
        raise MotionError(f"expected {len(JOINT_NAMES)} canonical joints, got {p.shape[1]}")
    smpl_zup = np.einsum("sj,tjc->tsc", smpl24_weights(), p)
    return z_up_to_y_up(smpl_zup)


def z_up_to_y_up(p: np.ndarray) -> np.ndarray:
    """(..., 3) canonical (X fwd, Y left, Z up) -> SMPL (x left, y up, z fwd)."""
    p = np.asarray(p)
    return np.stack([p[..., 1], p[..., 2], p[..., 0]], axis=-1)


def resample(positions: np.ndarray, *, fps_in: float, fps_out: float) -> np.ndarray:
    """Linear resampling of a (T, ...) array from ``fps_in`` to ``fps_out`` frames/s.

    Frame i of the output is at i / fps_out s; frames past the last input time are
    dropped. Returns float64 (T', ...), T' = floor((T - 1) * fps_out / fps_in) + 1.
    """
    x = np.asarray(positions, dtype=np.float64)
    if fps_in <= 0 or fps_out <= 0:
        raise MotionError(f"frame rates must be positive, got fps_in={fps_in}, fps_out={fps_out}")
    if abs(fps_in - fps_out) < 1e-9 or x.shape[0] < 2:
        return x.copy()
    t_in = np.arange(x.shape[0]) / fps_in
    n_out = int(np.floor((x.shape[0] - 1) * fps_out / fps_in + 1e-9)) + 1
    t_out = np.arange(n_out) / fps_out
    flat = x.reshape(x.shape[0], -1)
    idx = np.clip(np.searchsorted(t_in, t_out, side="right") - 1, 0, x.shape[0] - 2)
    frac = ((t_out - t_in[idx]) * fps_in)[:, None]
    out = flat[idx] * (1.0 - frac) + flat[idx + 1] * frac
    return out.reshape((n_out,) + x.shape[1:])
