"""Synthetic joint trajectories for exercising the simulator (tests, benchmarks, smoke runs).

Not choreography: these are hand-written periodic moves around the profile's stand
pose, phrased in beats, that stay inside the profile's velocity and acceleration
limits so the safety function need not change them.
"""

from __future__ import annotations

import math

import numpy as np

from robodance.robot.profile import RobotProfile
from robodance.types import JointTrajectory


def _mirror(profile: RobotProfile, q: np.ndarray, name: str, delta_left: np.ndarray, *, same_phase: bool = True) -> None:
    """Add ``delta_left`` to the left joint and its mirror image to the right joint.

    The OP3 axis table makes a mirrored pose the negated angle on the right side
    (l_sho_pitch -0.534 <-> r_sho_pitch +0.534 in the bent stand), so the right joint
    gets -delta for a mirrored move, +delta for the opposite (anti-phase) one.
    """
    names = profile.joint_names
    for side, sgn in (("l_", 1.0), ("r_", -1.0 if same_phase else 1.0)):
        j = side + name
        if j in names:
            q[:, names.index(j)] += sgn * delta_left


def arm_dance(
    profile: RobotProfile,
    *,
    duration_s: float,
    rate_hz: float,
    tempo_bpm: float = 120.0,
    amplitude_rad: float = 0.3,
    knee_bounce_rad: float = 0.08,
    t0_s: float = 0.0,
) -> JointTrajectory:
    """A beat-phrased upper-body dance with a small knee bounce (feet stay flat).

    Four phrases of 8 beats cycle: arm pumps (shoulder pitch, anti-phase), arm raises
    (shoulder roll), elbow pumps with head nods, and a head pan with arm sway; phrases
    cross-fade over 2 beats, and the dance fades in from the stand pose at rest over the
    first 2 beats and back to it over the last 2. Returns (T, n) rad at ``rate_hz``, T = round(duration_s *
    rate_hz). Peak speeds stay under ~0.8x the profile's velocity limit for amplitudes
    up to 0.3 rad at 120 bpm.
    """
    if not (duration_s > 0 and rate_hz > 0 and tempo_bpm > 0):
        raise ValueError("duration_s, rate_hz and tempo_bpm must be positive")
    n_t = int(round(duration_s * rate_hz))
    t = np.arange(n_t) / rate_hz
    beat = 60.0 / tempo_bpm
    w = math.pi / beat                      # one cycle per 2 beats
    stand = np.array(profile.stand_pose_rad, dtype=np.float64)
    q = np.tile(stand, (n_t, 1))
    phrase = 8 * beat
    fade = 2 * beat

    def weight(p: int) -> np.ndarray:
        """Raised-cosine window of phrase kind p (0..3), periodic every 4 phrases."""
        u = np.mod(t - p * phrase + fade / 2, 4 * phrase)       # time into this kind's slot
        ramp_up = np.clip(u / fade, 0, 1)
        ramp_dn = np.clip((phrase + fade - u) / fade, 0, 1)
        win = np.minimum(ramp_up, ramp_dn)
        return 0.5 - 0.5 * np.cos(math.pi * win)

    a = amplitude_rad
    s1, c1 = np.sin(w * t), np.cos(w * t)
    w0, w1, w2, w3 = (weight(p) for p in range(4))
    # 0: arm pumps, shoulder pitch anti-phase (forward is negative on the left)
    _mirror(profile, q, "sho_pitch", -a * s1 * w0, same_phase=False)
    _mirror(profile, q, "el", -0.5 * a * (1 - c1) * w0)
    # 1: arm raises sideways (roll toward horizontal), mirrored
    _mirror(profile, q, "sho_roll", -a * (1 - c1) * w1)
    # 2: elbow pumps and head nods
    _mirror(profile, q, "el", -a * s1 * w2)
    names = profile.joint_names
    if "head_tilt" in names:
        q[:, names.index("head_tilt")] += 0.5 * a * s1 * w2
    # 3: head pan with a slow arm sway
    if "head_pan" in names:
        q[:, names.index("head_pan")] += a * np.sin(0.5 * w * t) * w3
    _mirror(profile, q, "sho_pitch", -0.6 * a * np.sin(0.5 * w * t) * w3)
    # knee bounce on every beat, feet kept flat (ank_pitch = hip_pitch + knee)
    if knee_bounce_rad > 0:
        b = knee_bounce_rad * (0.5 - 0.5 * np.cos(2 * w * t))
        _mirror(profile, q, "knee", b)
        _mirror(profile, q, "hip_pitch", -0.5 * b)
        _mirror(profile, q, "ank_pitch", 0.5 * b)
    # start and end at rest: fade the whole dance in over the first 2 beats and out over the
    # last 2 (zero speed at both ends, like every limited pipeline dance)
    u = np.clip(np.minimum(t, t[-1] - t) / (2 * beat), 0.0, 1.0)
    q = stand + (0.5 - 0.5 * np.cos(np.pi * u))[:, None] * (q - stand)
    lo = np.array([j.min_rad for j in profile.joints])
    hi = np.array([j.max_rad for j in profile.joints])
    q = np.clip(q, lo, hi)
    return JointTrajectory(joint_names=profile.joint_names, rate_hz=float(rate_hz), positions_rad=q, t0_s=t0_s)


def hold(profile: RobotProfile, pose_rad: np.ndarray | None = None, *, duration_s: float, rate_hz: float) -> JointTrajectory:
    """Hold one pose (default: the stand pose) for ``duration_s``; (T, n) rad."""
    p = np.array(profile.stand_pose_rad if pose_rad is None else pose_rad, dtype=np.float64)
    n_t = int(round(duration_s * rate_hz))
    return JointTrajectory(joint_names=profile.joint_names, rate_hz=float(rate_hz), positions_rad=np.tile(p, (n_t, 1)))
