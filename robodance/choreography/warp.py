"""Time-warping a move onto the music's actual beat times.

A move spans ``n`` authored beats of period ``P = 60 / tempo_bpm``. Played with a beat
ratio ``c`` (music beats per move beat: 0.5 double-time, 1, 2 half-time) from music beat
``i``, move beat ``j`` (authored time ``j * P``) lands on music beat position ``i + j * c``.
The mapping music time -> authored time passes through one knot per music beat and per
move beat of the segment and is interpolated with a monotone cubic (Fritsch-Carlson,
the same slopes as PCHIP), so it is exact on every beat (accents land on the music's
beats even under tempo drift) and C1 between beats. This is the role of the temporal
refinement of seed 000 §3.3 (rhythm points aligned to beats with a cubic fit, eq. 10-11)
done by construction for authored moves whose rhythm points are their beats.
"""

from __future__ import annotations

import numpy as np

from robodance.types import Move


def beat_position_time(beats_s: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(N,) float64 seconds at fractional beat ``positions`` (N,), linear between beats.

    ``beats_s`` (B,) float64, B >= 2; positions outside [0, B-1] extrapolate with the
    first/last inter-beat interval.
    """
    beats = np.asarray(beats_s, dtype=np.float64)
    pos = np.asarray(positions, dtype=np.float64)
    k = np.clip(np.floor(pos).astype(np.int64), 0, beats.size - 2)
    return beats[k] + (pos - k) * (beats[k + 1] - beats[k])


def monotone_cubic(x: np.ndarray, xk: np.ndarray, yk: np.ndarray) -> np.ndarray:
    """Monotone piecewise-cubic Hermite interpolation of knots (xk, yk) at ``x``.

    xk, yk: (K,) float64, xk strictly increasing, yk non-decreasing, K >= 2.
    x: (N,) float64; values outside [xk[0], xk[-1]] are clamped to the end knots.
    Slopes: weighted harmonic mean of neighbouring secants (Fritsch & Carlson 1980 /
    Fritsch & Butland 1984) and the shape-preserving three-point formula at the ends,
    the same choices as scipy's PchipInterpolator (re-implemented here in numpy to keep
    scipy's import off this path; the tests compare against scipy).
    """
    xk = np.asarray(xk, dtype=np.float64)
    yk = np.asarray(yk, dtype=np.float64)
    h = np.diff(xk)
    delta = np.diff(yk) / h
    d = np.empty_like(yk)
    if xk.size == 2:
        d[:] = delta[0]
    else:
        d[0] = _end_slope(h[0], h[1], delta[0], delta[1])
        d[-1] = _end_slope(h[-1], h[-2], delta[-1], delta[-2])
        w1 = 2 * h[1:] + h[:-1]
        w2 = h[1:] + 2 * h[:-1]
        same = (delta[:-1] * delta[1:]) > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            hm = (w1 + w2) / (w1 / delta[:-1] + w2 / delta[1:])
        d[1:-1] = np.where(same, hm, 0.0)
    xq = np.clip(np.asarray(x, dtype=np.float64), xk[0], xk[-1])
    k = np.clip(np.searchsorted(xk, xq, side="right") - 1, 0, xk.size - 2)
    t = (xq - xk[k]) / h[k]
    t2, t3 = t * t, t * t * t
    return ((2 * t3 - 3 * t2 + 1) * yk[k] + (t3 - 2 * t2 + t) * h[k] * d[k]
            + (-2 * t3 + 3 * t2) * yk[k + 1] + (t3 - t2) * h[k] * d[k + 1])


def _end_slope(h0: float, h1: float, m0: float, m1: float) -> float:
    """One-sided three-point end slope, limited to keep monotonicity."""
    d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if np.sign(d) != np.sign(m0):
        return 0.0
    if np.sign(m0) != np.sign(m1) and abs(d) > abs(3 * m0):
        return 3 * m0
    return d


def move_time_knots(beats_s: np.ndarray, *, start_beat: int, beat_ratio: float,
                    n_move_beats: int, move_beat_period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Knots of the music-time -> authored-time map of one segment.

    Returns (t_s, tau_s): (K,) float64 music seconds and (K,) float64 authored seconds,
    one knot per music beat and per move beat inside the segment
    [start_beat, start_beat + n_move_beats * beat_ratio]; both strictly increasing.
    """
    span = n_move_beats * beat_ratio
    u = np.union1d(np.arange(0.0, span + 1e-9, 1.0), np.arange(n_move_beats + 1) * beat_ratio)
    t = beat_position_time(beats_s, start_beat + u)
    tau = u / beat_ratio * move_beat_period_s
    return t, tau


def sample_move(move: Move, tau_s: np.ndarray) -> np.ndarray:
    """(N, J, 3) float32 poses of ``move`` at authored times ``tau_s`` (N,) seconds.

    Linear interpolation between the move's frames; times are clamped to the move.
    """
    pos = np.asarray(move.positions_m, dtype=np.float32)
    f = np.clip(np.asarray(tau_s, dtype=np.float64) * move.fps, 0.0, pos.shape[0] - 1)
    i0 = np.minimum(np.floor(f).astype(np.int64), pos.shape[0] - 2) if pos.shape[0] > 1 else np.zeros(f.shape, np.int64)
    if pos.shape[0] == 1:
        return np.repeat(pos, f.size, axis=0)
    a = (f - i0).astype(np.float32)[:, None, None]
    return (1.0 - a) * pos[i0] + a * pos[i0 + 1]
