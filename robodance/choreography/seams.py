"""Putting the pieces of a dance on one frame grid and smoothing the seams between them.

A dance is a list of contiguous :class:`Piece` s (intro, moves, holds, outro), each a
function of time. :func:`assemble` samples each piece at the output frames it owns and,
with ``seam="blend"``, cross-fades around every seam: over a window of ``blend_s``
centred on the seam, frame ``t`` is ``(1 - a) A(t) + a B(t)`` where A is the earlier piece
(holding its last pose after its end), B the later one (holding its first pose before
its start) and ``a`` a smoothstep from 0 to 1 across the window. The ends are
cross-faded from and to the neutral pose the same way. This is the simple baseline
for the abnormal-frame optimisation of seed 000 §3.2 (AFOA/SRM), which will replace it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from robodance.motion.skeleton import N_JOINTS, PARENTS


@dataclass(frozen=True, eq=False)
class Piece:
    """One contiguous stretch of the dance, [start_s, end_s).

    evaluate: times (N,) float64 seconds within [start_s, end_s] -> (N, J, 3) float32 m.
    """

    start_s: float
    end_s: float
    evaluate: Callable[[np.ndarray], np.ndarray]

    def at(self, times_s: np.ndarray) -> np.ndarray:
        """(N, J, 3) float32: ``evaluate`` with times clamped to the piece (hold outside)."""
        return self.evaluate(np.clip(times_s, self.start_s, self.end_s))


def smoothstep(x: np.ndarray) -> np.ndarray:
    """3x^2 - 2x^3 of x clipped to [0, 1] (zero slope at both ends)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _subtree_mask(root: int) -> np.ndarray:
    """(J,) bool, True for ``root`` and all its descendants in the canonical skeleton."""
    mask = np.zeros(N_JOINTS, dtype=bool)
    mask[root] = True
    for j, p in enumerate(PARENTS):  # parent-first order: one pass suffices
        if p >= 0 and mask[p]:
            mask[j] = True
    return mask


_UPPER_BODY = _subtree_mask(1)  # chest and everything above it


def idle_sway(neutral_m: np.ndarray, times_s: np.ndarray, *, grid_s: np.ndarray, amplitude_rad: float) -> np.ndarray:
    """(N, J, 3) float32 gentle side-to-side sway of the upper body, locked to a beat grid.

    The chest subtree rolls rigidly about the pelvis around the forward (+X) axis by
    ``amplitude_rad * sin(pi * u)``, u the fractional beat position of each time on
    ``grid_s`` (G,) float64 seconds, G >= 2: upright on every beat, leaning to alternate
    sides between beats. Legs and pelvis stay put, so bone lengths and the support
    polygon are unchanged. neutral_m: (J, 3) float32 metres.
    """
    neutral = np.asarray(neutral_m, dtype=np.float32)
    t = np.asarray(times_s, dtype=np.float64)
    grid = np.asarray(grid_s, dtype=np.float64)
    k = np.clip(np.searchsorted(grid, t, side="right") - 1, 0, grid.size - 2)
    u = k + (t - grid[k]) / (grid[k + 1] - grid[k])
    theta = amplitude_rad * np.sin(np.pi * u)
    c, s = np.cos(theta).astype(np.float32), np.sin(theta).astype(np.float32)
    out = np.repeat(neutral[None], t.size, axis=0)
    rel = neutral[_UPPER_BODY] - neutral[0]
    y, z = rel[:, 1][None], rel[:, 2][None]
    out[:, _UPPER_BODY, 1] = neutral[0, 1] + c[:, None] * y - s[:, None] * z
    out[:, _UPPER_BODY, 2] = neutral[0, 2] + s[:, None] * y + c[:, None] * z
    return out


def _crossfade(out: np.ndarray, times: np.ndarray, lo: int, hi: int, a_fn, b_fn, t0: float, width: float) -> None:
    if hi <= lo:
        return
    t = times[lo:hi]
    a = smoothstep((t - t0) / width).astype(np.float32)[:, None, None]
    out[lo:hi] = (1.0 - a) * a_fn(t) + a * b_fn(t)


def assemble(pieces: list[Piece], *, n_frames: int, fps: float, seam: str, blend_s: float,
             neutral_m: np.ndarray) -> np.ndarray:
    """(n_frames, J, 3) float32 dance sampled at ``fps`` from contiguous ``pieces``.

    pieces: sorted, contiguous (piece k ends where k+1 starts), the first starting at 0 s.
    seam: "blend" (cross-fade every seam over ``blend_s``, limited to half of each
    neighbour, and fade in from / out to ``neutral_m`` (J, 3) over ``blend_s`` at the
    ends) or "none" (plain concatenation).
    """
    times = np.arange(n_frames) / fps
    starts = np.asarray([p.start_s for p in pieces])
    owner = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(pieces) - 1)
    out = np.empty((n_frames, N_JOINTS, 3), dtype=np.float32)
    bounds = np.searchsorted(owner, np.arange(len(pieces) + 1))
    for k, p in enumerate(pieces):
        lo, hi = bounds[k], bounds[k + 1]
        if hi > lo:
            out[lo:hi] = p.at(times[lo:hi])
    if seam == "none":
        return out
    neutral = np.asarray(neutral_m, dtype=np.float32)
    hold = lambda t: np.broadcast_to(neutral, (t.size,) + neutral.shape)  # noqa: E731
    for a, b in zip(pieces[:-1], pieces[1:]):
        ts = b.start_s
        half = min(0.5 * blend_s, 0.5 * (a.end_s - a.start_s), 0.5 * (b.end_s - b.start_s))
        if half * fps < 0.5:
            continue
        lo, hi = np.searchsorted(times, [ts - half, ts + half], side="left")
        _crossfade(out, times, int(lo), int(hi), a.at, b.at, ts - half, 2 * half)
    # Start from and end in the neutral pose.
    ramp = min(blend_s, 0.5 * times[-1]) if n_frames > 1 else 0.0
    if ramp > 0:
        hi = int(np.searchsorted(times, ramp, side="left"))
        cur = out[:hi].copy()
        _crossfade(out, times, 0, hi, hold, lambda t: cur, 0.0, ramp)
        lo = int(np.searchsorted(times, times[-1] - ramp, side="right"))
        cur_end = out[lo:].copy()
        _crossfade(out, times, lo, n_frames, lambda t: cur_end, hold, times[-1] - ramp, ramp)
    else:
        out[:] = neutral
    return out
