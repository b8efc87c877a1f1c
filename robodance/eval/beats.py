"""Music-motion beat alignment: Beat Align Score (Bailando and FACT conventions) and
Beat Hit Rate / Beat Coverage (seed 000 eq. 13, Dancing2Music protocol).

Definitions: ``reference/dance-metrics.md`` §5. The two BAS conventions are
incompatible and are always labelled:

* ``bas_bailando``: mean over **music** beats of exp(-d²/2σ²), d = distance to the
  nearest motion beat; motion beats = strict local minima of the Gaussian-smoothed
  (σ = 5 frames) mean joint speed (Bailando ``utils/beat_align_score.py``).
* ``bas_fact``: mean over **motion** beats of exp(-d²/2σ²), d = distance to the
  nearest music beat; motion beats = local minima (order 10) of the unsmoothed
  summed joint speed (FACT/mint ``tools/calculate_beat_scores.py``).

σ = 3 frames at 60 fps = **0.05 s**. With ``legacy=True`` (default) the motion is
resampled to 60 fps and everything is counted in integer frames exactly as the
public code does (music beats rounded to frames, truncated to the motion length).
With ``legacy=False`` the motion stays at its own rate and every constant is in
seconds (σ = 0.05 s, smoothing 5/60 s, minima order 10/60 s) with music beats at
their exact times, so a 30-fps motion is not silently scored with σ = 100 ms; a
speed sample computed from frames t and t+1 is placed at their midpoint (the public
code puts it on frame t for Bailando and on frame t+1 for FACT, half a frame off in
opposite directions).

Both public conventions detect *strict* local minima: a held pose (a run of equal,
e.g. zero, speeds) yields no motion beat unless smoothing breaks the tie. FACT does
not smooth, so a dance that pauses on the beat scores 0 there. The Beat Hit Rate
below counts the centre of such a plateau as the motion beat instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import argrelextrema

from robodance.errors import MotionError
from robodance.eval.smpl import resample

PROTOCOL_FPS = 60.0
SIGMA_S = 0.05                   # 3 frames at 60 fps
BAILANDO_SMOOTH_S = 5.0 / 60.0   # gaussian_filter(s, 5) at 60 fps
FACT_ORDER_S = 10.0 / 60.0       # argrelextrema(order=10) "10 for 60FPS"


def _poses(positions_m: np.ndarray) -> np.ndarray:
    p = np.asarray(positions_m, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] not in (2, 3):
        raise MotionError(f"expected poses of shape (T, J, 3) or (T, J, 2), got {p.shape}")
    if p.shape[0] < 3:
        raise MotionError(f"need at least 3 frames to find motion beats, got {p.shape[0]}")
    return p


def mean_joint_speed(positions_m: np.ndarray) -> np.ndarray:
    """(T-1,) mean over joints of ‖p[t+1] - p[t]‖, metres per frame (Bailando's kinetic_vel)."""
    p = _poses(positions_m)
    return np.linalg.norm(p[1:] - p[:-1], axis=2).mean(axis=1)


def summed_joint_speed(positions_m: np.ndarray) -> np.ndarray:
    """(T,) Σ_j ‖p[t] - p[t-1]‖ with e[0] = 0, metres per frame (FACT's envelope)."""
    p = _poses(positions_m)
    e = np.zeros(p.shape[0])
    e[1:] = np.linalg.norm(p[1:] - p[:-1], axis=2).sum(axis=1)
    return e


def motion_beats_bailando(positions_m: np.ndarray, *, fps: float, smooth_s: float = BAILANDO_SMOOTH_S) -> np.ndarray:
    """Bailando motion beats: strict local minima of the smoothed mean joint speed.

    positions_m: (T, J, 3) at ``fps``. Speed sample t sits between frames t and t+1;
    Bailando indexes it as frame t, and so do we. Returns (K,) int frame indices.
    """
    s = gaussian_filter1d(mean_joint_speed(positions_m), smooth_s * fps, mode="reflect", truncate=4.0)
    return argrelextrema(s, np.less)[0]


def motion_beats_fact(positions_m: np.ndarray, *, fps: float, order_s: float = FACT_ORDER_S) -> np.ndarray:
    """FACT motion beats: local minima (order = order_s·fps frames) of the summed joint speed.

    Returns (K,) int frame indices into the (T,) envelope.
    """
    order = max(1, round(order_s * fps))
    return argrelextrema(summed_joint_speed(positions_m), np.less, order=order)[0]


#: Mean joint speeds closer than this (m/s) are equal for the kinematic beats: poses are stored as
#: float32 (~1e-7 m at a metre), so a perfectly still hold's speed is rounding noise around 0, and
#: each wiggle of that noise was a "motion beat" (24 of 95 in one dance; real capture never holds still)
SPEED_NOISE_M_S = 1e-5


def plateau_minima(x: np.ndarray, *, rtol: float = 1e-9, atol: float = 0.0) -> np.ndarray:
    """Local minima of a 1-D signal where a run of equal values counts as one minimum.

    x: (N,). A run [a, b] of values equal within max(``rtol``·max|x|, ``atol``) is a minimum
    when both neighbours are larger; runs touching either end are not (as argrelextrema).
    Returns (K,) float64 run centres (a + b) / 2, in samples.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.size < 3:
        return np.zeros(0)
    tol = max(rtol * max(float(np.abs(x).max()), 1e-300), float(atol))
    change = np.flatnonzero(np.abs(np.diff(x)) > tol)          # run boundaries after index i
    starts = np.concatenate([[0], change + 1])
    ends = np.concatenate([change, [x.size - 1]])
    out = []
    for k in range(1, len(starts) - 1):
        a, b = starts[k], ends[k]
        if x[a - 1] > x[a] and x[b + 1] > x[b]:
            out.append(0.5 * (a + b))
    return np.asarray(out, dtype=np.float64)


def kinematic_beats(positions_m: np.ndarray, *, fps: float, smooth_s: float = BAILANDO_SMOOTH_S) -> np.ndarray:
    """Kinematic beats for the Beat Hit Rate: plateau-aware minima of the smoothed mean
    joint speed (steps below SPEED_NOISE_M_S are no change: a still hold is one plateau).
    Returns (K,) float64 speed-sample indices (sample t spans frames t..t+1)."""
    s = mean_joint_speed(positions_m)
    if smooth_s > 0:
        s = gaussian_filter1d(s, smooth_s * fps, mode="reflect", truncate=4.0)
    return plateau_minima(s, atol=SPEED_NOISE_M_S / fps)          # s is in metres per frame


def _gauss_nearest(queries: np.ndarray, targets: np.ndarray, sigma: float) -> float:
    """mean over queries of exp(-min_target (q - t)² / 2σ²)."""
    d = np.abs(queries[:, None] - targets[None, :]).min(axis=1)
    return float(np.mean(np.exp(-(d ** 2) / (2.0 * sigma ** 2))))


def _protocol(positions_m: np.ndarray, fps: float, legacy: bool) -> tuple[np.ndarray, float]:
    p = _poses(positions_m)
    if legacy and abs(fps - PROTOCOL_FPS) > 1e-9:
        p = resample(p, fps_in=fps, fps_out=PROTOCOL_FPS)
        fps = PROTOCOL_FPS
    return p, float(fps)


def bas_bailando(positions_m: np.ndarray, beats_s: np.ndarray, *, fps: float, legacy: bool = True,
                 sigma_s: float = SIGMA_S) -> float:
    """Beat Align Score, **Bailando convention** (averaged over music beats), in [0, 1].

    positions_m: (T, J, 3) metres at ``fps``; beats_s: (B,) music beat times, seconds.
    legacy: resample to 60 fps, round beats to frames, keep beats < len(speed) = T-1.
    Returns NaN when no music beat falls inside the motion, 0 when the motion has no
    speed minimum.
    """
    p, f = _protocol(positions_m, fps, legacy)
    motion = motion_beats_bailando(p, fps=f)
    beats = np.asarray(beats_s, dtype=np.float64)
    n_speed = p.shape[0] - 1
    if legacy:
        music = np.round(beats * f).astype(np.int64)
        music = music[(music >= 0) & (music < n_speed)]
        music_t, motion_t, sigma = music.astype(np.float64), motion.astype(np.float64), sigma_s * f
    else:
        # speed sample t spans frames t..t+1: it sits at (t + 0.5) / fps
        music_t = beats[(beats >= 0) & (beats <= n_speed / f)]
        motion_t, sigma = (motion + 0.5) / f, sigma_s
    if music_t.size == 0:
        return float("nan")
    if motion_t.size == 0:
        return 0.0
    return _gauss_nearest(music_t, motion_t, sigma)


def bas_fact(positions_m: np.ndarray, beats_s: np.ndarray, *, fps: float, legacy: bool = True,
             sigma_s: float = SIGMA_S, skip_s: float = 0.0) -> float:
    """Beat Align Score, **FACT convention** (averaged over motion beats), in [0, 1].

    positions_m: (T, J, 3) metres at ``fps``; beats_s: (B,) seconds. ``skip_s``: score
    only motion after this time (FACT scores generated frames after its 2 s seed
    motion; robodance dances have no seed, default 0). Returns 0 with no motion beat
    (as mint does) and NaN with no music beat.
    """
    p, f = _protocol(positions_m, fps, legacy)
    if skip_s > 0:
        p = p[round(skip_s * f):]
        beats_s = np.asarray(beats_s, dtype=np.float64) - skip_s
    motion = motion_beats_fact(p, fps=f)
    beats = np.asarray(beats_s, dtype=np.float64)
    if legacy:
        music = np.round(beats * f).astype(np.int64)
        music = music[(music >= 0) & (music < p.shape[0])]
        music_t, motion_t, sigma = music.astype(np.float64), motion.astype(np.float64), sigma_s * f
    else:
        # envelope sample t spans frames t-1..t: it sits at (t - 0.5) / fps
        music_t = beats[(beats >= 0) & (beats <= (p.shape[0] - 1) / f)]
        motion_t, sigma = (motion - 0.5) / f, sigma_s
    if motion_t.size == 0:
        return 0.0
    if music_t.size == 0:
        return float("nan")
    return _gauss_nearest(motion_t, music_t, sigma)


@dataclass(frozen=True)
class BeatHit:
    """Beat Hit Rate (seed 000 eq. 13) and Beat Coverage of one dance.

    hit_rate = n_aligned / n_motion_beats (R_hit = B_A / B_K);
    coverage = n_motion_beats / n_music_beats (B_K / B_M).
    """

    hit_rate: float
    coverage: float
    n_music_beats: int
    n_motion_beats: int
    n_aligned: int
    tolerance_s: float


def beat_hit_rate(positions_m: np.ndarray, beats_s: np.ndarray, *, fps: float, tolerance_s: float = 0.1,
                  smooth_s: float = BAILANDO_SMOOTH_S) -> BeatHit:
    """Beat Hit Rate R_hit = B_A / B_K (seed 000 eq. 13).

    Motion (kinematic) beats are the strict local minima of the Gaussian-smoothed mean
    joint speed (the Dancing2Music/Bailando kinematic beat; σ = ``smooth_s``), in
    seconds at the motion's own rate. A motion beat is *aligned* (counts in B_A) when a
    music beat lies within ±``tolerance_s``. The seed papers never state the tolerance;
    robodance uses ±0.1 s by default and reports it with the number.

    positions_m: (T, J, 3) metres at ``fps``; beats_s: (B,) seconds. Only music beats
    inside the motion's time span count for B_M. hit_rate is NaN with no motion beat, and with
    no music beat in the span (there was no beat to hit: 0 would read as "never on the beat").
    """
    p = _poses(positions_m)
    motion_t = (kinematic_beats(p, fps=fps, smooth_s=smooth_s) + 0.5) / float(fps)
    beats = np.asarray(beats_s, dtype=np.float64)
    span = (p.shape[0] - 1) / float(fps)
    music = beats[(beats >= 0) & (beats <= span)]
    if music.size and motion_t.size:
        d = np.abs(motion_t[:, None] - music[None, :]).min(axis=1)
        n_al = int(np.sum(d <= tolerance_s + 1e-9))
    else:
        n_al = 0
    k = int(motion_t.size)
    return BeatHit(
        hit_rate=float(n_al / k) if k and music.size else float("nan"),
        coverage=float(k / music.size) if music.size else float("nan"),
        n_music_beats=int(music.size), n_motion_beats=k, n_aligned=n_al, tolerance_s=float(tolerance_s),
    )


def shift_beats(beats_s: np.ndarray, *, fraction: float = 0.5) -> np.ndarray:
    """Music beats moved by ``fraction`` of the local beat period (the half-beat control).

    beats_s: (B,) seconds, increasing, B >= 2. Returns (B,) float64: b_i + fraction·(b_{i+1} - b_i)
    (the last beat uses the previous period).
    """
    b = np.asarray(beats_s, dtype=np.float64)
    if b.size < 2:
        raise MotionError(f"need at least 2 beats to shift by a fraction of the period, got {b.size}")
    period = np.diff(b)
    period = np.append(period, period[-1])
    return b + fraction * period
