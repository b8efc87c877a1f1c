"""Forward kinematics of the canonical authoring body: joint angles -> keypoints.

The authored move library is written as human-readable joint angles (degrees) and
small pelvis/foot offsets (metres) per keyframe; this module turns them into
positions on the canonical 19-joint skeleton (:mod:`robodance.motion.skeleton`,
world frame Z up, facing +X, left +Y, metres, feet on z = 0).

Body (a ~1.7 m adult; ``BODY`` below, all lengths in metres)::

    pelvis -> l/r_hip      0.090  lateral (hip width 0.18)
    l/r_hip -> knee        0.430  thigh
    knee -> ankle          0.420  shin
    ankle height           0.070  above the floor (z = 0 is the floor)
    ankle -> toe           (0.140 forward, 0.070 down): 0.1565, the toe touches the floor
    pelvis -> chest        0.500  spine (chest = between the shoulders)
    chest -> l/r_shoulder  0.180  lateral (shoulder width 0.36)
    shoulder -> elbow      0.290  upper arm
    elbow -> wrist         0.260  forearm
    chest -> neck          0.100
    neck -> head           0.100  (head = centre of the head; top of head ~ +0.10)
    head -> nose           0.100  forward

Neutral stance: knees bent 20 deg (hip-ankle distance 0.8371 m, ankle under the hip),
pelvis at z = 0.9071 m, arms 45 deg out to the sides in a plane pitched 20 deg forward
with the elbows bent 30 deg (like the OP3 "bent stand"), head level.

Arm model (same structure as an OP3-class arm, which has no shoulder yaw): the
shoulder pitch ``sho_pitch`` turns the arm's plane about the body's lateral axis
(+ = forward/up, 0 = the plane is the frontal plane); inside that plane the shoulder
roll ``sho_roll`` lifts the upper arm from hanging down (0) to sideways (90) and
above (>90); the elbow ``elbow`` bends the forearm inside the same plane
(+ = towards the plane's "down" direction, i.e. the hand comes in/down; - = the hand
goes up/out). With ``d = (sin p, 0, -cos p)`` and ``o`` the outward lateral unit
vector (+Y left, -Y right), in the torso frame::

    upper_arm_dir = cos(r) d + sin(r) o
    forearm_dir   = cos(r - e) d + sin(r - e) o

Torso: ``torso_pitch`` (+ = lean forward), ``torso_roll`` (+ = lean to the left),
``torso_yaw`` (+ = twist to the left), applied at the pelvis to everything above it
(R = Rz(yaw) Ry(pitch) Rx(-roll)). Head: ``head_pitch`` (+ = look down),
``head_roll`` (+ = tilt left), ``head_yaw`` (+ = turn left), about the neck.

Legs: the ankles stay where they are planted (plus an optional ``*_foot_lift``, m,
for a tiny step; ``*_toe_lift``, m, raises the toe with the heel down, a toe tap),
the hips follow the pelvis (``pelvis_dx/dy/dz``, m, offsets from neutral), and the
knee is found by two-link inverse kinematics bending forward (law of cosines).
Every bone length is constant by construction.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robodance.motion.skeleton import JOINT_INDEX, N_JOINTS


@dataclass(frozen=True)
class BodyDims:
    """Segment lengths of the authoring body, metres."""

    hip_half_width_m: float = 0.09
    thigh_m: float = 0.43
    shin_m: float = 0.42
    ankle_height_m: float = 0.07
    toe_forward_m: float = 0.14
    spine_m: float = 0.50
    shoulder_half_width_m: float = 0.18
    upper_arm_m: float = 0.29
    forearm_m: float = 0.26
    neck_m: float = 0.10
    head_m: float = 0.10
    nose_m: float = 0.10
    neutral_knee_bend_deg: float = 20.0

    @property
    def neutral_hip_ankle_m(self) -> float:
        """Hip-to-ankle distance at the neutral knee bend (law of cosines)."""
        k = np.radians(self.neutral_knee_bend_deg)
        a, b = self.thigh_m, self.shin_m
        return float(np.sqrt(a * a + b * b + 2.0 * a * b * np.cos(k)))

    @property
    def neutral_pelvis_z_m(self) -> float:
        return self.ankle_height_m + self.neutral_hip_ankle_m


BODY = BodyDims()

#: Channels of the authoring pose and their neutral values (degrees or metres).
CHANNELS: dict[str, float] = {
    "pelvis_dx": 0.0,      # m, forward offset of the pelvis from neutral
    "pelvis_dy": 0.0,      # m, leftward offset (hip sway)
    "pelvis_dz": 0.0,      # m, upward offset (negative = knee bend)
    "torso_pitch": 0.0,    # deg, + lean forward
    "torso_roll": 0.0,     # deg, + lean left
    "torso_yaw": 0.0,      # deg, + twist left
    "head_pitch": 0.0,     # deg, + look down
    "head_roll": 0.0,      # deg, + tilt left
    "head_yaw": 0.0,       # deg, + turn left
    "l_sho_pitch": 20.0,   # deg, + forward
    "l_sho_roll": 45.0,    # deg, 0 down, 90 sideways
    "l_elbow": 30.0,       # deg, + hand in/down
    "r_sho_pitch": 20.0,
    "r_sho_roll": 45.0,
    "r_elbow": 30.0,
    "l_foot_lift": 0.0,    # m, lift the whole left foot
    "r_foot_lift": 0.0,
    "l_toe_lift": 0.0,     # m, lift the left toe, heel down
    "r_toe_lift": 0.0,
}

NEUTRAL: dict[str, float] = dict(CHANNELS)


def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def _apply(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(T,3,3) @ (T,3) or (3,) -> (T,3)."""
    return np.einsum("tij,tj->ti", r, np.broadcast_to(v, (r.shape[0], 3)))


def _knee(hip: np.ndarray, ankle: np.ndarray, forward: np.ndarray, body: BodyDims) -> np.ndarray:
    """Two-link IK: knee position (T,3) for hip, ankle (T,3), bending towards ``forward``."""
    a, b = body.thigh_m, body.shin_m
    v = ankle - hip
    d = np.linalg.norm(v, axis=-1)
    d = np.clip(d, abs(a - b) + 1e-6, a + b - 1e-9)
    e = v / np.linalg.norm(v, axis=-1, keepdims=True)
    n = forward - np.sum(forward * e, axis=-1, keepdims=True) * e
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    cos_alpha = np.clip((a * a + d * d - b * b) / (2.0 * a * d), -1.0, 1.0)
    alpha = np.arccos(cos_alpha)[:, None]
    return hip + a * (np.cos(alpha) * e + np.sin(alpha) * n)


def forward_kinematics(channels: dict[str, np.ndarray], *, body: BodyDims = BODY) -> np.ndarray:
    """Keypoints of the authoring body.

    channels: name -> (T,) float array (degrees for angles, metres for offsets), any
    subset of :data:`CHANNELS` (missing ones take their neutral value). Returns
    (T, 19, 3) float64 metres on the canonical skeleton, world frame Z up, facing +X.
    """
    unknown = set(channels) - set(CHANNELS)
    if unknown:
        raise KeyError(f"unknown authoring channel(s) {sorted(unknown)}; valid: {', '.join(CHANNELS)}")
    lengths = {np.asarray(v).reshape(-1).shape[0] for v in channels.values()}
    t_len = max(lengths) if lengths else 1
    ch = {}
    for name, neutral in CHANNELS.items():
        v = np.asarray(channels.get(name, neutral), dtype=np.float64).reshape(-1)
        ch[name] = np.broadcast_to(v, (t_len,)).copy() if v.shape[0] in (1, t_len) else v
        if ch[name].shape[0] != t_len:
            raise ValueError(f"channel {name!r} has {v.shape[0]} samples, expected {t_len}")
    rad = np.radians
    out = np.zeros((t_len, N_JOINTS, 3))
    j = JOINT_INDEX

    pelvis = np.stack(
        [ch["pelvis_dx"], ch["pelvis_dy"], body.neutral_pelvis_z_m + ch["pelvis_dz"]], -1
    )
    out[:, j["pelvis"]] = pelvis
    r_torso = _rz(rad(ch["torso_yaw"])) @ _ry(rad(ch["torso_pitch"])) @ _rx(-rad(ch["torso_roll"]))
    chest = pelvis + _apply(r_torso, np.array([0.0, 0.0, body.spine_m]))
    out[:, j["chest"]] = chest
    neck = chest + _apply(r_torso, np.array([0.0, 0.0, body.neck_m]))
    out[:, j["neck"]] = neck
    r_head = r_torso @ _rz(rad(ch["head_yaw"])) @ _ry(rad(ch["head_pitch"])) @ _rx(-rad(ch["head_roll"]))
    head = neck + _apply(r_head, np.array([0.0, 0.0, body.head_m]))
    out[:, j["head"]] = head
    out[:, j["nose"]] = head + _apply(r_head, np.array([body.nose_m, 0.0, 0.0]))

    for side, sign in (("l", 1.0), ("r", -1.0)):
        outward = np.array([0.0, sign, 0.0])
        shoulder = chest + _apply(r_torso, body.shoulder_half_width_m * outward)
        p = rad(ch[f"{side}_sho_pitch"])
        r = rad(ch[f"{side}_sho_roll"])
        e = rad(ch[f"{side}_elbow"])
        d = np.stack([np.sin(p), np.zeros_like(p), -np.cos(p)], -1)
        o = np.broadcast_to(outward, d.shape)
        upper = np.cos(r)[:, None] * d + np.sin(r)[:, None] * o
        fore = np.cos(r - e)[:, None] * d + np.sin(r - e)[:, None] * o
        elbow = shoulder + body.upper_arm_m * np.einsum("tij,tj->ti", r_torso, upper)
        wrist = elbow + body.forearm_m * np.einsum("tij,tj->ti", r_torso, fore)
        out[:, j[f"{side}_shoulder"]] = shoulder
        out[:, j[f"{side}_elbow"]] = elbow
        out[:, j[f"{side}_wrist"]] = wrist

        hip = pelvis + sign * np.array([0.0, body.hip_half_width_m, 0.0])
        lift = ch[f"{side}_foot_lift"]
        ankle = np.stack(
            [np.zeros(t_len), np.full(t_len, sign * body.hip_half_width_m), body.ankle_height_m + lift], -1
        )
        # Toe: the foot vector (toe_forward, 0, -ankle_height) turned about the
        # lateral axis through the ankle so the toe rises by toe_lift (heel down).
        foot_len = float(np.hypot(body.toe_forward_m, body.ankle_height_m))
        base = np.arctan2(-body.ankle_height_m, body.toe_forward_m)
        toe_angle = np.arcsin(np.clip(np.sin(base) + ch[f"{side}_toe_lift"] / foot_len, -1.0, 1.0))
        toe = ankle + foot_len * np.stack([np.cos(toe_angle), np.zeros(t_len), np.sin(toe_angle)], -1)
        forward = np.broadcast_to(np.array([1.0, 0.0, 0.0]), hip.shape)
        knee = _knee(hip, ankle, forward, body)
        out[:, j[f"{side}_hip"]] = hip
        out[:, j[f"{side}_knee"]] = knee
        out[:, j[f"{side}_ankle"]] = ankle
        out[:, j[f"{side}_toe"]] = toe
    return out


def neutral_channels() -> dict[str, float]:
    """A copy of the neutral channel values (degrees / metres)."""
    return dict(NEUTRAL)
