"""Plain data passed between the pipeline stages.

Every stage is a function of these: arrays in, arrays and small frozen dataclasses
out. Arrays are numpy; shapes, dtypes and units are in the field docs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from robodance.motion.skeleton import JOINT_NAMES, PARENTS


@dataclass(frozen=True, eq=False)
class MusicAnalysis:
    """Everything the choreography needs to know about a song.

    Features are on one shared frame grid: frame ``i`` is at ``i / frame_rate_hz`` s.
    """

    duration_s: float
    sample_rate_hz: int
    tempo_bpm: float
    beats_s: np.ndarray          # (B,) float64 seconds, increasing
    downbeats_s: np.ndarray      # (D,) float64 seconds, a subset of beats_s
    beats_per_bar: int
    frame_rate_hz: float         # feature frames per second
    onset_strength: np.ndarray   # (F,) float32, intensity (seed 002 eq. 4-5 family), >= 0
    spectral_flux: np.ndarray    # (F,) float32
    rms: np.ndarray              # (F,) float32 loudness envelope
    mfcc: np.ndarray             # (13, F) float32
    mel: np.ndarray              # (n_mels, F) float32, log power (dB)
    chroma: np.ndarray           # (12, F) float32

    @property
    def times_s(self) -> np.ndarray:
        """(F,) float64 time of each feature frame."""
        return np.arange(self.onset_strength.shape[0]) / self.frame_rate_hz


@dataclass(frozen=True, eq=False)
class PoseSequence:
    """A motion on the canonical skeleton (robodance.motion.skeleton).

    positions_m: (T, J, 3) float32 metres, world frame Z up, facing +X, left +Y.
    """

    positions_m: np.ndarray
    fps: float
    joint_names: tuple[str, ...] = JOINT_NAMES
    parents: tuple[int, ...] = PARENTS

    @property
    def n_frames(self) -> int:
        return int(self.positions_m.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps

    @property
    def times_s(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.fps


@dataclass(frozen=True, eq=False)
class JointTrajectory:
    """Robot joint angles sampled at a fixed rate.

    positions_rad: (T, n_joints) float64 radians in the robot's joint convention
    (the MJCF's), row t at time ``t0_s + t / rate_hz``.
    """

    joint_names: tuple[str, ...]
    rate_hz: float
    positions_rad: np.ndarray
    t0_s: float = 0.0

    @property
    def n_frames(self) -> int:
        return int(self.positions_rad.shape[0])

    @property
    def times_s(self) -> np.ndarray:
        return self.t0_s + np.arange(self.n_frames) / self.rate_hz

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.rate_hz


@dataclass(frozen=True)
class Check:
    """One line of a safety/simulation report."""

    name: str
    status: str          # "PASS" | "WARN" | "FAIL"
    value: float | str | None
    limit: float | str | None
    detail: str = ""
    bound: str = "max"   # "max": the value must stay at or below the limit; "min": at or above it

    @classmethod
    def measured(cls, name: str, status: str, value, limit: float, detail: str = "", *, bound: str = "max",
                 digits: int = 4, passing: bool | None = None) -> "Check":
        """A check of a measured number, its value rounded by :func:`shown` against this check's own
        limit and bound (``passing`` defaults to status == "PASS"; a non-number value, e.g. "no foot
        contact", is kept as it is)."""
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = shown(value, limit, passing=status == "PASS" if passing is None else passing,
                          bound=bound, digits=digits)
        return cls(name, status, value, limit, detail, bound)


def shown(value: float, limit: float, *, passing: bool, bound: str = "max", digits: int = 4) -> float:
    """``value`` rounded for a Check, never on the wrong side of ``limit`` (as the Check shows it):
    a check that does not pass rounds away from the limit, with more digits where needed (a
    velocity 1.0004x its limit printed FAIL 1.0 <= 1.0). Rounding is monotone, so a passing
    value stays on the passing side of a limit given to ``digits`` or fewer."""
    v = float(value)
    if passing or not math.isfinite(v):
        return round(v, digits)
    for d in range(digits, 10):
        f = 10.0 ** d
        r = math.ceil(v * f) / f if bound == "max" else math.floor(v * f) / f
        if (r > limit) if bound == "max" else (r < limit):
            return r
    return v


_STATUS_ORDER = {"PASS": 0, "WARN": 1, "FAIL": 2}


def worst_status(checks) -> str:
    """The verdict of a list of checks: the worst status among them (PASS when empty)."""
    return max((c.status for c in checks), key=_STATUS_ORDER.__getitem__, default="PASS")


@dataclass(frozen=True)
class LimitChange:
    """One modification the limit enforcement made (for the report)."""

    joint: str
    kind: str            # "retime" | "shrink" | "clamp_position" | "clamp_velocity" | "clamp_acceleration" | "nan"
    start_s: float
    end_s: float
    amount: float        # e.g. shrink factor alpha, or max clamp in rad
    detail: str = ""


@dataclass(frozen=True, eq=False)
class LimitReport:
    """What the limit enforcement changed to make a trajectory feasible."""

    changes: tuple[LimitChange, ...] = field(default_factory=tuple)
    max_lag_s: float = 0.0
    peak_velocity_rad_s: dict[str, float] = field(default_factory=dict)
    peak_acceleration_rad_s2: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Move:
    """One authored dance move of the built-in library: a pose segment.

    positions_m: (T, J, 3) float32 on the canonical skeleton, sampled at ``fps``,
    spanning exactly ``n_beats`` beats at ``tempo_bpm`` (frame 0 on a beat,
    T = round(n_beats * 60 / tempo_bpm * fps) + 1 so the last frame lands on the next beat).
    energy: 1 (calm) .. 3 (vigorous). tags: which body parts carry it
    ("arms", "torso", "head", "knees", "weight_shift", "step").
    """

    name: str
    energy: int
    tempo_bpm: float
    n_beats: int
    fps: float
    positions_m: np.ndarray
    tags: tuple[str, ...] = ()

    @property
    def start_pose(self) -> np.ndarray:
        """(J, 3) first frame."""
        return self.positions_m[0]

    @property
    def end_pose(self) -> np.ndarray:
        """(J, 3) last frame."""
        return self.positions_m[-1]

    @property
    def beat_period_s(self) -> float:
        return 60.0 / self.tempo_bpm
