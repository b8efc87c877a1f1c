"""Position, velocity and acceleration limits that keep the beat.

:func:`enforce_limits` turns a retargeted joint trajectory (any rate) into the one the
robot may stream at its control rate: every joint inside its range with a margin,
|velocity| <= ``max_velocity_rad_s`` and |acceleration| <= ``max_acceleration_rad_s2``
as finite differences at ``rate_hz``, no NaN, and the moves still landing on the beats.
It follows the beat-preserving strategy of retargeting-and-safety.md §3:

1. **Keyframes on the beat grid.** Keyframes at every beat instant, at ``subdivisions``
   sub-beats between beats (more where a beat is longer than
   ``max_keyframe_interval_s``), and at the start and end of the trajectory; keyframe
   values are the input sampled there, clipped into the range with the margin.
2. **Smooth interpolant.** A C¹ piecewise cubic Hermite through the keyframes, slopes from
   the three-point (parabola) derivative of the keyframes, zero at both ends. On a cubic
   segment the acceleration is linear and the velocity quadratic in time, so the peak
   |q̇|, |q̈| and the position extremes of a segment are exact closed forms. The finite
   differences at any sampling rate are averages of q̇ (first) and of q̈ under a
   triangular kernel (second), so bounding the continuous curve bounds them too.
3. **(a) Amplitude scaling**, segment by segment in time order: a segment [t_k, t_k+1]
   whose cubic breaks a limit is shrunk toward where its start state leads,
   q'_k+1 = q_b + α (q_k+1 − q_b), m'_k+1 = m_b + α (m_dir − m_b), with α ∈ [0, 1] found
   by bisection; (q_b, m_b) is the braking continuation of the start state (= the
   previous keyframe when it is at rest, which is exactly §3's
   q'_k+1 = q_k + α (q_k+1 − q_k)). Every accepted keyframe state is *brakeable*: it can
   decelerate to rest at a_max inside the range. That makes α = 0 always feasible and
   every constraint is convex in α, so the feasible α form an interval [0, α*] and
   bisection finds α*. A few end-slope rays m_dir = m_k+1 + β Δq/h let a shrunk move
   arrive still moving so it catches up sooner, at sub-beat keyframes only: a segment that
   ends on a beat keeps β = 0, so a shrunk move still stops on the beat where the dance
   stops (arriving there moving put the robot's stops 40-60 ms late, off the beat: session 11). By default one α is shared by all leg
   joints, which keeps linear couplings such as the flat-foot relation
   ank_pitch = hip_pitch + knee exact (slopes and braking are linear in the keyframes
   too); arm and head joints get their own α. The timing never moves: a shrunk keyframe
   still sits on its beat, and the next segments catch up (α = 1 restores the original
   keyframe). If the dance ends moving, braking keyframes are appended after the end
   (at most v_max / a_max + one keyframe interval) so the stream ends at rest.
4. **(c) Clamp as the last resort**: if the sampled output still breaks a limit
   (it should not; only numerical trouble can cause it), every tick goes through the
   safety contract's per-tick clamp :func:`robodance.robot.safety.safe_command` and the
   report gives the lag it caused. ``strategy="clamp"`` runs only this clamp on the
   linearly resampled input (the naive baseline of §3 point 3, for comparison).

Step (b) of §3 (borrowing slack inside the bar by moving sub-beat keyframes) is not
implemented: shrinking already makes every segment feasible without moving a beat.
The control samples lie on ``t0 + i / rate_hz``; beats between two samples are hit by
the continuous curve the samples are taken from.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from robodance.errors import InputError, SafetyError
from robodance.robot.profile import GROUPS, RobotProfile
from robodance.types import JointTrajectory, LimitChange, LimitReport

log = logging.getLogger(__name__)

__all__ = ["LimitConfig", "enforce_limits", "joint_groups_range", "segment_peaks", "keyframe_times"]

_SHRINK_SCOPES = ("legs", "joint", "group", "all")

# Dances are planned this far inside the velocity and acceleration limits: the live stream
# samples them at the motion clock (robodance.hardware.motion_clock), whose rate may differ
# from the plan's by up to 1 % while it follows the song. Stretched by (1 + e), a sampled
# plan's velocities grow by (1 + e) and its second differences by at most (1 + 3 e) (the
# linear interpolation between plan samples puts at most three of them under one
# second-difference window), so with e = 0.01 a plan at 0.97 of the limits streams through
# the safety clamp unchanged. Planned at 1.0, an uneven song clock made the clamp slew and
# fall behind, until a live run stopped on the clamp bound (session 3).
STREAM_HEADROOM = 0.97


@dataclass(frozen=True)
class LimitConfig:
    """Knobs of :func:`enforce_limits`.

    margin_rad: kept from each end of a joint's range (at most a quarter of the range).
    subdivisions: keyframes per beat interval (1 = beats only).
    max_keyframe_interval_s: no keyframe interval longer than this (s).
    min_beat_gap_s: beats closer than this to the trajectory ends or to each other are
        dropped from the keyframe grid (s).
    velocity_scale / acceleration_scale: fractions of the profile's limits to plan with
        (STREAM_HEADROOM by default: room for the live motion clock's rate correction).
    shrink_scope: "legs" (default: one α for all leg joints, one per joint elsewhere),
        "joint", "group" (one α per joint group) or "all" (one α for every joint).
    bisection_iterations: resolution of α is 2**-n (bracketing search, 5 bits per step).
    strategy: "beat" (keyframes, shrink, clamp as the last resort) or "clamp" (only the
        per-tick clamp of the linearly resampled input, the baseline).
    lag_tolerance_rad: a clamped joint deviating more than this from its goal is lagging.
    carry_betas: end-slope rays tried for a shrunk segment (the first must be 0, see _shrink).
    carry_at_beats: whether a shrunk segment that ends on a beat may arrive still moving (the rays
        beyond 0); False keeps them to sub-beat keyframes, so a move shrunk into a beat stops there.
    """

    margin_rad: float = math.radians(5.0)
    subdivisions: int = 4
    max_keyframe_interval_s: float = 0.1
    min_beat_gap_s: float = 0.02
    velocity_scale: float = STREAM_HEADROOM
    acceleration_scale: float = STREAM_HEADROOM
    shrink_scope: str = "legs"
    bisection_iterations: int = 15
    strategy: str = "beat"
    lag_tolerance_rad: float = 1e-3
    carry_betas: tuple[float, ...] = (0.0, 0.25, 0.5, 1.0, 2.0)
    carry_at_beats: bool = False

    def __post_init__(self) -> None:
        if self.shrink_scope not in _SHRINK_SCOPES:
            raise ValueError(f"shrink_scope must be one of {_SHRINK_SCOPES}, found {self.shrink_scope!r}")
        if self.strategy not in ("beat", "clamp"):
            raise ValueError(f"strategy must be 'beat' or 'clamp', found {self.strategy!r}")
        if not self.carry_betas or self.carry_betas[0] != 0.0:
            raise ValueError("carry_betas must start with 0.0 (the plain shrink)")
        if self.subdivisions < 1 or self.bisection_iterations < 1:
            raise ValueError("subdivisions and bisection_iterations must be >= 1")
        if not (self.max_keyframe_interval_s > 0 and self.min_beat_gap_s >= 0 and self.margin_rad >= 0):
            raise ValueError("max_keyframe_interval_s > 0, min_beat_gap_s >= 0 and margin_rad >= 0 are required")
        if not (0 < self.velocity_scale <= 1 and 0 < self.acceleration_scale <= 1):
            raise ValueError("velocity_scale and acceleration_scale must lie in (0, 1]")


# ---------------------------------------------------------------------------------------
# cubic Hermite segments
# ---------------------------------------------------------------------------------------

def _coeffs(q0, m0, q1, m1, h):
    """Monomial coefficients of p(s) = c0 + c1 s + c2 s² + c3 s³, s = (t - t_k) / h."""
    c1 = h * m0
    c2 = 3.0 * (q1 - q0) - h * (2.0 * m0 + m1)
    c3 = 2.0 * (q0 - q1) + h * (m0 + m1)
    return q0, c1, c2, c3


def segment_peaks(q0, m0, q1, m1, h):
    """Exact peaks of cubic Hermite segments (all arguments broadcast; q in rad, m in rad/s, h in s).

    Returns (peak |velocity| rad/s, peak |acceleration| rad/s², min position rad, max
    position rad) over each segment.
    """
    c0, c1, c2, c3 = _coeffs(q0, m0, q1, m1, h)
    acc = np.maximum(np.abs(2.0 * c2), np.abs(2.0 * c2 + 6.0 * c3)) / (h * h)
    vel = np.maximum(np.abs(m0), np.abs(m1))
    big = np.abs(c3) > 1e-12
    c3s = np.where(big, c3, 1.0)
    s_v = np.where(big, -c2 / (3.0 * c3s), -1.0)
    inside = (s_v > 0.0) & (s_v < 1.0)
    v_vertex = np.abs(c1 + 2.0 * c2 * s_v + 3.0 * c3 * s_v * s_v) / h
    vel = np.where(inside, np.maximum(vel, v_vertex), vel)
    # position extremes: roots of p'(s) = c1 + 2 c2 s + 3 c3 s² in (0, 1)
    lo = np.minimum(c0, c0 + c1 + c2 + c3)
    hi = np.maximum(c0, c0 + c1 + c2 + c3)
    disc = 4.0 * c2 * c2 - 12.0 * c3 * c1
    sq = np.sqrt(np.maximum(disc, 0.0))
    lin = np.abs(c2) > 1e-15
    roots = [
        np.where(big, (-2.0 * c2 + sq) / (6.0 * c3s), np.where(lin, -c1 / (2.0 * np.where(lin, c2, 1.0)), -1.0)),
        np.where(big, (-2.0 * c2 - sq) / (6.0 * c3s), -1.0),
    ]
    for s in roots:
        ok = (s > 0.0) & (s < 1.0) & ((disc >= 0.0) | ~big)
        p = c0 + s * (c1 + s * (c2 + s * c3))
        lo = np.where(ok, np.minimum(lo, p), lo)
        hi = np.where(ok, np.maximum(hi, p), hi)
    return vel, acc, lo, hi


def _segment_ok(q0, m0, q1, m1, h, lim) -> np.ndarray:
    """Cubic Hermite segment inside the range, velocity and acceleration limits (exact)."""
    lo, hi, vmax, amax = lim
    vel, acc, pmin, pmax = segment_peaks(q0, m0, q1, m1, h)
    return (vel <= vmax + 1e-12) & (acc <= amax + 1e-12) & (pmin >= lo - 1e-12) & (pmax <= hi + 1e-12)


def _brakeable(q, m, t_stop, lim, h_max) -> np.ndarray:
    """State (q, m) can brake to rest inside the range (the invariant of _shrink).

    Braking all joints of a coupled group proportionally, the fastest at the full
    acceleration limit, takes ``t_stop`` >= |m| / a_max and covers at most
    |m| (t_stop + h_max) / 2 on segments no longer than ``h_max``.
    """
    lo, hi, vmax, _ = lim
    d = np.abs(m) * (t_stop + h_max) / 2.0
    # a tighter tolerance than _segment_ok's, so the braking segment that follows passes it
    return (np.abs(m) <= vmax) & (q + d * (m > 0) <= hi + 5e-13) & (q - d * (m < 0) >= lo - 5e-13)


def _group_max(x: np.ndarray, member: np.ndarray, group: np.ndarray) -> np.ndarray:
    """Per joint, the max of x (..., n) over the joint's coupled group."""
    return np.where(member, x[..., None, :], -np.inf).max(axis=-1)[..., group]


def _slopes(tau: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Three-point (parabola) derivative at interior keyframes, 0 at both ends. (K, n) rad/s.

    Linear in q, so linear relations between joints survive the interpolation.
    """
    k = tau.shape[0]
    m = np.zeros_like(q)
    if k >= 3:
        h = np.diff(tau)[:, None]
        d = np.diff(q, axis=0) / h
        h0, h1 = h[:-1], h[1:]
        m[1:-1] = (h1 * d[:-1] + h0 * d[1:]) / (h0 + h1)
    return m


# ---------------------------------------------------------------------------------------
# keyframes
# ---------------------------------------------------------------------------------------

def keyframe_times(t_start_s: float, t_end_s: float, beats_s: np.ndarray, *,
                   config: LimitConfig) -> tuple[np.ndarray, np.ndarray]:
    """Keyframe grid on [t_start_s, t_end_s]: (times (K,) float64 s, is_beat (K,) bool).

    Beats (s, increasing) inside the span become keyframes; every interval is subdivided
    (``subdivisions`` parts between two beats, at most ``max_keyframe_interval_s`` long).
    """
    cfg = config
    if not t_end_s > t_start_s:
        return np.array([t_start_s]), np.array([False])
    gap = cfg.min_beat_gap_s
    b = np.asarray(beats_s, dtype=np.float64)
    b = b[(b > t_start_s + gap) & (b < t_end_s - gap)]
    if b.size > 1 and np.any(np.diff(b) < gap):
        kept = [b[0]]
        for x in b[1:]:
            if x - kept[-1] >= gap:
                kept.append(x)
        b = np.array(kept)
    anchors = np.concatenate([[t_start_s], b, [t_end_s]])
    is_b = np.concatenate([[False], np.ones(b.size, bool), [False]])
    dur = np.diff(anchors)
    n = np.maximum(1, np.ceil(dur / cfg.max_keyframe_interval_s - 1e-9).astype(int))
    both = is_b[:-1] & is_b[1:]
    n = np.where(both, np.maximum(n, cfg.subdivisions), n)
    start = np.repeat(anchors[:-1], n)
    step = np.repeat(dur / n, n)
    within = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    tau = np.concatenate([start + within * step, [t_end_s]])
    beat = np.concatenate([(within == 0) & np.repeat(is_b[:-1], n), [False]])
    return tau, beat


def _sample(q: np.ndarray, t0: float, rate: float, t: np.ndarray) -> np.ndarray:
    """Linear interpolation of rows of q (T, n) sampled at t0 + i / rate, at times t (K,)."""
    if q.shape[0] == 1:
        return np.repeat(q, t.shape[0], axis=0)
    f = np.clip((t - t0) * rate, 0.0, q.shape[0] - 1)
    i0 = np.minimum(np.floor(f).astype(int), q.shape[0] - 2)
    w = (f - i0)[:, None]
    return q[i0] * (1.0 - w) + q[i0 + 1] * w


# ---------------------------------------------------------------------------------------
# reporting helpers
# ---------------------------------------------------------------------------------------

def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end] index pairs (inclusive) of the True runs of a 1-D bool mask."""
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1))


def _finite_difference_peaks(q: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    n = q.shape[1]
    v = np.abs(np.diff(q, axis=0)).max(axis=0) * rate_hz if q.shape[0] > 1 else np.zeros(n)
    a = np.abs(np.diff(q, n=2, axis=0)).max(axis=0) * rate_hz**2 if q.shape[0] > 2 else np.zeros(n)
    return v, a


# ---------------------------------------------------------------------------------------
# the enforcement
# ---------------------------------------------------------------------------------------

def _validate(traj: JointTrajectory, profile: RobotProfile, beats_s, rate_hz) -> tuple[np.ndarray, np.ndarray]:
    q = np.asarray(traj.positions_rad, dtype=np.float64)
    names = tuple(traj.joint_names)
    if q.ndim != 2 or q.shape[1] != len(names):
        raise SafetyError(f"trajectory positions must be (T, {len(names)}) for its {len(names)} joints; found {q.shape}")
    if q.shape[0] < 1:
        raise SafetyError("trajectory has no samples (T = 0); expected at least one")
    if not np.all(np.isfinite(q)):
        bad = np.argwhere(~np.isfinite(q))[0]
        raise SafetyError(
            f"trajectory has {int(np.count_nonzero(~np.isfinite(q)))} non-finite joint angles, first at "
            f"sample {bad[0]} joint {names[bad[1]]!r}; refusing it (fix the retargeting input)"
        )
    if set(names) != set(profile.joint_names) or len(names) != profile.n_joints:
        raise SafetyError(
            f"trajectory joints {names} do not match robot {profile.name!r} joints {profile.joint_names}"
        )
    if names != profile.joint_names:
        q = q[:, [names.index(n) for n in profile.joint_names]]
    if not (math.isfinite(traj.rate_hz) and traj.rate_hz > 0 and math.isfinite(traj.t0_s)):
        raise SafetyError(f"trajectory rate must be finite and > 0 and t0 finite; found {traj.rate_hz!r}, {traj.t0_s!r}")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"control rate_hz must be finite and > 0; found {rate_hz!r}")
    b = np.asarray(beats_s, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(b)):
        raise InputError("beats_s contains non-finite times; expected increasing seconds")
    if b.size > 1 and np.any(np.diff(b) <= 0):
        log.warning("beats_s not strictly increasing; sorting and dropping duplicates")
        b = np.unique(b)
    return q, b


def _clamp_pass(target: np.ndarray, profile: RobotProfile, *, rate_hz: float, margin: np.ndarray,
                vmax: np.ndarray, amax: np.ndarray, t_s: np.ndarray, beats_s: np.ndarray,
                tol: float) -> tuple[np.ndarray, list[LimitChange], float, int]:
    """(c): per-tick clamp through the safety contract. Returns (output, changes, max lag s, beats missed)."""
    from robodance.robot.safety import JointLimits, safe_command

    lo = np.array([j.min_rad for j in profile.joints]) + margin
    hi = np.array([j.max_rad for j in profile.joints]) - margin
    limits = JointLimits(joint_names=profile.joint_names, min_rad=lo, max_rad=hi,
                         max_velocity_rad_s=vmax, max_acceleration_rad_s2=amax)
    dt = 1.0 / rate_hz
    n_t, n = target.shape
    out = np.empty_like(target)
    kinds = np.zeros((n_t, n), dtype=np.int8)        # 0 none, 1 position, 2 velocity, 3 acceleration
    code = {"position": 1, "velocity": 2, "acceleration": 3}
    prev = np.clip(target[0], lo, hi)
    prev_v = np.zeros(n)
    idx = {name: i for i, name in enumerate(profile.joint_names)}
    for t in range(n_t):
        # with the last goal, as the live stream and the simulation call it (a slewed joint
        # locks back onto a moving trajectory instead of trailing it)
        res = safe_command(target[t], previous_rad=prev, previous_velocity_rad_s=prev_v, dt_s=dt, limits=limits,
                           previous_goal_rad=target[t - 1] if t else None)
        out[t] = res.command_rad
        for c in res.changes:
            kinds[t, idx[c.joint]] = code.get(c.kind, 1)
        prev, prev_v = res.command_rad, res.velocity_rad_s
    dev = np.abs(out - target)
    changes: list[LimitChange] = []
    kind_name = {1: "clamp_position", 2: "clamp_velocity", 3: "clamp_acceleration"}
    max_lag = 0.0
    for j, name in enumerate(profile.joint_names):
        for a, b in _runs(kinds[:, j] > 0):
            seg = kinds[a:b + 1, j]
            dominant = int(np.bincount(seg[seg > 0]).argmax())
            changes.append(LimitChange(name, kind_name[dominant], float(t_s[a]), float(t_s[b]),
                                       float(dev[a:b + 1, j].max()),
                                       f"per-tick clamp over {b - a + 1} ticks (last resort)"))
    lag_mask = (dev > tol).any(axis=1)
    missed = 0
    for a, b in _runs(lag_mask):
        max_lag = max(max_lag, (b - a + 1) / rate_hz)
        missed += int(np.count_nonzero((beats_s >= t_s[a]) & (beats_s <= t_s[b])))
    return out, changes, max_lag, missed


def enforce_limits(
    traj: JointTrajectory,
    profile: RobotProfile,
    *,
    beats_s: np.ndarray,
    rate_hz: float,
    config: LimitConfig = LimitConfig(),
) -> tuple[JointTrajectory, LimitReport]:
    """Make ``traj`` safe to stream at ``rate_hz`` while keeping the beat (§3, see module doc).

    traj.positions_rad: (T, n) float64 rad in the profile's MJCF convention (joint order may
    differ; same joint set), at ``traj.rate_hz`` from ``traj.t0_s``. beats_s: (B,) float64
    seconds on the same clock (any beats outside the span are ignored; may be empty).
    rate_hz: control rate of the output, Hz.

    Returns (trajectory, report). The trajectory is in profile.joint_names order at
    ``rate_hz`` from ``traj.t0_s``, covering [t0, t0 + (T - 1) / traj.rate_hz]; every sample
    lies in [min_rad + margin, max_rad - margin] (margin = min(config.margin_rad,
    range / 4)); the finite differences at ``rate_hz`` satisfy |Δq|·rate <= velocity limit
    and |Δ²q|·rate² <= acceleration limit (times the config scales). The report lists every
    keyframe clip ("clamp_position"), every shrunk segment run ("shrink", amount = smallest
    α) and any last-resort clamp, the lag the clamp caused, and per-joint peak velocity
    and acceleration of the output. Raises SafetyError on NaN/Inf or a joint mismatch,
    InputError on a bad rate or non-finite beats.
    """
    cfg = config
    q_in, beats = _validate(traj, profile, beats_s, rate_hz)
    names = profile.joint_names
    rng = np.array([j.max_rad - j.min_rad for j in profile.joints])
    margin = np.minimum(cfg.margin_rad, rng / 4.0)
    lo = np.array([j.min_rad for j in profile.joints]) + margin
    hi = np.array([j.max_rad for j in profile.joints]) - margin
    vmax_raw = np.array([j.max_velocity_rad_s for j in profile.joints]) * cfg.velocity_scale
    amax_raw = np.array([j.max_acceleration_rad_s2 for j in profile.joints]) * cfg.acceleration_scale
    # plan a hair inside the limits so float rounding never crosses them
    vmax, amax = vmax_raw * (1.0 - 1e-6), amax_raw * (1.0 - 1e-6)

    t0 = float(traj.t0_s)
    t_end = t0 + (q_in.shape[0] - 1) / float(traj.rate_hz)
    n_out = int(math.floor((t_end - t0) * rate_hz + 1e-9)) + 1
    t_out = t0 + np.arange(n_out) / rate_hz
    changes: list[LimitChange] = []
    max_lag = 0.0

    if cfg.strategy == "clamp":
        target = _sample(q_in, t0, float(traj.rate_hz), t_out)
        out, ch, max_lag, missed = _clamp_pass(target, profile, rate_hz=rate_hz, margin=margin, vmax=vmax,
                                               amax=amax, t_s=t_out, beats_s=beats, tol=cfg.lag_tolerance_rad)
        changes.extend(ch)
        if missed:
            log.warning("per-tick clamp: %d beats missed, max lag %.3f s", missed, max_lag)
    else:
        tau, is_beat = keyframe_times(t0, t_end, beats, config=cfg)
        q_key = _sample(q_in, t0, float(traj.rate_hz), tau)
        q_clip = np.clip(q_key, lo, hi)
        over = np.abs(q_key - q_clip)
        for j, name in enumerate(names):
            for a, b in _runs(over[:, j] > 1e-12):
                changes.append(LimitChange(name, "clamp_position", float(tau[a]), float(tau[b]),
                                           float(over[a:b + 1, j].max()),
                                           f"{b - a + 1} keyframes clipped into the range with a "
                                           f"{math.degrees(margin[j]):.1f} deg margin"))
        if tau.shape[0] == 1:
            out = np.repeat(q_clip, n_out, axis=0)
        else:
            tau_s, q_s, m_s, alpha = _shrink(tau, q_clip, (lo, hi, vmax, amax), profile, cfg, is_beat=is_beat)
            if tau_s.shape[0] > tau.shape[0]:
                n_out = int(math.floor((tau_s[-1] - t0) * rate_hz - 1e-9)) + 2
                t_out = t0 + np.arange(n_out) / rate_hz
                log.info("limits: the dance ends moving; braking to rest adds %.3f s", tau_s[-1] - t_end)
            out = _evaluate(tau_s, q_s, m_s, t_out)
            m_nom = _slopes(tau, q_clip)
            k_n = tau.shape[0]
            # a segment counts as changed when its end keyframe or end slope moved
            changed = ((np.abs(q_s[1:k_n] - q_clip[1:]) > 1e-12)
                       | (np.abs(m_s[1:k_n] - m_nom[1:]) > 1e-12))
            moved = np.abs(q_s[1:k_n] - q_clip[1:]) > 1e-12
            for j, name in enumerate(names):
                for a, b in _runs(changed[:, j]):
                    if moved[a:b + 1, j].any():
                        dev = float(np.abs(q_s[1 + a:b + 2, j] - q_clip[1 + a:b + 2, j]).max())
                        changes.append(LimitChange(name, "shrink", float(tau[a]), float(tau[b + 1]),
                                                   float(alpha[a:b + 1, j].min()),
                                                   f"{b - a + 1} keyframe segments shrunk (smallest alpha shown) "
                                                   f"to fit the velocity/acceleration limits; keyframes moved "
                                                   f"by up to {dev:.3f} rad, beat times kept"))
                    else:
                        dm = np.abs(m_s[1 + a:b + 2, j] - m_nom[1 + a:b + 2, j]).max()
                        changes.append(LimitChange(name, "retime", float(tau[a]), float(tau[b + 1]), float(dm),
                                                   f"keyframe velocities changed by up to {dm:.3f} rad/s over "
                                                   f"{b - a + 1} segments; positions on the beats kept"))
        # (c) last resort: verify the samples actually streamed
        v_pk, a_pk = _finite_difference_peaks(out, rate_hz)
        bad = (np.any(v_pk > vmax_raw * (1 + 1e-9)) or np.any(a_pk > amax_raw * (1 + 1e-9))
               or np.any(out < lo - 1e-9) or np.any(out > hi + 1e-9))
        if bad:
            log.warning("limit enforcement: sampled output breaks a limit; applying the per-tick clamp")
            out, ch, max_lag, missed = _clamp_pass(out, profile, rate_hz=rate_hz, margin=margin, vmax=vmax,
                                                   amax=amax, t_s=t_out, beats_s=beats,
                                                   tol=cfg.lag_tolerance_rad)
            changes.extend(ch)
    if not np.all(np.isfinite(out)):
        raise SafetyError("limit enforcement produced non-finite joint angles; refusing the trajectory")
    v_pk, a_pk = _finite_difference_peaks(out, rate_hz)
    report = LimitReport(
        changes=tuple(changes),
        max_lag_s=float(max_lag),
        peak_velocity_rad_s={nm: float(v) for nm, v in zip(names, v_pk)},
        peak_acceleration_rad_s2={nm: float(a) for nm, a in zip(names, a_pk)},
    )
    n_shrink = sum(c.kind == "shrink" for c in changes)
    log.info("limits: %d keyframe clip runs, %d shrink runs, %d clamp runs, max lag %.3f s",
             sum(c.kind == "clamp_position" for c in changes), n_shrink,
             sum(c.kind.startswith("clamp_") and c.kind != "clamp_position" for c in changes), max_lag)
    return JointTrajectory(joint_names=names, rate_hz=float(rate_hz), positions_rad=out, t0_s=t0), report


def _scope_index(profile: RobotProfile, scope: str) -> np.ndarray:
    """(n,) int: the shrink group of each joint."""
    if scope == "joint":
        return np.arange(profile.n_joints)
    if scope == "all":
        return np.zeros(profile.n_joints, dtype=int)
    if scope == "legs":
        return np.array([profile.n_joints if j.group == "legs" else i for i, j in enumerate(profile.joints)])
    return np.array([GROUPS.index(j.group) if j.group in GROUPS else len(GROUPS) for j in profile.joints])


def _shrink(tau: np.ndarray, q: np.ndarray, lim, profile: RobotProfile, cfg: LimitConfig,
            is_beat: np.ndarray | None = None):
    """(a): sequential amplitude scaling.

    Returns (keyframe times (K',), keyframes (K', n), slopes (K', n), alpha (K-1, n));
    K' >= K when braking keyframes had to be appended after the end (the trajectory
    must end at rest).

    Invariant: every committed keyframe state (q, m) is *brakeable* (see _brakeable).
    For a segment from such a state, the α = 0 candidate is the braking segment: the
    velocity of the coupled group falls proportionally by up to a_max h, a constant
    deceleration (the cubic degenerates to a parabola), which is feasible and keeps the
    invariant. Candidates interpolate between it and the target:
    q1 = q_b + α (q_k+1 − q_b), m1 = m_b + α (m_dir − m_b), with m_dir = m_k+1 + β Δq / h
    for β in ``carry_betas`` (β = 0: the target slope; β > 0 arrives still moving, which
    catches up sooner). At m0 = 0 this is exactly "shrink toward the previous keyframe".
    """
    lo, hi, vmax, amax = lim
    k_n, n = q.shape
    h = np.diff(tau)
    h_max = float(h.max())
    m = _slopes(tau, q)
    group = _scope_index(profile, cfg.shrink_scope)
    _, group = np.unique(group, return_inverse=True)
    n_groups = int(group.max()) + 1
    member = group[None, :] == np.arange(n_groups)[:, None]     # (n_groups, n)
    all_betas = np.asarray(cfg.carry_betas, dtype=np.float64)
    a_brake = amax * (1.0 - 1e-9)

    def t_stop(m_: np.ndarray) -> np.ndarray:
        return _group_max(np.abs(m_) / a_brake, member, group)

    def brake(q0_: np.ndarray, m0_: np.ndarray, hk_: float) -> tuple[np.ndarray, np.ndarray]:
        need = np.abs(m0_) / (a_brake * hk_)                     # fraction of a full stop this segment
        rho = 1.0 / np.maximum(1.0, _group_max(need, member, group))
        mb = m0_ * (1.0 - rho)
        return q0_ + hk_ * (m0_ + mb) / 2.0, mb

    seg_ok = _segment_ok(q[:-1], m[:-1], q[1:], m[1:], h[:, None], lim)
    state_ok = _brakeable(q[1:], m[1:], t_stop(m[1:]), lim, h_max)
    seg_bad = ~(seg_ok & state_ok).all(axis=1)
    q_s, m_s = q.copy(), m.copy()
    alpha = np.ones((k_n - 1, n))
    bad_idx = np.flatnonzero(seg_bad)
    k = int(bad_idx[0]) if bad_idx.size else k_n - 1
    while k < k_n - 1:
        if not seg_bad[k] and np.array_equal(q_s[k], q[k]) and np.array_equal(m_s[k], m[k]):
            nxt = bad_idx[bad_idx > k]
            if nxt.size == 0:
                break
            k = int(nxt[0])
            continue
        q0, m0, hk = q_s[k], m_s[k], float(h[k])
        q1n, m1n = q[k + 1], m[k + 1]
        if (_segment_ok(q0, m0, q1n, m1n, hk, lim) & _brakeable(q1n, m1n, t_stop(m1n), lim, h_max)).all():
            q_s[k + 1], m_s[k + 1] = q1n, m1n
            k += 1
            continue
        qb, mb = brake(q0, m0, hk)
        betas = all_betas[:1] if (not cfg.carry_at_beats and is_beat is not None and is_beat[k + 1]) else all_betas
        d_q = q1n - qb                                                          # (n,)
        d_m = m1n[None, :] + betas[:, None] * ((q1n - q0) / hk)[None, :] - mb[None, :]   # (nb, n)
        # per joint and ray: the largest α (joint alone; the group is verified below),
        # searched only for the joints of groups that fail the plain target
        ok_alone = _segment_ok(q0, m0, q1n, m1n, hk, lim) & _brakeable(q1n, m1n, np.abs(m1n) / a_brake, lim, h_max)
        grp_fail = np.zeros(n_groups, bool)
        np.logical_or.at(grp_fail, group, ~ok_alone)
        todo = np.flatnonzero(grp_fail[group])
        a_jb = np.ones((betas.size, n))
        # rays with β > 0 must not carry the joint past the local target envelope
        # (start, this keyframe, the next one) when it brakes: no overshoot
        q2n = q[min(k + 2, k_n - 1)][todo]
        ray = np.arange(betas.size)[:, None] > 0
        q0t, q1t = q0[todo], q1n[todo]
        env_lo = np.where(ray, np.minimum(np.minimum(q0t, q1t), q2n)[None], lo[todo][None])
        env_hi = np.where(ray, np.maximum(np.maximum(q0t, q1t), q2n)[None], hi[todo][None])
        a_jb[:, todo] = _largest_feasible_alpha(
            q0t, m0[todo], qb[todo], mb[todo], d_q[todo], d_m[:, todo], hk,
            (lo[todo], hi[todo], vmax[todo], amax[todo]), h_max, a_brake[todo], cfg.bisection_iterations,
            envelope=(env_lo, env_hi, vmax[todo], amax[todo]))
        g_min = np.where(member[None], a_jb[:, None, :], np.inf).min(axis=2)   # (nb, n_groups)
        score = g_min - 1e-3 * (np.arange(betas.size) > 0)[:, None]           # prefer β = 0 on ties
        best = np.argmax(score, axis=0)
        a = g_min[best, np.arange(n_groups)][group]
        dm = d_m[best[group], np.arange(n)]
        # verify with the coupled-group invariant; halve α of a failing group until it holds
        for _ in range(60):
            q1, m1 = qb + a * d_q, mb + a * dm
            ok = _segment_ok(q0, m0, q1, m1, hk, lim) & _brakeable(q1, m1, t_stop(m1), lim, h_max)
            bad_g = np.zeros(n_groups, bool)
            np.logical_or.at(bad_g, group, ~ok)
            if not bad_g.any():
                break
            a = np.where(bad_g[group], np.where(a > 1e-6, 0.5 * a, 0.0), a)
        else:  # pragma: no cover - α = 0 (braking) is feasible by the invariant
            log.warning("shrink: no feasible α found at t=%.3f s; the final clamp will act", tau[k])
        alpha[k] = a
        exact = (a >= 1.0) & (best[group] == 0)
        q_s[k + 1] = np.where(a >= 1.0, q1n, q1)
        m_s[k + 1] = np.where(exact, m1n, m1)
        k += 1
    tau_out = tau
    if np.any(m_s[-1] != 0.0):
        # brake to rest after the end: at most v_max / a_max + one segment
        extra_t, extra_q, extra_m = [], [], []
        qc, mc, tc = q_s[-1], m_s[-1], float(tau[-1])
        for _ in range(10_000):
            qc, mc = brake(qc, mc, h_max)
            tc += h_max
            extra_t.append(tc)
            extra_q.append(qc)
            extra_m.append(mc)
            if not np.any(mc != 0.0):
                break
        tau_out = np.concatenate([tau, extra_t])
        q_s = np.vstack([q_s, extra_q])
        m_s = np.vstack([m_s, extra_m])
    return tau_out, q_s, m_s, alpha


def _largest_feasible_alpha(q0, m0, qb, mb, d_q, d_m, h, lim, h_max, a_brake, bits: int,
                            envelope=None) -> np.ndarray:
    """Largest α in [0, 1] (to 2**-bits) with the segment (q0, m0) -> (qb + α d_q, mb + α d_m)
    feasible for the joint alone; d_m may carry leading axes ((nb, n)); returns its shape.
    ``envelope`` (lo, hi, vmax, amax): extra bounds the braking stop point must respect.

    Every constraint is convex in α and α = 0 is feasible, so the feasible α form an
    interval [0, α*] and a bracketing search finds α*: bisection generalised to 32
    candidates per step (5 bits per vectorised call instead of 1). The returned α was
    verified feasible (or is 0).
    """
    a_lo = np.zeros(np.broadcast_shapes(np.shape(d_m), np.shape(q0)))
    width = 1.0
    steps = (np.arange(1, 33, dtype=np.float64) / 32.0).reshape((32,) + (1,) * a_lo.ndim)
    for _ in range(max(1, math.ceil(bits / 5))):
        cand = a_lo[None] + width * steps                                          # (32, ...)
        q1, m1 = qb + cand * d_q, mb + cand * d_m
        good = _segment_ok(q0, m0, q1, m1, h, lim) & _brakeable(q1, m1, np.abs(m1) / a_brake, lim, h_max)
        if envelope is not None:
            good &= _brakeable(q1, m1, np.abs(m1) / a_brake, envelope, h_max)
        first_bad = np.where(good.all(axis=0), 32, np.argmin(good, axis=0))
        a_lo = a_lo + width * first_bad / 32.0
        width /= 32.0
    return np.minimum(a_lo, 1.0)


def _evaluate(tau: np.ndarray, q: np.ndarray, m: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Piecewise cubic Hermite through (tau, q, m) at times t: (N, n) rad."""
    h = np.diff(tau)[:, None]
    c0, c1, c2, c3 = _coeffs(q[:-1], m[:-1], q[1:], m[1:], h)
    seg = np.clip(np.searchsorted(tau, t, side="right") - 1, 0, tau.shape[0] - 2)
    s = np.clip((t - tau[seg]) / h[seg, 0], 0.0, 1.0)[:, None]
    return c0[seg] + s * (c1[seg] + s * (c2[seg] + s * c3[seg]))


def joint_groups_range(traj: JointTrajectory, profile: RobotProfile, *,
                       margin_rad: float = math.radians(5.0)) -> dict[str, float]:
    """Fraction of the usable range each joint group sweeps over ``traj``.

    For each joint: (max - min of its trajectory) / (usable range = max_rad - min_rad -
    2 * margin, margin capped at a quarter of the range), clipped to [0, 1]; the group's
    value is the mean over its joints. Returns {group: fraction} for the groups the robot
    has (e.g. the report's "arms sweep at least half of their usable range").
    """
    q = np.asarray(traj.positions_rad, dtype=np.float64)
    names = tuple(traj.joint_names)
    out: dict[str, float] = {}
    for g in GROUPS:
        fr = []
        for j in profile.joints:
            if j.group != g or j.name not in names:
                continue
            col = q[:, names.index(j.name)]
            rng = j.max_rad - j.min_rad
            usable = rng - 2.0 * min(margin_rad, rng / 4.0)
            sweep = float(col.max() - col.min()) if col.size else 0.0
            fr.append(min(1.0, max(0.0, sweep / usable)))
        if fr:
            out[g] = float(np.mean(fr))
    return out
