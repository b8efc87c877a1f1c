"""Kinetic (72-d) and geometric (32-d) motion features of the AIST++/Bailando protocol.

Definitions: ``reference/dance-metrics.md`` §2 (kinetic, from google/aistplusplus_api
``features/kinetic.py`` and Bailando ``utils/features/kinetic.py``) and §3 (geometric,
Bailando ``utils/features/manual_new.py``). Re-implemented here, vectorised over
frames; the loops of the public code are the specification.

Both take SMPL-24 joint positions in the y-up SMPL frame, sampled at 60 fps
(see :mod:`robodance.eval.smpl`). ``legacy=True`` (the default) reproduces the
public code's quirks so numbers match published FID_k/FID_g protocols:

* kinetic EE: ``v1 = p[t] - p[t-1] / dt`` (operator-precedence bug, §2);
* geometric velocities use 1/120 s per frame on 60 fps data (§3);
* geometric features 5 and 6 are the same feature (the wrist is passed as the
  ignored 4th argument, §3).

``legacy=False`` gives the physically meant features (correct EE, the real frame
time, features 5/6 on the wrists). Never mix the two settings in one table.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robodance.errors import MotionError
from robodance.eval.smpl import SMPL24_INDEX, canonical_to_smpl24, resample

#: frame rate of the AIST++ protocol (features, FID, BAS)
PROTOCOL_FPS = 60.0
#: SMPL reference lengths hard-coded in manual_new.py (metres)
HUMERUS_M = 0.25684
SHOULDER_WIDTH_M = 0.39085
HIP_WIDTH_M = 0.11925

KINETIC_DIM = 72
GEOMETRIC_DIM = 32


def _check(p: np.ndarray, min_frames: int) -> np.ndarray:
    p = np.asarray(p, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (24, 3):
        raise MotionError(f"expected SMPL-24 positions of shape (T, 24, 3), got {p.shape}")
    if p.shape[0] < min_frames:
        raise MotionError(f"need at least {min_frames} frames for motion features, got {p.shape[0]}")
    if not np.all(np.isfinite(p)):
        raise MotionError("motion contains NaN or infinite positions; clean or re-import it")
    return p


# ------------------------------------------------------------------ kinetic (§2)

def kinetic_features(positions_m: np.ndarray, *, frame_time_s: float = 1.0 / PROTOCOL_FPS,
                     window: int = 2, legacy: bool = True) -> np.ndarray:
    """72-d kinetic feature vector: per SMPL joint [h_KE, v_KE, EE] (dance-metrics.md §2).

    positions_m: (T, 24, 3) SMPL joints, y-up, metres, T >= 3.
    Returns (72,) float32: joint-major [h_KE (m²/s²), v_KE (m²/s²), EE] with no mass or
    ½ factors. With ``legacy`` EE carries the public code's bug (units then mixed).
    """
    p = _check(positions_m, 3)
    t_n = p.shape[0]
    dt = float(frame_time_s)
    d = p[1:] - p[:-1]                                        # d[t-1] = p_t - p_{t-1}, t = 1..T-1
    csum = np.concatenate([np.zeros((1,) + d.shape[1:]), np.cumsum(d, axis=0)])  # csum[k] = sum_{t<=k} d_t
    i = np.arange(1, t_n)
    lo = np.maximum(1, i - window)
    hi = np.minimum(t_n - 1, i + window)
    n = (hi - lo + 1).astype(np.float64)
    vbar = (csum[hi] - csum[lo - 1]) / (n * dt)[:, None, None]   # (T-1, 24, 3)
    h_ke = (vbar[..., 0] ** 2 + vbar[..., 2] ** 2).sum(axis=0) / (t_n - 1.0)
    v_ke = (vbar[..., 1] ** 2).sum(axis=0) / (t_n - 1.0)

    # accelerations a_t for t = 1..T-2
    v2 = (p[2:] - p[1:-1]) / dt
    if legacy:
        v1 = p[1:-1] - p[:-2] / dt                            # the inherited precedence bug
    else:
        v1 = (p[1:-1] - p[:-2]) / dt
    acc = (v2 - v1) / dt                                      # acc[t-1] = a_t
    asum = np.concatenate([np.zeros((1,) + acc.shape[1:]), np.cumsum(acc, axis=0)])
    lo_a = np.maximum(1, i - window)
    hi_a = np.minimum(t_n - 2, i + window)
    m = (hi_a - lo_a + 1).astype(np.float64)
    if np.any(m <= 0):
        raise MotionError("motion too short for the energy-expenditure window")
    abar = (asum[hi_a] - asum[lo_a - 1]) / m[:, None, None]
    ee = np.linalg.norm(abar, axis=-1).sum(axis=0) / (t_n - 1.0)
    return np.stack([h_ke, v_ke, ee], axis=1).reshape(-1).astype(np.float32)


# ---------------------------------------------------------------- geometric (§3)

GEOMETRIC_FEATURE_NAMES: tuple[str, ...] = (
    "rwrist_forward_of_torso_plane_vel", "lwrist_forward_of_torso_plane_vel",
    "rwrist_above_neck", "lwrist_above_neck",
    "chest_up_vel_r", "chest_up_vel_l",
    "relbow_bent", "lelbow_bent",
    "wrists_apart", "rwrist_away_from_lwrist_vel",
    "lwrist_toward_root_vel", "rwrist_toward_root_vel",
    "rwrist_fast", "lwrist_fast",
    "rankle_out_of_lleg_plane", "lankle_out_of_rleg_plane",
    "rankle_raised", "lankle_raised",
    "ankles_apart", "rknee_bent", "lknee_bent",
    "rankle_fast", "lankle_fast",
    "rarm_abducted", "larm_abducted", "rleg_raised", "lleg_raised",
    "root_out_of_feet_neck_plane", "torso_horizontal",
    "rwrist_low", "lwrist_low", "root_fast",
)


class _Frames:
    """Current (t = 1..T-1) and previous frames with the special points of manual_new.py."""

    def __init__(self, p: np.ndarray, frame_time_s: float):
        self.cur = p[1:]
        self.prev = p[:-1]
        self.dt = frame_time_s
        n = self.cur.shape[0]
        y_min = np.zeros((n, 3))
        y_min[:, 1] = self.cur[:, :, 1].min(axis=1)
        self.special = {
            "zero": np.zeros((n, 3)),
            "y_unit": np.tile([0.0, 1.0, 0.0], (n, 1)),
            "minus_y_unit": np.tile([0.0, -1.0, 0.0], (n, 1)),
            "y_min": y_min,
        }

    def pos(self, j: str) -> np.ndarray:
        if j in self.special:
            return self.special[j]
        return self.cur[:, SMPL24_INDEX[j]]

    def pprev(self, j: str) -> np.ndarray:
        return self.prev[:, SMPL24_INDEX[j]]


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("nc,nc->n", a, b)


def _proj(v: np.ndarray, direction: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        return _dot(v, direction) / np.linalg.norm(direction, axis=1)


def _gt(x: np.ndarray, thr: float) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.nan_to_num(x, nan=-np.inf) > thr   # NaN compares False, as in the public code


def _move(f: _Frames, a, b, p, thr):
    vel = (f.pos(p) - f.pos(a)) - (f.pprev(p) - f.pprev(a))
    return _gt(_proj(vel, f.pos(b) - f.pos(a)) / f.dt, thr)


def _nmove(f: _Frames, a, b, c, p, thr):
    vel = (f.pos(p) - f.pos(a)) - (f.pprev(p) - f.pprev(a))
    direction = np.cross(f.pos(c) - f.pos(a), f.pos(b) - f.pos(a))
    return _gt(_proj(vel, direction) / f.dt, thr)


def _plane(f: _Frames, a, b, c, p, thr):
    normal = np.cross(f.pos(c) - f.pos(a), f.pos(b) - f.pos(a))
    return _gt(_proj(f.pos(p) - f.pos(a), normal), thr)


def _nplane(f: _Frames, a, b, c, p, thr):
    return _gt(_proj(f.pos(p) - f.pos(c), f.pos(b) - f.pos(a)), thr)


def _angle(f: _Frames, a, b, c, d, rng):
    j = f.pos(b) - f.pos(a)
    k = f.pos(d) - f.pos(c)
    with np.errstate(divide="ignore", invalid="ignore"):
        cos = _dot(j, k) / (np.linalg.norm(j, axis=1) * np.linalg.norm(k, axis=1))
        ang = np.degrees(np.arccos(cos))                     # NaN outside [-1, 1]: False, as upstream
        return (ang > rng[0]) & (ang < rng[1])


def _fast(f: _Frames, j, thr):
    return _gt(np.linalg.norm(f.pos(j) - f.pprev(j), axis=1) / f.dt, thr)


def geometric_features_per_frame(positions_m: np.ndarray, *, fps: float = PROTOCOL_FPS,
                                 legacy: bool = True) -> np.ndarray:
    """The 32 boolean geometric features for frames 1..T-1 (dance-metrics.md §3).

    positions_m: (T, 24, 3) SMPL joints, y-up, metres, at ``fps``.
    Returns (T-1, 32) bool. ``legacy`` uses 1/120 s per frame and the duplicated
    features 5/6 of Bailando's manual_new.py.
    """
    p = _check(positions_m, 2)
    f = _Frames(p, 1.0 / 120.0 if legacy else 1.0 / float(fps))
    hl, sw, hw = HUMERUS_M, SHOULDER_WIDTH_M, HIP_WIDTH_M
    w5 = "chest" if legacy else "rwrist"
    w6 = "chest" if legacy else "lwrist"
    cols = [
        _nmove(f, "neck", "rhip", "lhip", "rwrist", 1.8 * hl),
        _nmove(f, "neck", "lhip", "rhip", "lwrist", 1.8 * hl),
        _nplane(f, "chest", "neck", "neck", "rwrist", 0.2 * hl),
        _nplane(f, "chest", "neck", "neck", "lwrist", 0.2 * hl),
        _move(f, "belly", "chest", w5, 1.8 * hl),
        _move(f, "belly", "chest", w6, 1.8 * hl),
        _angle(f, "relbow", "rshoulder", "relbow", "rwrist", (0, 110)),
        _angle(f, "lelbow", "lshoulder", "lelbow", "lwrist", (0, 110)),
        _nplane(f, "lshoulder", "rshoulder", "lwrist", "rwrist", 2.5 * sw),
        _move(f, "lwrist", "rwrist", "rwrist", 1.4 * hl),
        _move(f, "rwrist", "root", "lwrist", 1.4 * hl),
        _move(f, "lwrist", "root", "rwrist", 1.4 * hl),
        _fast(f, "rwrist", 2.5 * hl),
        _fast(f, "lwrist", 2.5 * hl),
        _plane(f, "root", "lhip", "ltoes", "rankle", 0.38 * hl),
        _plane(f, "root", "rhip", "rtoes", "lankle", 0.38 * hl),
        _nplane(f, "zero", "y_unit", "y_min", "rankle", 1.2 * hl),
        _nplane(f, "zero", "y_unit", "y_min", "lankle", 1.2 * hl),
        _nplane(f, "lhip", "rhip", "lankle", "rankle", 2.1 * hw),
        _angle(f, "rknee", "rhip", "rknee", "rankle", (0, 110)),
        _angle(f, "lknee", "lhip", "lknee", "lankle", (0, 110)),
        _fast(f, "rankle", 2.5 * hl),
        _fast(f, "lankle", 2.5 * hl),
        _angle(f, "neck", "root", "rshoulder", "relbow", (25, 180)),
        _angle(f, "neck", "root", "lshoulder", "lelbow", (25, 180)),
        _angle(f, "neck", "root", "rhip", "rknee", (50, 180)),
        _angle(f, "neck", "root", "lhip", "lknee", (50, 180)),
        _plane(f, "rankle", "neck", "lankle", "root", 0.5 * hl),
        _angle(f, "neck", "root", "zero", "y_unit", (70, 110)),
        _nplane(f, "zero", "minus_y_unit", "y_min", "rwrist", -1.2 * hl),
        _nplane(f, "zero", "minus_y_unit", "y_min", "lwrist", -1.2 * hl),
        _fast(f, "root", 2.3 * hl),
    ]
    return np.stack(cols, axis=1)


def geometric_features(positions_m: np.ndarray, *, fps: float = PROTOCOL_FPS, legacy: bool = True) -> np.ndarray:
    """32-d geometric feature vector: the per-frame booleans averaged over frames 1..T-1.

    positions_m: (T, 24, 3) SMPL joints, y-up, metres. Returns (32,) float32 in [0, 1].
    """
    return geometric_features_per_frame(positions_m, fps=fps, legacy=legacy).astype(np.float32).mean(axis=0)


# ------------------------------------------------------------ from a PoseSequence

@dataclass(frozen=True, eq=False)
class MotionFeatures:
    """Protocol features of one motion. kinetic: (72,) float32; geometric: (32,) float32."""

    kinetic: np.ndarray
    geometric: np.ndarray
    n_frames: int          # frames used, at PROTOCOL_FPS
    legacy: bool


def protocol_joints(positions_m: np.ndarray, *, fps: float, joint_names: tuple[str, ...] | None = None,
                    clip_s: float | None = None) -> np.ndarray:
    """Canonical poses -> protocol input: 60 fps SMPL-24, y-up, zero start (§1 step 2), cut.

    positions_m: (T, 19, 3) canonical metres at ``fps``. ``clip_s``: keep the first
    clip_s seconds (the protocol cuts predictions to 20 s = 1200 frames); None keeps all.
    Returns (T', 24, 3) float64.
    """
    kw = {} if joint_names is None else {"joint_names": tuple(joint_names)}
    smpl = canonical_to_smpl24(positions_m, **kw)
    smpl = resample(smpl, fps_in=float(fps), fps_out=PROTOCOL_FPS)
    if clip_s is not None:
        smpl = smpl[: round(clip_s * PROTOCOL_FPS)]
    return smpl - smpl[:1, :1, :]


def motion_features(positions_m: np.ndarray, *, fps: float, joint_names: tuple[str, ...] | None = None,
                    legacy: bool = True, clip_s: float | None = 20.0) -> MotionFeatures:
    """Kinetic and geometric features of a canonical-skeleton motion (protocol §1-3).

    positions_m: (T, 19, 3) canonical metres at ``fps`` frames/s.
    """
    j = protocol_joints(positions_m, fps=fps, joint_names=joint_names, clip_s=clip_s)
    return MotionFeatures(
        kinetic=kinetic_features(j, legacy=legacy),
        geometric=geometric_features(j, fps=PROTOCOL_FPS, legacy=legacy),
        n_frames=int(j.shape[0]), legacy=legacy,
    )
