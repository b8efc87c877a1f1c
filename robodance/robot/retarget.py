"""Retargeting: canonical keypoints -> joint angles of an OP3-convention humanoid.

A bone-angle retargeter (seed 002 eq. 10: joint angles from the directions of the
bones), with the multi-axis decompositions a 2-DoF shoulder and a 3-DoF hip need,
written for the ROBOTIS OP3 MJCF axis table (retargeting-and-safety.md §7) that both
built-in robots use. Every angle is in the MJCF convention of the profile (radians).

Frames. The canonical world frame is Z up, facing +X, left +Y (robodance.motion.skeleton).
Per frame we build two torso frames from the keypoints, both with z = pelvis -> chest:
the *upper* frame takes y from r_shoulder -> l_shoulder (arms, head), the *lower* frame
from r_hip -> l_hip (legs); x = y x z (forward). Bone directions are expressed in
those frames, where the robot's torso (``body_link``) frame has the same axes.

OP3 kinematics at qpos = 0: upper arms and forearms point sideways (+y left, -y right),
thighs and shanks point down (-z), the face looks along +x. Rotations are right-handed
about the joint axis of the table; the chains are pitch -> roll -> elbow for the arms,
yaw -> roll -> pitch -> knee -> ankle pitch -> ankle roll for the legs, pan -> tilt for
the head. With u the unit upper-arm direction, forward kinematics gives

    left  arm:  u = (-sin r sin p,  cos r, -sin r cos p)    (p = l_sho_pitch, r = l_sho_roll)
    right arm:  u = (-sin r sin p, -cos r,  sin r cos p)    (p = r_sho_pitch, r = r_sho_roll)

and so (§2, both branches; the second is (−r, p + π))

    l_sho_roll = atan2(√(u_x² + u_z²),  u_y)     l_sho_pitch =  atan2(−u_x, −u_z)
    r_sho_roll = −atan2(√(u_x² + u_z²), −u_y)    r_sho_pitch = −atan2(−u_x, −u_z)

Positive l_sho_roll lowers the left arm; negative raises it above the horizontal (the
branch (−r, p + π) is picked when it fits the joint limits better, with hysteresis).
Shoulder pitch is undefined when the arm points along ±y (sin r = 0): near that axis it
is filled by a monotone cubic between the well-defined frames on either side (the
change a pass needs spreads over the pass instead of snapping at its end). Elbows and knees use the
well-conditioned θ = atan2(‖u × v‖, u·v) (0 = straight) with the OP3 signs
l_el = −θ, r_el = +θ, l_knee = +θ, r_knee = −θ; by default the elbow is signed and
scaled by the cosine between the human's bend and the robot's elbow plane (see
``RetargetConfig.elbow_mode``), which reduces to those signs for in-plane bends. Head: with f the head -> nose
direction in the upper frame, head_pan = atan2(f_y, f_x) and head_tilt =
atan2(f_z, √(f_x² + f_y²)) (axis 0 −1 0: positive looks up), both relative to the
canonical neutral pose. Hips (§2): hip_yaw from the ankle -> toe heading ψ (yaw axis
0 0 −1, so hip_yaw = −ψ), w = R_z(hip_yaw) u_thigh, hip_roll = −atan2(w_y, −w_z) on both
sides, l_hip_pitch = atan2(−w_x, √(w_y² + w_z²)), r_hip_pitch = −l-formula. Flat feet
(sole parallel to the torso's horizontal plane) in MJCF values on both sides:
ank_pitch = hip_pitch + knee, ank_roll = hip_roll.

Legs. A small humanoid falls if its legs copy a human, so the default ``leg_mode`` is
"stable": the human's mean knee bend *relative to the canonical neutral stance* becomes
the robot's knee bend relative to its ``stand_pose_rad`` (scaled, clipped to a band),
the hip pitch takes half of it with the opposite sign so the hip stays above the ankle
(equal thigh and shank, OP3: 0.11 m each), the human's mean thigh roll becomes a small
parallel hip-roll sway (clipped), the feet stay flat, and hip yaw stays at the stand
value unless asked for. ``leg_mode="copy"`` gives the raw §2 leg angles (sim studies).

Keypoints are low-passed (zero-phase Butterworth) *before* the angles are computed
(§2 point 4), not after.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from robodance.errors import MotionError, ProfileError
from robodance.motion.skeleton import JOINT_INDEX, JOINT_NAMES
from robodance.robot.profile import RobotProfile
from robodance.types import JointTrajectory, PoseSequence

log = logging.getLogger(__name__)

__all__ = [
    "OP3_JOINTS",
    "RetargetConfig",
    "HumanReference",
    "human_reference",
    "default_human_reference",
    "lowpass_keypoints",
    "retarget",
    "retarget_angles",
]

#: Every joint this retargeter can drive (OP3 MJCF names and order).
OP3_JOINTS: tuple[str, ...] = (
    "head_pan", "head_tilt",
    "l_sho_pitch", "l_sho_roll", "l_el",
    "r_sho_pitch", "r_sho_roll", "r_el",
    "l_hip_yaw", "l_hip_roll", "l_hip_pitch", "l_knee", "l_ank_pitch", "l_ank_roll",
    "r_hip_yaw", "r_hip_roll", "r_hip_pitch", "r_knee", "r_ank_pitch", "r_ank_roll",
)

#: Stand pose used for joints a profile does not have (the OP3 "bent stand", rad).
_OP3_STAND: dict[str, float] = {
    "head_pan": 0.0, "head_tilt": 0.0,
    "l_sho_pitch": -0.534, "l_sho_roll": 0.880, "l_el": -0.628,
    "r_sho_pitch": 0.534, "r_sho_roll": -0.880, "r_el": 0.628,
    "l_hip_yaw": 0.0, "l_hip_roll": 0.0, "l_hip_pitch": -0.597, "l_knee": 1.131,
    "l_ank_pitch": 0.534, "l_ank_roll": 0.0,
    "r_hip_yaw": 0.0, "r_hip_roll": 0.0, "r_hip_pitch": 0.597, "r_knee": -1.131,
    "r_ank_pitch": -0.534, "r_ank_roll": 0.0,
}

_EPS = 1e-9


@dataclass(frozen=True)
class RetargetConfig:
    """Knobs of :func:`retarget` (angles in rad, frequencies in Hz).

    lowpass_hz: cutoff of the zero-phase Butterworth applied to the keypoints (None:
        off; ignored when it is not below 0.45 x fps). lowpass_order: filter order.
    leg_mode: "stable" (default, see the module doc) or "copy" (raw §2 hip/knee angles).
    knee_gain: robot knee-bend change per rad of human knee-bend change (stable mode).
    knee_delta_min_rad / knee_delta_max_rad: band of the robot's knee bend around its
        stand knee bend (negative = straighter), the margin that keeps it standing.
    hip_share: fraction of the knee-bend change the hip pitch takes (0.5 keeps the hip
        above the ankle for equal thigh and shank).
    sway_gain / max_sway_rad: human mean thigh roll (relative to neutral) -> parallel
        hip roll of both legs, clipped to +-max_sway_rad.
    hip_yaw_gain / max_hip_yaw_rad: human foot heading -> hip yaw (0: keep the stand
        value; any hip yaw with both feet planted makes the feet slip).
    pitch_free_below_rad: where the upper arm is within this angle of the shoulder-pitch
        axis (±y) the pitch is ill-defined (it spins fast as the arm passes the axis); it
        is filled there by a monotone cubic (PCHIP) between the well-defined frames on
        either side, so the change the pass needs is spread over the whole stretch.
    pitch_turn_max_s: a stretch near the axis longer than this holds the pitch before it and
        makes the change over its last this-many seconds.
    branch_hysteresis_rad: limit-violation difference needed to switch the shoulder
        branch (r, p) <-> (−r, p + π).
    elbow_mode: "projected" (default): elbow = θ · cos φ, φ the angle between the human's
        bend direction and the robot's elbow plane (the OP3 has no shoulder yaw, so the
        bend plane is fixed by the shoulder), which gives the OP3 signs for in-plane bends,
        bends the other way (e.g. forearms up with the arms out) with the other sign, and
        fades to a straight arm when the human's forearm is out of the robot's plane
        (instead of folding it into the body); "op3_sign": the fixed signs
        l_el = −θ, r_el = +θ of §2.
    clip_to_limits: clip every angle to the profile's [min_rad, max_rad] (§2 point 4).
    """

    lowpass_hz: float | None = 6.0
    lowpass_order: int = 4
    leg_mode: str = "stable"
    knee_gain: float = 0.8
    knee_delta_min_rad: float = -0.30
    knee_delta_max_rad: float = 0.35
    hip_share: float = 0.5
    sway_gain: float = 1.0
    # 0.10 rad tipped the simulated OP3 (CoM left the feet) on fast weight shifts in
    # benchmarks/check_songs.py; 0.05 rad (about 1 cm of pelvis travel) keeps it inside.
    max_sway_rad: float = 0.05
    hip_yaw_gain: float = 0.0
    max_hip_yaw_rad: float = 0.15
    # 15 deg: the arm direction error the fill can leave is at most sin(15 deg) = 0.26 x the
    # pitch change, and an arm circle passing the axis gets about 0.2 s for a 1.3 rad change
    # (the earlier hold-then-blend did it in 3 frames at 60 fps: 0.6 rad steps).
    pitch_free_below_rad: float = math.radians(15.0)
    pitch_turn_max_s: float = 0.4
    branch_hysteresis_rad: float = 0.1
    elbow_mode: str = "projected"
    clip_to_limits: bool = True

    def __post_init__(self) -> None:
        if self.elbow_mode not in ("projected", "op3_sign"):
            raise ValueError(f"elbow_mode must be 'projected' or 'op3_sign', found {self.elbow_mode!r}")
        if self.leg_mode not in ("stable", "copy"):
            raise ValueError(f"leg_mode must be 'stable' or 'copy', found {self.leg_mode!r}")
        if not self.knee_delta_min_rad <= 0.0 <= self.knee_delta_max_rad:
            raise ValueError("knee_delta_min_rad <= 0 <= knee_delta_max_rad is required")
        if not 0.0 <= self.pitch_free_below_rad < math.pi / 2:
            raise ValueError("0 <= pitch_free_below_rad < pi/2 is required")
        if not self.pitch_turn_max_s > 0:
            raise ValueError("pitch_turn_max_s must be > 0")
        if self.max_sway_rad < 0 or self.max_hip_yaw_rad < 0:
            raise ValueError("max_sway_rad and max_hip_yaw_rad must be >= 0")


@dataclass(frozen=True)
class HumanReference:
    """Angles of the canonical neutral stance the relative mappings are measured from (rad).

    knee_bend_rad: mean of both knees' bend θ (0 = straight). hip_roll_rad: mean §2 thigh
    roll of both legs. foot_heading_rad: mean ankle -> toe heading (left +).
    head_pan_rad / head_tilt_rad: head -> nose direction in the upper torso frame.
    """

    knee_bend_rad: float
    hip_roll_rad: float
    foot_heading_rad: float
    head_pan_rad: float
    head_tilt_rad: float


# ---------------------------------------------------------------------------------------
# small vector helpers on (..., 3) arrays
# ---------------------------------------------------------------------------------------

def _unit(v: np.ndarray) -> np.ndarray:
    n = np.sqrt(np.einsum("...i,...i->...", v, v))
    return v / np.maximum(n, _EPS)[..., None]


def _angle_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """atan2(|u x v|, u.v): the unsigned angle, well conditioned near 0 and pi."""
    c = np.cross(u, v)
    return np.arctan2(np.sqrt(np.einsum("...i,...i->...", c, c)), np.einsum("...i,...i->...", u, v))


def _wrap(a: np.ndarray) -> np.ndarray:
    """Wrap to [-pi, pi)."""
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _ffill_index(valid: np.ndarray) -> np.ndarray:
    """For each t, the index of the last valid frame <= t (0 where none yet). (T,) int."""
    idx = np.where(valid, np.arange(valid.shape[0]), 0)
    return np.maximum.accumulate(idx) if idx.size else idx


def _frames(p: np.ndarray, left: int, right: int) -> np.ndarray:
    """(T, 3, 3) rotation whose ROWS are the torso axes x, y, z in world coordinates.

    z = pelvis -> chest, y = right -> left keypoint orthogonalised against z, x = y x z.
    ``R @ v`` expresses a world vector v in the torso frame.
    """
    z = _unit(p[:, JOINT_INDEX["chest"]] - p[:, JOINT_INDEX["pelvis"]])
    y = p[:, left] - p[:, right]
    y = _unit(y - np.einsum("ti,ti->t", y, z)[:, None] * z)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=1)


def _bone(p: np.ndarray, r: np.ndarray, a: str, b: str) -> np.ndarray:
    """Unit direction a -> b in the frame r, (T, 3)."""
    v = p[:, JOINT_INDEX[b]] - p[:, JOINT_INDEX[a]]
    return _unit(np.einsum("tij,tj->ti", r, v))


def lowpass_keypoints(positions_m: np.ndarray, *, fps: float, cutoff_hz: float | None,
                      order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass of keypoints along time.

    positions_m: (T, J, 3) metres; fps: frame rate, Hz. Returns (T, J, 3) float64.
    No filtering when cutoff_hz is None, not below 0.45 * fps, or T < 4.
    """
    p = np.asarray(positions_m, dtype=np.float64)
    t = p.shape[0]
    if cutoff_hz is None or cutoff_hz >= 0.45 * fps or t < 4:
        return p.copy()
    from scipy.signal import butter, sosfiltfilt

    sos = butter(order, cutoff_hz / (0.5 * fps), output="sos")
    flat = p.reshape(t, -1)
    padlen = min(3 * (2 * sos.shape[0] + 1), t - 1)
    return sosfiltfilt(sos, flat, axis=0, padlen=padlen).reshape(p.shape)


# ---------------------------------------------------------------------------------------
# per-part decompositions (pure functions of directions in the torso frame)
# ---------------------------------------------------------------------------------------

def _violation(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return np.maximum(lo - a, 0.0) + np.maximum(a - hi, 0.0)


def _shoulder(u: np.ndarray, *, side: str, limits: dict[str, tuple[float, float]],
              stand_pitch: float, fps: float, cfg: RetargetConfig) -> tuple[np.ndarray, np.ndarray]:
    """(pitch, roll) (T,) rad of one shoulder from the upper-arm direction u (T, 3) at ``fps``."""
    ux, uy, uz = u[:, 0], u[:, 1], u[:, 2]
    s = np.hypot(ux, uz)                      # |sin roll|
    if side == "l":
        r_a = np.arctan2(s, uy)
        p_a = np.arctan2(-ux, -uz)
    else:
        r_a = -np.arctan2(s, -uy)
        p_a = -np.arctan2(-ux, -uz)
    r_b = -r_a
    p_b = _wrap(p_a + np.pi)
    plo, phi = limits[f"{side}_sho_pitch"]
    rlo, rhi = limits[f"{side}_sho_roll"]
    cost_a = _violation(r_a, rlo, rhi) + _violation(p_a, plo, phi)
    cost_b = _violation(r_b, rlo, rhi) + _violation(p_b, plo, phi)
    defined = s >= math.sin(cfg.pitch_free_below_rad)
    # branch with hysteresis: switch only when the other branch is clearly better
    d = cost_a - cost_b
    decided = np.abs(d) > cfg.branch_hysteresis_rad
    if decided.size:
        decided[0] = True
    choose_b = (d > 0)[_ffill_index(decided)]
    if choose_b.size and abs(d[0]) <= cfg.branch_hysteresis_rad:
        # the first frame has no history: take branch A (arm in the lower hemisphere)
        # unless B is strictly better
        first_b = d[0] > 0
        lead = ~np.maximum.accumulate(np.abs(d) > cfg.branch_hysteresis_rad)
        choose_b = np.where(lead, first_b, choose_b)
    defined = s >= math.sin(cfg.pitch_free_below_rad)
    roll = np.where(choose_b, r_b, r_a)
    pitch = np.where(choose_b, p_b, p_a)
    return _fill_free_pitch(pitch, defined, stand_pitch,
                            max_frames=int(round(cfg.pitch_turn_max_s * fps))), roll


def _fill_free_pitch(pitch: np.ndarray, defined: np.ndarray, stand_pitch: float, *,
                     max_frames: int) -> np.ndarray:
    """Pitch (T,) with the frames where it is ill-defined filled from the defined ones.

    Offline, both sides of a pass near the pitch axis are known, so across a short pass
    the pitch moves from the value before it to the value after it over the whole pass
    (monotone cubic, scipy's PchipInterpolator: no overshoot) instead of holding the old
    value and snapping at the far side. A stretch longer than ``max_frames`` (an arm held
    out sideways) holds the value before it and makes the change over its last
    ``max_frames``: the pitch also turns the elbow's bend plane, so a held bent arm stays
    still. The defined values are used as they are (each is its branch's pitch, which the
    branch choice checked against the limits; unwrapping them carried a 2 pi offset past a
    branch flip between two defined frames, review, session 12). Before the first and
    after the last defined frame the nearest defined value is held; no defined frame: the
    stand pitch.
    """
    idx = np.flatnonzero(defined)
    if idx.size == 0:
        return np.full(pitch.shape, stand_pitch, dtype=np.float64)
    if idx.size == pitch.size:
        return pitch.astype(np.float64, copy=True)
    if idx.size == 1:
        return np.full(pitch.shape, pitch[idx[0]], dtype=np.float64)
    from scipy.interpolate import PchipInterpolator

    knots, vals = idx.astype(np.float64), pitch[idx].astype(np.float64)
    gap = np.diff(idx)
    long_ = np.flatnonzero(gap > max(1, max_frames))
    if long_.size:           # a knot holding the value before each long stretch
        knots = np.insert(knots, long_ + 1, idx[long_ + 1] - max(1, max_frames))
        vals = np.insert(vals, long_ + 1, vals[long_])
    t = np.clip(np.arange(pitch.size, dtype=np.float64), idx[0], idx[-1])
    return PchipInterpolator(knots, vals)(t)


def _elbow_plane_cosine(upper: np.ndarray, fore: np.ndarray, pitch: np.ndarray, roll: np.ndarray,
                        side: str) -> np.ndarray:
    """Signed cosine between the human's elbow bend and the robot's positive-elbow direction.

    With the shoulder at (pitch, roll), a positive elbow angle turns the forearm toward
    w = (cos r sin p, sin r, cos r cos p) (left) or (cos r sin p, −sin r, −cos r cos p)
    (right) in the torso frame (the arm link's +z / −z). Returns (T,) in [−1, 1]:
    v_perp·w / |v_perp|, v_perp the part of the forearm direction orthogonal to the upper
    arm (0 where the arm is straight).
    """
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    if side == "l":
        w = np.stack([cr * sp, sr, cr * cp], axis=1)
    else:
        w = np.stack([cr * sp, -sr, -cr * cp], axis=1)
    v_perp = fore - np.einsum("ti,ti->t", fore, upper)[:, None] * upper
    n = np.sqrt(np.einsum("ti,ti->t", v_perp, v_perp))
    return np.where(n > 1e-9, np.einsum("ti,ti->t", v_perp, w) / np.maximum(n, 1e-9), 0.0)


def _hip_from_thigh(u: np.ndarray, yaw: np.ndarray, side: str) -> tuple[np.ndarray, np.ndarray]:
    """(roll, pitch) (T,) of one hip (§2) from the thigh direction u (T, 3), given hip_yaw."""
    c, s = np.cos(yaw), np.sin(yaw)
    wx = c * u[:, 0] - s * u[:, 1]
    wy = s * u[:, 0] + c * u[:, 1]
    wz = u[:, 2]
    roll = -np.arctan2(wy, -wz)
    pitch = np.arctan2(-wx, np.hypot(wy, wz))
    return roll, (pitch if side == "l" else -pitch)


def _human_measures(p: np.ndarray) -> dict[str, np.ndarray]:
    """Human angles used by the relative mappings, each (T,) rad."""
    r_lo = _frames(p, JOINT_INDEX["l_hip"], JOINT_INDEX["r_hip"])
    r_up = _frames(p, JOINT_INDEX["l_shoulder"], JOINT_INDEX["r_shoulder"])
    out: dict[str, np.ndarray] = {}
    zero = np.zeros(p.shape[0])
    for side in ("l", "r"):
        thigh = _bone(p, r_lo, f"{side}_hip", f"{side}_knee")
        shank = _bone(p, r_lo, f"{side}_knee", f"{side}_ankle")
        foot = np.einsum("tij,tj->ti", r_lo, p[:, JOINT_INDEX[f"{side}_toe"]] - p[:, JOINT_INDEX[f"{side}_ankle"]])
        heading = np.arctan2(foot[:, 1], foot[:, 0])
        out[f"{side}_thigh"] = thigh
        out[f"{side}_knee_bend"] = _angle_between(thigh, shank)
        out[f"{side}_heading"] = heading
        out[f"{side}_roll0"] = _hip_from_thigh(thigh, zero, side)[0]
    face = _bone(p, r_up, "head", "nose")
    out["head_pan"] = np.arctan2(face[:, 1], face[:, 0])
    out["head_tilt"] = np.arctan2(face[:, 2], np.hypot(face[:, 0], face[:, 1]))
    out["r_up"] = r_up
    out["r_lo"] = r_lo
    return out


def human_reference(neutral_pose_m: np.ndarray) -> HumanReference:
    """The :class:`HumanReference` of a neutral pose (19, 3) metres on the canonical skeleton."""
    p = np.asarray(neutral_pose_m, dtype=np.float64).reshape(1, len(JOINT_NAMES), 3)
    m = _human_measures(p)
    return HumanReference(
        knee_bend_rad=float(0.5 * (m["l_knee_bend"][0] + m["r_knee_bend"][0])),
        hip_roll_rad=float(0.5 * (m["l_roll0"][0] + m["r_roll0"][0])),
        foot_heading_rad=float(0.5 * (m["l_heading"][0] + m["r_heading"][0])),
        head_pan_rad=float(m["head_pan"][0]),
        head_tilt_rad=float(m["head_tilt"][0]),
    )


def default_human_reference() -> HumanReference:
    """Reference of ``robodance.motion.pose.neutral_pose()`` when available, else the
    documented canonical neutral (knees bent 20 deg, head level, feet straight)."""
    try:
        from robodance.motion.pose import neutral_pose
    except ImportError:
        log.debug("robodance.motion.pose.neutral_pose unavailable; using the built-in neutral reference")
        return HumanReference(math.radians(20.0), 0.0, 0.0, 0.0, 0.0)
    return human_reference(neutral_pose())


# ---------------------------------------------------------------------------------------
# the retargeter
# ---------------------------------------------------------------------------------------

def retarget_angles(
    positions_m: np.ndarray,
    *,
    fps: float,
    stand_rad: dict[str, float] | None = None,
    limits_rad: dict[str, tuple[float, float]] | None = None,
    config: RetargetConfig = RetargetConfig(),
    reference: HumanReference | None = None,
) -> dict[str, np.ndarray]:
    """All 20 OP3 joint angles of a keypoint sequence, unclipped.

    positions_m: (T, 19, 3) canonical keypoints, metres; fps: frame rate, Hz.
    stand_rad: stand pose per OP3 joint (missing: the OP3 bent stand). limits_rad:
    (min, max) per joint, used to pick the shoulder branch (missing: the OP3 IK limits).
    Returns {joint name: (T,) float64 rad} for every name in :data:`OP3_JOINTS`.
    """
    cfg = config
    stand = dict(_OP3_STAND)
    if stand_rad:
        stand.update(stand_rad)
    lim = {n: (-math.pi / 2, math.pi / 2) for n in OP3_JOINTS}
    lim["l_sho_roll"] = (-0.3 * math.pi, 0.5 * math.pi)
    lim["r_sho_roll"] = (-0.5 * math.pi, 0.3 * math.pi)
    if limits_rad:
        lim.update(limits_rad)
    ref = reference if reference is not None else default_human_reference()

    p = lowpass_keypoints(positions_m, fps=fps, cutoff_hz=cfg.lowpass_hz, order=cfg.lowpass_order)
    t = p.shape[0]
    m = _human_measures(p)
    r_up = m["r_up"]
    q: dict[str, np.ndarray] = {}

    # arms
    for side, el_sign in (("l", -1.0), ("r", 1.0)):
        upper = _bone(p, r_up, f"{side}_shoulder", f"{side}_elbow")
        fore = _bone(p, r_up, f"{side}_elbow", f"{side}_wrist")
        pitch, roll = _shoulder(upper, side=side, limits=lim, stand_pitch=stand[f"{side}_sho_pitch"],
                                fps=fps, cfg=cfg)
        q[f"{side}_sho_pitch"] = pitch
        q[f"{side}_sho_roll"] = roll
        theta = _angle_between(upper, fore)
        if cfg.elbow_mode == "op3_sign":
            q[f"{side}_el"] = el_sign * theta
        else:
            q[f"{side}_el"] = theta * _elbow_plane_cosine(upper, fore, pitch, roll, side)

    # head, relative to the neutral
    q["head_pan"] = stand["head_pan"] + _wrap(m["head_pan"] - ref.head_pan_rad)
    q["head_tilt"] = stand["head_tilt"] + (m["head_tilt"] - ref.head_tilt_rad)

    # legs
    if cfg.leg_mode == "copy":
        for side, k_sign in (("l", 1.0), ("r", -1.0)):
            yaw = -m[f"{side}_heading"]
            roll, pitch = _hip_from_thigh(m[f"{side}_thigh"], yaw, side)
            knee = k_sign * m[f"{side}_knee_bend"]
            q[f"{side}_hip_yaw"] = yaw
            q[f"{side}_hip_roll"] = roll
            q[f"{side}_hip_pitch"] = pitch
            q[f"{side}_knee"] = knee
    else:
        bend = 0.5 * (m["l_knee_bend"] + m["r_knee_bend"]) - ref.knee_bend_rad
        dk = np.clip(cfg.knee_gain * bend, cfg.knee_delta_min_rad, cfg.knee_delta_max_rad)
        roll_h = 0.5 * (m["l_roll0"] + m["r_roll0"]) - ref.hip_roll_rad
        sway = np.clip(cfg.sway_gain * roll_h, -cfg.max_sway_rad, cfg.max_sway_rad)
        heading = 0.5 * (m["l_heading"] + m["r_heading"]) - ref.foot_heading_rad
        yaw = np.clip(-cfg.hip_yaw_gain * _wrap(heading), -cfg.max_hip_yaw_rad, cfg.max_hip_yaw_rad)
        for side, k_sign in (("l", 1.0), ("r", -1.0)):
            # k_sign * knee grows with the bend on both sides; hip pitch takes -share of it
            q[f"{side}_knee"] = stand[f"{side}_knee"] + k_sign * dk
            q[f"{side}_hip_pitch"] = stand[f"{side}_hip_pitch"] - k_sign * cfg.hip_share * dk
            q[f"{side}_hip_roll"] = stand[f"{side}_hip_roll"] + sway
            q[f"{side}_hip_yaw"] = stand[f"{side}_hip_yaw"] + yaw
    for side in ("l", "r"):
        q[f"{side}_ank_pitch"] = q[f"{side}_hip_pitch"] + q[f"{side}_knee"]
        q[f"{side}_ank_roll"] = q[f"{side}_hip_roll"].copy()
    for k in q:
        q[k] = np.broadcast_to(np.asarray(q[k], dtype=np.float64), (t,)).copy()
    return q


def retarget(
    poses: PoseSequence,
    profile: RobotProfile,
    *,
    config: RetargetConfig = RetargetConfig(),
    reference: HumanReference | None = None,
) -> JointTrajectory:
    """Retarget a canonical pose sequence to the joints of ``profile`` (seed 002 eq. 10).

    poses.positions_m: (T, 19, 3) metres on the canonical skeleton at ``poses.fps``.
    Returns a JointTrajectory at ``poses.fps`` (t0 = 0), positions (T, n_joints) float64
    rad in ``profile.joint_names`` order, MJCF convention, clipped to the joint ranges
    when ``config.clip_to_limits``. The profile's joints must be a subset of
    :data:`OP3_JOINTS` (ProfileError otherwise); joints it lacks (e.g. hip yaw) are
    taken at the OP3 stand value inside the computation. ``reference`` defaults to
    :func:`default_human_reference`. Raises MotionError for a malformed sequence.
    """
    pos = np.asarray(poses.positions_m)
    if pos.ndim != 3 or pos.shape[1:] != (len(JOINT_NAMES), 3):
        raise MotionError(
            f"retarget expects positions of shape (T, {len(JOINT_NAMES)}, 3) on the canonical skeleton; "
            f"found {pos.shape}; convert the motion with robodance.motion first"
        )
    if tuple(poses.joint_names) != JOINT_NAMES:
        raise MotionError(
            f"retarget expects the canonical joint order {JOINT_NAMES}; found {tuple(poses.joint_names)}"
        )
    if pos.shape[0] < 1:
        raise MotionError("retarget got an empty pose sequence (T = 0); expected at least one frame")
    fps = float(poses.fps)
    if not (math.isfinite(fps) and fps > 0):
        raise MotionError(f"pose sequence fps must be finite and > 0; found {poses.fps!r}")
    if not np.all(np.isfinite(pos)):
        bad = int(np.count_nonzero(~np.isfinite(pos).all(axis=-1)))
        raise MotionError(f"pose sequence has {bad} non-finite keypoints; fill or drop those frames before retargeting")
    unknown = [n for n in profile.joint_names if n not in OP3_JOINTS]
    if unknown:
        raise ProfileError(
            f"robot {profile.name!r} has joints {unknown} this retargeter cannot drive; "
            f"it supports the OP3 joint names {', '.join(OP3_JOINTS)}"
        )
    stand = dict(zip(profile.joint_names, profile.stand_pose_rad))
    limits = {j.name: (j.min_rad, j.max_rad) for j in profile.joints}
    q = retarget_angles(pos, fps=fps, stand_rad=stand, limits_rad=limits, config=config, reference=reference)
    out = np.stack([q[n] for n in profile.joint_names], axis=1)
    if config.clip_to_limits:
        lo = np.array([j.min_rad for j in profile.joints])
        hi = np.array([j.max_rad for j in profile.joints])
        clipped = np.clip(out, lo, hi)
        n_clip = np.count_nonzero(clipped != out, axis=0)
        if n_clip.any():
            log.info("retarget clipped to joint ranges: %s", ", ".join(
                f"{n} {c} frames" for n, c in zip(profile.joint_names, n_clip) if c))
        out = clipped
    return JointTrajectory(joint_names=profile.joint_names, rate_hz=fps, positions_rad=out, t0_s=0.0)
