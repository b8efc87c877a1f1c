"""Authoring of the built-in dance-move library: keyframed joint angles -> keypoints.

A move is written as a handful of keyframes on a beat grid. Each keyframe is a full
pose given as its *differences from the neutral stance* in the human-readable
channels of :mod:`robodance.motion.kinematics` (degrees for angles, metres for the
small pelvis and foot offsets); channels a keyframe does not name are at neutral.
Between keyframes each channel is interpolated either

- ``"ease"``: minimum-jerk (quintic smoothstep, s = 10u^3 - 15u^4 + 6u^5): velocity
  and acceleration are zero at every keyframe, so keyframes read as accents, or
- ``"spline"``: a C2 cubic spline through all keyframes with zero end velocity, for
  flowing motions (waves, circles, sways); the pelvis and foot channels are always
  eased so the feet never dip below the floor and the sway never overshoots.

The channels are then run through the forward kinematics, giving (T, 19, 3)
keypoints with constant bone lengths, feet planted (z = 0 at the toes, fixed xy)
except where a move lifts a foot a couple of centimetres, knee bend within 25 deg
of neutral and lateral pelvis sway within 4 cm: a small humanoid falls if its legs
copy a human dancer, so the arms, torso and head carry the dance.

Every move starts and ends exactly in :func:`robodance.motion.pose.neutral_pose`
(first keyframe at beat 0 and last at ``n_beats`` are neutral), so moves chain.
The tempos are 3600/k bpm for an integer k, so at 60 fps a beat is exactly k frames
and every integer beat (where the accents are) is a frame index.

Run ``python -m robodance.motion.authoring`` to regenerate
``robodance/data/moves.npz`` (deterministic, byte for byte).
"""

from __future__ import annotations

import io
import logging
import os
import sys
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robodance.errors import MotionError
from robodance.motion.kinematics import BODY, CHANNELS, NEUTRAL, forward_kinematics
from robodance.motion.skeleton import JOINT_INDEX, JOINT_NAMES, PARENTS
from robodance.types import Move

log = logging.getLogger(__name__)

FPS = 60.0
LIBRARY_FORMAT_VERSION = 1

#: Authored channel ranges the robot can follow (OP3 IK limits mapped to the
#: authoring convention, see kinematics): shoulder pitch +-90, shoulder roll 0..140
#: (OP3 l_sho_roll in [-0.3pi, 0.5pi] is 144..0 here), elbow +-90.
CHANNEL_LIMITS: dict[str, tuple[float, float]] = {
    "pelvis_dx": (-0.02, 0.02),
    "pelvis_dy": (-0.04, 0.04),
    "pelvis_dz": (-0.05, 0.01),
    "torso_pitch": (-12.0, 15.0),
    "torso_roll": (-10.0, 10.0),
    "torso_yaw": (-25.0, 25.0),
    "head_pitch": (-30.0, 30.0),
    "head_roll": (-25.0, 25.0),
    "head_yaw": (-50.0, 50.0),
    "l_sho_pitch": (-90.0, 90.0),
    "l_sho_roll": (0.0, 140.0),
    "l_elbow": (-90.0, 90.0),
    "r_sho_pitch": (-90.0, 90.0),
    "r_sho_roll": (0.0, 140.0),
    "r_elbow": (-90.0, 90.0),
    "l_foot_lift": (0.0, 0.03),
    "r_foot_lift": (0.0, 0.03),
    "l_toe_lift": (0.0, 0.04),
    "r_toe_lift": (0.0, 0.04),
}

#: Channels always eased (no spline overshoot): feet never dip below the floor and the
#: pelvis never sways past its keyframes.
EASE_ALWAYS = frozenset(
    {"pelvis_dx", "pelvis_dy", "pelvis_dz", "l_foot_lift", "r_foot_lift", "l_toe_lift", "r_toe_lift"}
)

MAX_KNEE_CHANGE_DEG = 25.0
#: Peak angular speed of any authored angle channel at the authored tempo (deg/s);
#: the robot stage retimes or shrinks further for slower servos.
MAX_CHANNEL_SPEED_DEG_S = 720.0
MIN_HAND_TORSO_DISTANCE_M = 0.13  # wrist/elbow to the pelvis-chest segment

# ---------------------------------------------------------------------------
# Keyframes


@dataclass(frozen=True)
class Key:
    """One keyframe: at ``beat`` the pose is neutral + ``values`` (absolute channel values)."""

    beat: float
    values: Mapping[str, float] = field(default_factory=dict)


def K(beat: float, *parts: Mapping[str, float], **channels: float) -> Key:
    """Keyframe at ``beat`` from pose fragments (dicts) and channel=value keywords."""
    vals: dict[str, float] = {}
    for p in parts:
        vals.update(p)
    vals.update(channels)
    unknown = set(vals) - set(CHANNELS)
    if unknown:
        raise KeyError(f"unknown channel(s) {sorted(unknown)}; valid: {', '.join(CHANNELS)}")
    return Key(float(beat), vals)


def L(pitch: float, roll: float, elbow: float) -> dict[str, float]:
    """Left arm: shoulder pitch (+ fwd), shoulder roll (0 down, 90 sideways), elbow (+ hand in), deg."""
    return {"l_sho_pitch": pitch, "l_sho_roll": roll, "l_elbow": elbow}


def R(pitch: float, roll: float, elbow: float) -> dict[str, float]:
    """Right arm, same convention as :func:`L` (mirror-symmetric)."""
    return {"r_sho_pitch": pitch, "r_sho_roll": roll, "r_elbow": elbow}


def B(pitch: float, roll: float, elbow: float) -> dict[str, float]:
    """Both arms, mirror-symmetric."""
    return {**L(pitch, roll, elbow), **R(pitch, roll, elbow)}


def mirror(values: Mapping[str, float]) -> dict[str, float]:
    """Left-right mirror of a pose fragment (swap l_/r_, negate lateral/roll/yaw)."""
    out: dict[str, float] = {}
    for k, v in values.items():
        if k.startswith("l_"):
            out["r_" + k[2:]] = v
        elif k.startswith("r_"):
            out["l_" + k[2:]] = v
        elif k in ("pelvis_dy", "torso_roll", "torso_yaw", "head_roll", "head_yaw"):
            out[k] = -v
        else:
            out[k] = v
    return out


NEUTRAL_ARMS = B(NEUTRAL["l_sho_pitch"], NEUTRAL["l_sho_roll"], NEUTRAL["l_elbow"])
HAND_ON_HIP = (0.0, 45.0, 85.0)  # wrist at the side of the waist, elbow out


@dataclass(frozen=True)
class MoveSpec:
    """The definition of one authored move (the source of a :class:`robodance.types.Move`)."""

    name: str
    energy: int
    tempo_bpm: float
    n_beats: int
    tags: tuple[str, ...]
    keys: tuple[Key, ...]
    interp: str = "ease"  # "ease" | "spline"
    description: str = ""
    #: False: every keyframe is a full pose (unnamed channels at neutral). True: a
    #: channel's knots are only the keyframes that name it (plus the neutral end keys),
    #: so e.g. the arms can glide across keyframes that only move the pelvis.
    sparse: bool = False


def _minimum_jerk(u: np.ndarray) -> np.ndarray:
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def channel_curves(spec: MoveSpec, beats: np.ndarray) -> dict[str, np.ndarray]:
    """Interpolated channel values (T,) at ``beats`` (float beat positions) for ``spec``."""
    keys = sorted(spec.keys, key=lambda k: k.beat)
    kb = np.array([k.beat for k in keys])
    if np.any(np.diff(kb) <= 0):
        raise MotionError(f"move {spec.name!r}: two keyframes at the same beat ({kb.tolist()})")
    used = set().union(*(k.values.keys() for k in keys))
    curves: dict[str, np.ndarray] = {}
    for ch in CHANNELS:
        if ch not in used:
            continue
        if spec.sparse:
            ck = [k for i, k in enumerate(keys) if ch in k.values or i in (0, len(keys) - 1)]
        else:
            ck = keys
        kb = np.array([k.beat for k in ck])
        kv = np.array([k.values.get(ch, NEUTRAL[ch]) for k in ck], dtype=np.float64)
        if spec.interp == "ease" or ch in EASE_ALWAYS:
            seg = np.clip(np.searchsorted(kb, beats, side="right") - 1, 0, len(kb) - 2)
            u = np.clip((beats - kb[seg]) / (kb[seg + 1] - kb[seg]), 0.0, 1.0)
            curves[ch] = kv[seg] + (kv[seg + 1] - kv[seg]) * _minimum_jerk(u)
        elif spec.interp == "spline":
            from scipy.interpolate import CubicSpline

            curves[ch] = CubicSpline(kb, kv, bc_type="clamped")(beats)
        else:
            raise MotionError(f"move {spec.name!r}: unknown interpolation {spec.interp!r}; use 'ease' or 'spline'")
    return curves


def n_frames(n_beats: int, tempo_bpm: float, fps: float) -> int:
    """T = round(n_beats * 60 / tempo_bpm * fps) + 1 (last frame on the next beat)."""
    return int(round(n_beats * 60.0 / tempo_bpm * fps)) + 1


def knee_bend_deg(positions_m: np.ndarray) -> np.ndarray:
    """(T, 2) left/right knee bend (0 = straight), degrees, atan2(|u x v|, u.v)."""
    out = []
    for s in ("l", "r"):
        u = positions_m[:, JOINT_INDEX[f"{s}_knee"]] - positions_m[:, JOINT_INDEX[f"{s}_hip"]]
        v = positions_m[:, JOINT_INDEX[f"{s}_ankle"]] - positions_m[:, JOINT_INDEX[f"{s}_knee"]]
        out.append(np.degrees(np.arctan2(np.linalg.norm(np.cross(u, v), axis=-1), np.sum(u * v, -1))))
    return np.stack(out, -1)


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(np.sum((p - a) * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=-1)


def check_move(spec: MoveSpec, curves: Mapping[str, np.ndarray], positions_m: np.ndarray, *, fps: float) -> None:
    """Raise MotionError if an authored move breaks the robot-safe authoring rules."""
    for ch, v in curves.items():
        lo, hi = CHANNEL_LIMITS[ch]
        if v.min() < lo - 1e-9 or v.max() > hi + 1e-9:
            raise MotionError(
                f"move {spec.name!r}: channel {ch} spans [{v.min():.3f}, {v.max():.3f}], outside the "
                f"authoring range [{lo}, {hi}]"
            )
    for ch, v in curves.items():
        if ch in EASE_ALWAYS or v.shape[0] < 2:
            continue
        speed = np.abs(np.diff(v)).max() * fps
        if speed > MAX_CHANNEL_SPEED_DEG_S:
            raise MotionError(
                f"move {spec.name!r}: channel {ch} moves at {speed:.0f} deg/s; keep <= "
                f"{MAX_CHANNEL_SPEED_DEG_S:.0f} deg/s (spread the change over more of the beat)"
            )
    knee = knee_bend_deg(positions_m)
    if np.abs(knee - BODY.neutral_knee_bend_deg).max() > MAX_KNEE_CHANGE_DEG:
        raise MotionError(f"move {spec.name!r}: knee bend reaches {knee.max():.1f} deg")
    pelvis, chest = positions_m[:, JOINT_INDEX["pelvis"]], positions_m[:, JOINT_INDEX["chest"]]
    for jn in ("l_wrist", "r_wrist", "l_elbow", "r_elbow"):
        d = _segment_distance(positions_m[:, JOINT_INDEX[jn]], pelvis, chest)
        if d.min() < MIN_HAND_TORSO_DISTANCE_M:
            raise MotionError(
                f"move {spec.name!r}: {jn} comes {d.min():.3f} m from the spine at frame "
                f"{int(d.argmin())}; keep >= {MIN_HAND_TORSO_DISTANCE_M} m (self-collision)"
            )
    d = np.linalg.norm(
        positions_m[:, JOINT_INDEX["l_wrist"]] - positions_m[:, JOINT_INDEX["r_wrist"]], axis=-1
    )
    if d.min() < 0.05:
        raise MotionError(f"move {spec.name!r}: the wrists come {d.min():.3f} m apart (collide)")
    if positions_m[..., 2].min() < -1e-6:
        raise MotionError(f"move {spec.name!r}: a keypoint goes below the floor")


def build_move(spec: MoveSpec, *, fps: float = FPS) -> Move:
    """Sample a MoveSpec at ``fps`` into a :class:`robodance.types.Move` (checked)."""
    if spec.energy not in (1, 2, 3):
        raise MotionError(f"move {spec.name!r}: energy must be 1, 2 or 3; found {spec.energy}")
    if spec.n_beats not in (2, 4, 8):
        raise MotionError(f"move {spec.name!r}: n_beats must be 2, 4 or 8; found {spec.n_beats}")
    keys = sorted(spec.keys, key=lambda k: k.beat)
    if keys[0].beat != 0.0 or keys[-1].beat != spec.n_beats or keys[0].values or keys[-1].values:
        raise MotionError(
            f"move {spec.name!r}: the first keyframe must be neutral at beat 0 and the last neutral "
            f"at beat {spec.n_beats}"
        )
    t = n_frames(spec.n_beats, spec.tempo_bpm, fps)
    beats = np.arange(t) * spec.tempo_bpm / (60.0 * fps)
    beats[-1] = spec.n_beats  # exact, whatever the rounding of T
    curves = channel_curves(spec, beats)
    pos = forward_kinematics(curves)
    check_move(spec, curves, pos, fps=fps)
    return Move(
        name=spec.name,
        energy=spec.energy,
        tempo_bpm=float(spec.tempo_bpm),
        n_beats=spec.n_beats,
        fps=float(fps),
        positions_m=pos.astype(np.float32),
        tags=tuple(spec.tags),
    )


# ---------------------------------------------------------------------------
# The moves


def bpm(frames_per_beat: int) -> float:
    """The tempo whose beat is exactly ``frames_per_beat`` frames at 60 fps."""
    return 3600.0 / frames_per_beat


def _alternating(n_beats: int, a: Mapping[str, float], b: Mapping[str, float], *, start: float = 1.0,
                 step: float = 1.0, end_gap: float = 1.0) -> list[Key]:
    """Keys alternating a, b, a, ... at start, start+step, ... up to n_beats - end_gap."""
    keys = [K(0)]
    t, i = start, 0
    while t <= n_beats - end_gap + 1e-9:
        keys.append(K(t, a if i % 2 == 0 else b))
        t += step
        i += 1
    keys.append(K(n_beats))
    return keys


def _circle(n_beats: int, side: str, *, center: tuple[float, float], radius: tuple[float, float],
            elbow: float, direction: float, phase0: float = 0.0, per_beat: float = 1.0,
            extra: Mapping[str, float] | None = None) -> list[Key]:
    """Arm circle keyframes (pitch/roll on an ellipse), one circle per ``1/per_beat`` beats."""
    keys = [K(0)]
    t = 0.5
    while t <= n_beats - 0.5 + 1e-9:
        phi = phase0 + direction * 2.0 * np.pi * per_beat * (t - 0.5)
        arm: dict[str, float] = {}
        sides = ("l", "r") if side == "both" else (side,)
        for s in sides:
            arm[f"{s}_sho_pitch"] = center[0] + radius[0] * np.cos(phi)
            arm[f"{s}_sho_roll"] = center[1] + radius[1] * np.sin(phi)
            arm[f"{s}_elbow"] = elbow
        keys.append(K(t, arm, extra or {}))
        t += 0.25
    keys.append(K(n_beats))
    return keys


def _alt_circles(n_beats: int) -> list[Key]:
    """Left and right arms circling forward half a cycle apart ("the swim")."""
    keys = [K(0)]
    t = 0.5
    while t <= n_beats - 0.5 + 1e-9:
        phi = 2.0 * np.pi * 0.5 * (t - 0.5)  # one circle per 2 beats
        vals = {}
        for s, ph in (("l", phi), ("r", phi + np.pi)):
            vals[f"{s}_sho_pitch"] = 35.0 + 45.0 * np.cos(ph)
            vals[f"{s}_sho_roll"] = 50.0 + 30.0 * np.sin(ph)
            vals[f"{s}_elbow"] = 15.0
        vals["torso_yaw"] = 8.0 * np.sin(phi)
        keys.append(K(t, vals))
        t += 0.25
    keys.append(K(n_beats))
    return keys


def _bounce_keys(n_beats: int, down: Mapping[str, float], up: Mapping[str, float], *,
                 depth_m: float) -> list[Key]:
    """Down on every beat (accent), up on the off-beats."""
    keys = [K(0)]
    for b in range(1, n_beats):
        keys.append(K(b - 0.5, up))
        keys.append(K(b, down, pelvis_dz=-depth_m))
    keys.append(K(n_beats - 0.5, up))
    keys.append(K(n_beats))
    return keys


def move_specs() -> tuple[MoveSpec, ...]:
    """The definitions of every built-in move, in library order."""
    S: list[MoveSpec] = []

    def add(name, energy, tempo, n_beats, tags, keys, interp="ease", description="", sparse=False):
        S.append(MoveSpec(name, energy, float(tempo), n_beats, tuple(tags), tuple(keys), interp, description,
                          sparse))

    # --- waves ---------------------------------------------------------------
    wave_r = [K(0), K(1, R(0, 120, -60), head_roll=-8),
              K(1.5, R(0, 120, -10), head_roll=-8), K(2, R(0, 120, -60), head_roll=-8),
              K(2.5, R(0, 120, -10), head_roll=-8), K(3, R(0, 120, -60), head_roll=-8), K(4)]
    add("wave_right", 1, bpm(40), 4, ("arms", "head"), wave_r, "spline", "right hand waves above the shoulder")
    add("wave_left", 1, bpm(40), 4, ("arms", "head"), [K(k.beat, mirror(k.values)) for k in wave_r],
        "spline", "left hand waves above the shoulder")
    add("wave_both_overhead", 2, bpm(32), 4, ("arms", "torso"),
        [K(0), K(1, B(-10, 130, -30), torso_roll=6), K(2, B(-10, 130, 30), torso_roll=-6),
         K(3, B(-10, 130, -30), torso_roll=6), K(4)], "spline", "both arms up, swaying side to side")
    add("arm_wave_ripple", 2, bpm(36), 4, ("arms",),
        [K(0), K(0.5, L(0, 90, 40), R(0, 90, -40)), K(1, L(0, 90, -40), R(0, 90, 40)),
         K(1.5, L(0, 90, 40), R(0, 90, -40)), K(2, L(0, 90, -40), R(0, 90, 40)),
         K(2.5, L(0, 90, 40), R(0, 90, -40)), K(3, L(0, 90, -40), R(0, 90, 40)), K(4)], "spline",
        "arms out sideways, forearms rippling up and down in opposition")

    # --- arm swings ----------------------------------------------------------
    add("arm_swing_alternate", 2, bpm(36), 4, ("arms", "knees"),
        [K(0), K(1, L(70, 15, 20), R(-45, 15, 20), pelvis_dz=-0.02),
         K(2, L(-45, 15, 20), R(70, 15, 20), pelvis_dz=-0.02),
         K(3, L(70, 15, 20), R(-45, 15, 20), pelvis_dz=-0.02), K(4)], "spline",
        "arms swing forward and back in opposition, knees dip on the beat")
    add("arm_swing_together", 1, bpm(42), 4, ("arms",),
        [K(0), K(1, B(60, 20, 20)), K(2, B(-35, 20, 15)), K(3, B(60, 20, 20)), K(4)], "spline",
        "both arms swing forward and back together")
    add("arm_swing_big", 3, bpm(30), 4, ("arms", "knees", "torso"),
        [K(0), K(1, B(85, 15, 10), pelvis_dz=-0.03, torso_pitch=-4),
         K(2, B(-60, 15, 10), torso_pitch=6), K(3, B(85, 15, 10), pelvis_dz=-0.03, torso_pitch=-4), K(4)],
        "spline", "big two-arm swing up to shoulder height with a knee dip")

    # --- arm circles ---------------------------------------------------------
    add("arm_circles_forward", 2, bpm(34), 4, ("arms",),
        _circle(4, "both", center=(45, 60), radius=(40, 35), elbow=10, direction=1.0), "spline",
        "both arms circle forward, one circle per beat")
    add("arm_circles_backward", 2, bpm(36), 4, ("arms",),
        _circle(4, "both", center=(45, 60), radius=(40, 35), elbow=10, direction=-1.0), "spline",
        "both arms circle backward, one circle per beat")
    add("swim_circles", 3, bpm(30), 8, ("arms", "torso"), _alt_circles(8), "spline",
        "alternating forward arm circles with a shoulder twist")
    add("side_circles", 1, bpm(45), 4, ("arms",),
        _circle(4, "both", center=(15, 95), radius=(25, 25), elbow=0, direction=1.0, per_beat=0.5),
        "spline", "arms out sideways drawing slow circles")

    # --- punches -------------------------------------------------------------
    chamber = (45, 30, 70)
    add("punch_forward", 3, bpm(28), 4, ("arms", "torso"),
        [K(0), K(0.5, L(*chamber), R(*chamber)),
         K(1, L(*chamber), R(85, 10, 0), torso_yaw=12), K(1.5, L(*chamber), R(*chamber)),
         K(2, L(85, 10, 0), R(*chamber), torso_yaw=-12), K(2.5, L(*chamber), R(*chamber)),
         K(3, L(*chamber), R(85, 10, 0), torso_yaw=12), K(3.5, L(*chamber), R(*chamber)), K(4)],
        "ease", "alternating straight punches forward with a torso twist")
    up_chamber = (10, 60, -60)
    add("punch_up", 3, bpm(29), 4, ("arms", "knees"),
        [K(0), K(0.5, L(*up_chamber), R(*up_chamber)),
         K(1, L(*up_chamber), R(-20, 140, 0), pelvis_dz=-0.02), K(1.5, L(*up_chamber), R(*up_chamber)),
         K(2, L(-20, 140, 0), R(*up_chamber), pelvis_dz=-0.02), K(2.5, L(*up_chamber), R(*up_chamber)),
         K(3, L(*up_chamber), R(-20, 140, 0), pelvis_dz=-0.02), K(3.5, L(*up_chamber), R(*up_chamber)), K(4)],
        "ease", "alternating punches to the sky, knees dip on the beat")
    add("double_punch_forward", 3, bpm(27), 4, ("arms", "knees"),
        [K(0), K(0.5, B(*chamber)), K(1, B(85, 12, 0), pelvis_dz=-0.025), K(1.5, B(*chamber)),
         K(2, B(85, 12, 0), pelvis_dz=-0.025), K(2.5, B(*chamber)), K(3, B(85, 12, 0), pelvis_dz=-0.025),
         K(3.5, B(*chamber)), K(4)], "ease", "both fists punch forward together on the beat")
    add("fist_pump", 3, bpm(28), 4, ("arms", "knees", "head"),
        [K(0), K(0.5, R(-10, 110, -50)), K(1, R(-15, 140, -10), pelvis_dz=-0.02, head_pitch=-10),
         K(1.5, R(-10, 110, -50)), K(2, R(-15, 140, -10), pelvis_dz=-0.02, head_pitch=-10),
         K(2.5, R(-10, 110, -50)), K(3, R(-15, 140, -10), pelvis_dz=-0.02, head_pitch=-10), K(4)],
        "ease", "right fist pumps up on each beat")

    # --- claps ---------------------------------------------------------------
    clap_open, clap_shut = B(70, 40, 40), B(75, 16, 78)
    add("clap_front", 2, bpm(32), 4, ("arms", "head"),
        [K(0), K(0.5, clap_open), K(1, clap_shut, head_pitch=10), K(1.5, clap_open),
         K(2, clap_shut, head_pitch=10), K(2.5, clap_open), K(3, clap_shut, head_pitch=10), K(4)],
        "ease", "claps in front of the chest on beats 1, 2, 3")
    add("clap_bounce", 2, bpm(29), 4, ("arms", "knees"),
        _bounce_keys(4, clap_shut, clap_open, depth_m=0.03), "ease",
        "knee bounce with a clap on every beat")
    add("clap_high_low", 2, bpm(30), 4, ("arms", "torso"),
        [K(0), K(0.5, B(40, 40, 40)), K(1, B(45, 16, 78), torso_pitch=5), K(1.5, B(40, 50, 40)),
         K(2, B(88, 16, 78), torso_pitch=-4), K(2.5, B(40, 40, 40)), K(3, B(45, 16, 78), torso_pitch=5),
         K(4)], "ease", "clap low, clap high, clap low")

    # --- the robot and disco ---------------------------------------------------
    robot_poses = [
        (1, {**L(0, 90, -70), **R(0, 90, 50), "head_yaw": 30}),
        (2, {**L(0, 90, 50), **R(0, 90, -70), "head_yaw": -30, "torso_yaw": -10}),
        (3, B(0, 90, -70)),
        (4, {**B(85, 10, 0), "head_pitch": 15}),
        (5, {**B(85, 40, 80), "torso_yaw": 10, "head_yaw": 30}),
        (6, {**B(85, 40, 80), "torso_yaw": -10, "head_yaw": -30}),
        (7, B(0, 90, 50)),
    ]
    robot = [K(0)]
    for b, pose in robot_poses:  # snap on the beat, hold half a beat
        robot += [K(b, pose), K(b + 0.5, pose)]
    robot.append(K(8))
    add("the_robot", 2, bpm(40), 8, ("arms", "head", "torso"), robot, "ease",
        "staccato robot: cactus arms, head snaps, hold, next pose on the beat")
    point_up_r, point_down_r = R(-15, 140, 0), R(50, 12, 75)
    hip_l = L(*HAND_ON_HIP)
    disco_r = [K(0), K(1, point_up_r, hip_l, torso_roll=-5, head_yaw=-20, head_pitch=-15),
               K(2, point_down_r, hip_l, torso_roll=4, head_yaw=10, head_pitch=10),
               K(3, point_up_r, hip_l, torso_roll=-5, head_yaw=-20, head_pitch=-15), K(4)]
    add("disco_point_right", 2, bpm(30), 4, ("arms", "torso", "head"), disco_r, "ease",
        "Saturday-night point: right arm up to the corner and down across the body, left hand on hip")
    add("disco_point_left", 2, bpm(30), 4, ("arms", "torso", "head"),
        [K(k.beat, mirror(k.values)) for k in disco_r], "ease", "mirror of disco_point_right")

    # --- raise the roof, elbow pumps, chicken ----------------------------------
    roof_ready, roof_push = B(-5, 90, -70), B(-5, 128, -30)
    add("raise_the_roof", 3, bpm(32), 4, ("arms", "knees"),
        [K(0), K(0.5, roof_ready), K(1, roof_push, pelvis_dz=-0.025), K(1.5, roof_ready),
         K(2, roof_push, pelvis_dz=-0.025), K(2.5, roof_ready), K(3, roof_push, pelvis_dz=-0.025), K(4)],
        "ease", "palms up, pushing the roof on the beat with a knee dip")
    pump_a, pump_b = B(35, 40, 90), B(-25, 50, 90)
    add("elbow_pumps", 3, bpm(28), 4, ("arms", "knees"),
        _bounce_keys(4, pump_b, pump_a, depth_m=0.025), "ease",
        "fists at the chest, elbows pump back on every beat with a knee bounce")
    add("chicken_wings", 2, bpm(32), 4, ("arms", "head"),
        [K(0), K(0.5, B(25, 35, 90)), K(1, B(15, 75, 90), head_pitch=-10), K(1.5, B(25, 35, 90)),
         K(2, B(15, 75, 90), head_pitch=-10), K(2.5, B(25, 35, 90)), K(3, B(15, 75, 90), head_pitch=-10),
         K(3.5, B(25, 35, 90)), K(4)], "ease", "hands tucked in, elbows flap out on the beat")

    # --- shimmies, twists, leans ---------------------------------------------
    shimmy_arms = B(30, 55, 60)
    shimmy = [K(0), K(0.5, shimmy_arms)]
    t, sgn = 1.0, 1.0
    while t <= 3.5:
        shimmy.append(K(t, shimmy_arms, torso_yaw=9 * sgn, torso_pitch=6))
        t += 0.5
        sgn = -sgn
    shimmy.append(K(4))
    add("shoulder_shimmy", 2, bpm(27), 4, ("torso", "arms"), shimmy, "spline",
        "quick alternating shoulder shimmy (torso twist on the eighth notes), leaning in")
    add("torso_twist", 2, bpm(36), 4, ("torso", "arms"),
        [K(0), K(1, B(40, 70, 40), torso_yaw=20, head_yaw=-10),
         K(2, B(40, 70, 40), torso_yaw=-20, head_yaw=10),
         K(3, B(40, 70, 40), torso_yaw=20, head_yaw=-10), K(4)], "spline",
        "upper body twists left and right, arms held out")
    add("side_lean_stretch", 1, bpm(42), 4, ("torso", "arms"),
        [K(0), K(1, R(-5, 135, -20), L(10, 30, 40), torso_roll=8),
         K(2), K(3, L(-5, 135, -20), R(10, 30, 40), torso_roll=-8), K(4)], "spline",
        "lean to one side reaching the other arm overhead, then the other side")
    add("lean_back_groove", 1, bpm(45), 4, ("torso", "head", "arms"),
        [K(0), K(1, B(-30, 40, 30), torso_pitch=-8, head_pitch=-12),
         K(2, B(40, 40, 40), torso_pitch=10, head_pitch=10),
         K(3, B(-30, 40, 30), torso_pitch=-8, head_pitch=-12), K(4)], "spline",
        "slow lean back and forward, arms following")

    # --- poses with hands on hips --------------------------------------------
    add("hands_on_hips_sway", 1, bpm(40), 4, ("weight_shift", "arms", "torso"),
        [K(0), K(1, B(*HAND_ON_HIP), pelvis_dy=0.035, torso_roll=-4, head_roll=5),
         K(2, B(*HAND_ON_HIP), pelvis_dy=-0.035, torso_roll=4, head_roll=-5),
         K(3, B(*HAND_ON_HIP), pelvis_dy=0.035, torso_roll=-4, head_roll=5), K(4)], "ease",
        "hands on hips, hips sway side to side")
    add("hip_point_pose", 1, bpm(45), 4, ("arms", "head"),
        [K(0), K(1, hip_l, R(80, 12, 0), head_yaw=-15), K(2.5, hip_l, R(80, 12, 0), head_yaw=-15),
         K(3, hip_l, R(60, 70, 0), head_yaw=-30), K(4)], "ease",
        "left hand on hip, right arm points forward, holds, sweeps out")

    # --- head ---------------------------------------------------------------
    add("head_nod", 1, bpm(36), 4, ("head", "knees"),
        _bounce_keys(4, {"head_pitch": 20}, {"head_pitch": -5}, depth_m=0.01), "ease",
        "head nods down on every beat with a tiny knee dip")
    add("head_tilt", 1, bpm(42), 4, ("head",),
        [K(0), K(1, head_roll=20, l_sho_roll=55), K(2, head_roll=-20, r_sho_roll=55),
         K(3, head_roll=20, l_sho_roll=55), K(4)], "spline", "head tilts side to side")
    add("head_turn_look", 1, bpm(45), 4, ("head", "arms"),
        [K(0), K(1, L(70, 25, 70), head_yaw=40), K(1.8, L(70, 25, 70), head_yaw=40),
         K(3, R(70, 25, 70), head_yaw=-40), K(3.5, R(70, 25, 70), head_yaw=-40), K(4)], "ease",
        "look left with a hand shading the eyes, then right")

    # --- knees and weight shifts ---------------------------------------------
    add("knee_bounce", 1, bpm(30), 4, ("knees",),
        _bounce_keys(4, B(30, 40, 50), B(20, 45, 35), depth_m=0.035), "ease",
        "knees bounce down on every beat")
    add("bounce_arms_out", 2, bpm(30), 4, ("knees", "arms"),
        _bounce_keys(4, B(10, 95, -10), B(20, 60, 30), depth_m=0.035), "ease",
        "knee bounce throwing the arms out sideways on the beat")
    add("weight_shift", 1, bpm(38), 4, ("weight_shift", "arms", "torso"),
        [K(0), K(1, pelvis_dy=0.035, torso_roll=-3, **L(30, 40, 40), **R(5, 55, 20)),
         K(2, pelvis_dy=-0.035, torso_roll=3, **L(5, 55, 20), **R(30, 40, 40)),
         K(3, pelvis_dy=0.035, torso_roll=-3, **L(30, 40, 40), **R(5, 55, 20)), K(4)], "spline",
        "slow weight shift from foot to foot, arms swaying along")
    add("windshield_wipers", 2, bpm(34), 8, ("weight_shift", "arms"),
        [K(0)] + [K(b, L(10, 130 if b % 2 else 20, -20 if b % 2 else 20),
                    R(10, 20 if b % 2 else 130, 20 if b % 2 else -20),
                    pelvis_dy=(0.03 if b % 2 else -0.03), torso_roll=(-5 if b % 2 else 5))
                  for b in range(1, 8)] + [K(8)], "spline",
        "hip sway with the arms sweeping side to side like wipers")
    add("airplane_bank", 1, bpm(45), 4, ("arms", "torso", "weight_shift"),
        [K(0), K(1, B(0, 90, 0), torso_roll=8, pelvis_dy=-0.02), K(2, B(0, 90, 0), torso_roll=-8, pelvis_dy=0.02),
         K(3, B(0, 90, 0), torso_roll=8, pelvis_dy=-0.02), K(4)], "spline",
        "arms out like wings, banking left and right")
    add("celebrate_v", 3, bpm(27), 4, ("arms", "knees", "head"),
        [K(0), K(1, B(-15, 140, 0), pelvis_dz=-0.03, head_pitch=-15), K(1.5, B(-15, 125, -10)),
         K(2, B(-15, 140, 0), pelvis_dz=-0.03, head_pitch=-15), K(2.5, B(-15, 125, -10)),
         K(3, B(-15, 140, 0), pelvis_dz=-0.03, head_pitch=-15), K(4)], "ease",
        "arms up in a V, bouncing on the beat")

    # --- feet: toe taps and tiny steps (weight on the other foot first) --------
    add("toe_tap_right", 1, bpm(36), 4, ("step", "weight_shift", "arms"),
        [K(0), K(0.75, pelvis_dy=0.03, **L(25, 45, 35)),
         K(1, pelvis_dy=0.03, r_toe_lift=0.03, **R(45, 40, 50)), K(1.5, pelvis_dy=0.03),
         K(2, pelvis_dy=0.03, r_toe_lift=0.03, **R(45, 40, 50)), K(2.5, pelvis_dy=0.03),
         K(3, pelvis_dy=0.03, r_toe_lift=0.03, **R(45, 40, 50)), K(3.5, pelvis_dy=0.02), K(4)], "ease",
        "weight on the left foot, right toe taps on the beat")
    tap_arms_r = {**R(50, 35, 60), **L(10, 60, 20)}
    add("toe_tap_alternate", 2, bpm(32), 4, ("step", "weight_shift", "arms"),
        [K(0), K(0.6, pelvis_dy=0.03), K(1, tap_arms_r, pelvis_dy=0.03, r_toe_lift=0.03),
         K(1.5, pelvis_dy=0.0, r_toe_lift=0.0), K(1.85, pelvis_dy=-0.03, l_toe_lift=0.0),
         K(2, mirror(tap_arms_r), pelvis_dy=-0.03, l_toe_lift=0.03),
         K(2.5, pelvis_dy=0.0, l_toe_lift=0.0), K(2.85, pelvis_dy=0.03, r_toe_lift=0.0),
         K(3, tap_arms_r, pelvis_dy=0.03, r_toe_lift=0.03), K(3.5, pelvis_dy=0.01, r_toe_lift=0.0), K(4)],
        "ease", "toe taps right, left, right with a weight shift before each", sparse=True)
    add("step_touch", 2, bpm(36), 8, ("step", "weight_shift", "arms"),
        [K(0), K(0.5, pelvis_dy=0.035), K(1, pelvis_dy=0.035, r_foot_lift=0.02, **B(40, 30, 60)),
         K(1.5, pelvis_dy=0.035), K(2, pelvis_dy=0.0, **B(20, 50, 30)), K(2.5, pelvis_dy=-0.035),
         K(3, pelvis_dy=-0.035, l_foot_lift=0.02, **B(40, 30, 60)), K(3.5, pelvis_dy=-0.035),
         K(4, pelvis_dy=0.0, **B(20, 50, 30)), K(4.5, pelvis_dy=0.035),
         K(5, pelvis_dy=0.035, r_foot_lift=0.02, **B(40, 30, 60)), K(5.5, pelvis_dy=0.035),
         K(6, pelvis_dy=0.0, **B(20, 50, 30)), K(6.5, pelvis_dy=-0.035),
         K(7, pelvis_dy=-0.035, l_foot_lift=0.02, **B(40, 30, 60)), K(7.5, pelvis_dy=-0.02), K(8)],
        "ease", "tiny in-place steps: shift, lift the free foot 2 cm, put it down")
    march = [K(0)]
    for b in range(1, 8):
        right = b % 2 == 1  # odd beats lift the right foot, weight on the left
        march.append(K(b - 0.25, l_foot_lift=0.0, r_foot_lift=0.0))
        march.append(K(b, L(80, 15, 30) if right else L(-45, 15, 20), R(-45, 15, 20) if right else R(80, 15, 30),
                       pelvis_dy=0.03 if right else -0.03,
                       r_foot_lift=0.015 if right else 0.0, l_foot_lift=0.0 if right else 0.015))
        march.append(K(b + 0.25, l_foot_lift=0.0, r_foot_lift=0.0))
    march.append(K(8))
    add("march_arms", 3, bpm(30), 8, ("step", "weight_shift", "arms"), march, "spline",
        "tiny marching steps in place (1.5 cm, a quarter beat either side of the beat) with big arm swings",
        sparse=True)

    # --- a few 2-beat accents --------------------------------------------------
    add("hit_pose_up", 3, bpm(26), 2, ("arms", "head", "knees"),
        [K(0), K(1, L(-15, 140, 0), R(40, 20, 80), pelvis_dz=-0.03, head_yaw=20, head_pitch=-10), K(2)],
        "ease", "accent: left arm shoots up, right fist in, knees dip")
    add("shrug_bounce", 1, bpm(40), 2, ("arms", "head", "knees"),
        [K(0), K(1, B(10, 70, -60), head_roll=10, pelvis_dz=-0.015), K(2)], "ease",
        "open-palms shrug with a tiny dip")
    add("cross_sweep", 2, bpm(38), 4, ("arms", "torso"),
        [K(0), K(1, L(80, 10, 75), R(40, 95, 0), torso_yaw=-12), K(2, L(40, 95, 0), R(80, 10, 75), torso_yaw=12),
         K(3, L(80, 10, 75), R(40, 95, 0), torso_yaw=-12), K(4)], "spline",
        "arms sweep across the body from side to side")
    return tuple(S)


def build_library(*, fps: float = FPS) -> tuple[Move, ...]:
    """Every built-in move sampled at ``fps`` (deterministic)."""
    specs = move_specs()
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise MotionError(f"duplicate move names: {sorted(n for n in names if names.count(n) > 1)}")
    return tuple(build_move(s, fps=fps) for s in specs)


# ---------------------------------------------------------------------------
# The data file


def library_arrays(moves: Sequence[Move]) -> dict[str, np.ndarray]:
    """Flat arrays of the library file (see :func:`write_library`)."""
    offsets = np.cumsum([0] + [m.positions_m.shape[0] for m in moves]).astype(np.int64)
    return {
        "format_version": np.int64(LIBRARY_FORMAT_VERSION),
        "names": np.array([m.name for m in moves], dtype=str),
        "energy": np.array([m.energy for m in moves], dtype=np.int64),
        "tempo_bpm": np.array([m.tempo_bpm for m in moves], dtype=np.float64),
        "n_beats": np.array([m.n_beats for m in moves], dtype=np.int64),
        "fps": np.array([m.fps for m in moves], dtype=np.float64),
        "tags": np.array([",".join(m.tags) for m in moves], dtype=str),
        "frame_offsets": offsets,
        "positions_m": np.concatenate([m.positions_m for m in moves]).astype(np.float32),
        "joint_names": np.array(JOINT_NAMES, dtype=str),
        "parents": np.array(PARENTS, dtype=np.int64),
    }


def library_bytes(moves: Sequence[Move]) -> bytes:
    """The .npz file bytes: a zip of .npy members with fixed timestamps (byte-deterministic).

    Members: format_version (), names (N,) str, energy (N,) int64, tempo_bpm (N,) float64,
    n_beats (N,) int64, fps (N,) float64, tags (N,) str (comma-joined), frame_offsets (N+1,)
    int64, positions_m (sum T, 19, 3) float32 (move i is rows offsets[i]:offsets[i+1]),
    joint_names (19,) str, parents (19,) int64. Readable with ``np.load``.
    """
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for key, arr in library_arrays(moves).items():
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue(), compresslevel=9)
    return buf.getvalue()


def write_library(path: str | os.PathLike, moves: Sequence[Move]) -> Path:
    """Write the library file atomically (temp file + os.replace)."""
    from robodance.fileio import atomic_write_bytes

    path = Path(path)
    atomic_write_bytes(path, library_bytes(moves))
    return path


def default_library_path() -> Path:
    from robodance.paths import package_data

    return package_data("moves.npz")


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m robodance.motion.authoring [OUT.npz]``: regenerate the move library."""
    argv = list(sys.argv[1:] if argv is None else argv)
    out = Path(argv[0]) if argv else default_library_path()
    moves = build_library()
    write_library(out, moves)
    energies = sorted({m.energy for m in moves})
    sys.stdout.write(f"wrote {len(moves)} moves (energies {energies}) to {out}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
