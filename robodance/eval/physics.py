"""Physical plausibility: PFC (EDGE) and the foot-skating ratio (LODGE).

Definitions: ``reference/dance-metrics.md`` §6. Both take canonical-skeleton
positions (Z up, metres) at any rate; the legacy protocols run at 30 fps, so the
motion is resampled to 30 fps first (EDGE ``eval/eval_pfc.py`` uses DT = 1/30,
LODGE's thresholds are metres per 30-fps frame).

* **PFC** = 10⁴ · mean_t( min(u_lankle, u_ltoe) · min(u_rankle, u_rtoe) · ã_t ),
  u = horizontal per-frame foot displacement (not divided by DT), ã = root
  acceleration norm (vertical part clamped at >= 0) over its per-clip maximum.
  **It depends strongly on clip length; always state it** (see the report).
* **Foot-skating ratio**: ground the motion at the first frame's lower toe; a foot
  is in contact when ankle z <= 0.08 m and toe z <= 0.05 m; a contact frame slides
  when, for the ankle or the toe, |mean(v_x, v_y)| > 0.01 m/frame (legacy: the mean of
  the *signed* horizontal components, as LODGE's code does) or, with
  ``legacy=False``, the horizontal speed > 0.01 m/frame. Ratio = sliding / contact
  frames, averaged over the feet that have contact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robodance.errors import MotionError
from robodance.eval.smpl import resample
from robodance.motion.skeleton import JOINT_INDEX

PHYSICS_FPS = 30.0
_L_ANKLE, _L_TOE = JOINT_INDEX["l_ankle"], JOINT_INDEX["l_toe"]
_R_ANKLE, _R_TOE = JOINT_INDEX["r_ankle"], JOINT_INDEX["r_toe"]
_ROOT = JOINT_INDEX["pelvis"]


def _prep(positions_m: np.ndarray, fps: float) -> np.ndarray:
    p = np.asarray(positions_m, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[1] <= max(_R_TOE, _L_TOE):
        raise MotionError(f"expected canonical poses (T, 19, 3), got {p.shape}")
    p = resample(p, fps_in=float(fps), fps_out=PHYSICS_FPS)
    if p.shape[0] < 4:
        raise MotionError(f"need at least 4 frames at {PHYSICS_FPS:g} fps for foot metrics, got {p.shape[0]}")
    return p


def pfc(positions_m: np.ndarray, *, fps: float) -> float:
    """Physical Foot Contact score of one motion (EDGE eval_pfc.py), lower is better.

    positions_m: (T, 19, 3) canonical metres (Z up) at ``fps``; resampled to 30 fps.
    Returns 10⁴ · mean_t(m_L m_R ã_t); 0 for a motion whose root never accelerates.
    The benchmark number is the mean of this over dances.
    """
    p = _prep(positions_m, fps)
    dt = 1.0 / PHYSICS_FPS
    root_v = (p[1:, _ROOT] - p[:-1, _ROOT]) / dt
    root_a = (root_v[1:] - root_v[:-1]) / dt
    root_a[:, 2] = np.maximum(root_a[:, 2], 0.0)
    a = np.linalg.norm(root_a, axis=-1)
    if a.max() <= 0:
        return 0.0
    a = a / a.max()
    feet = p[:, [_L_ANKLE, _L_TOE, _R_ANKLE, _R_TOE]][..., :2]
    u = np.linalg.norm(feet[2:] - feet[1:-1], axis=-1)         # (T-2, 4), m per frame
    m_l = np.minimum(u[:, 0], u[:, 1])
    m_r = np.minimum(u[:, 2], u[:, 3])
    return float(1e4 * np.mean(m_l * m_r * a))


@dataclass(frozen=True)
class FootSkating:
    """Foot-skating ratio (LODGE). ratio = mean of left/right over feet with contact."""

    ratio: float
    left_ratio: float
    right_ratio: float
    left_contact_frames: int
    right_contact_frames: int


def foot_skating(positions_m: np.ndarray, *, fps: float, legacy: bool = True, scale: float = 1.0,
                 ankle_height_m: float = 0.08, toe_height_m: float = 0.05,
                 slide_m_per_frame: float = 0.01, adapt_to_first_frame: bool = False) -> FootSkating:
    """Foot-skating ratio of one motion (LODGE metric/foot_skating.py), lower is better.

    positions_m: (T, 19, 3) canonical metres (Z up) at ``fps``; resampled to 30 fps.
    ``scale`` multiplies the three human-sized thresholds (use body height / 1.7 m
    for a small robot). ``adapt_to_first_frame``: raise each contact threshold to the
    first frame's (grounded) ankle/toe height + 0.02·scale m, for skeletons whose ankle
    joint stands higher than SMPL's (robot keypoints scaled to human height put the
    ankle at ~0.1 m). NaN per foot without contact frames.
    """
    p = _prep(positions_m, fps).copy()
    lt, rt = p[0, _L_TOE, 2], p[0, _R_TOE, 2]
    ground = 0.5 * (lt + rt) if abs(lt - rt) < 0.02 * scale else min(lt, rt)
    p[..., 2] -= ground
    vel = np.zeros_like(p)
    vel[:-1] = p[1:] - p[:-1]
    out = []
    for ankle, toe in ((_L_ANKLE, _L_TOE), (_R_ANKLE, _R_TOE)):
        a_thr, t_thr = ankle_height_m * scale, toe_height_m * scale
        if adapt_to_first_frame:
            a_thr = max(a_thr, p[0, ankle, 2] + 0.02 * scale)
            t_thr = max(t_thr, p[0, toe, 2] + 0.02 * scale)
        contact = (p[:, ankle, 2] <= a_thr) & (p[:, toe, 2] <= t_thr)
        v = vel[:, [ankle, toe], :2]                                   # (T, 2, 2)
        tang = np.abs(v.mean(axis=-1)) if legacy else np.linalg.norm(v, axis=-1)
        slide = np.any(tang > slide_m_per_frame * scale, axis=-1) & contact
        n_c = int(contact.sum())
        out.append((float(slide.sum() / n_c) if n_c else float("nan"), n_c))
    ratios = [r for r, n in out if n]
    return FootSkating(
        ratio=float(np.mean(ratios)) if ratios else float("nan"),
        left_ratio=out[0][0], right_ratio=out[1][0],
        left_contact_frames=out[0][1], right_contact_frames=out[1][1],
    )
