"""Music energy per segment, normalised per song into three levels (1 calm .. 3 vigorous).

The energy of a stretch of music is the mean over its feature frames of
``0.5 * onset / p95(onset) + 0.5 * rms / p95(rms)`` (each term clipped to [0, 1.5]);
onset strength is the intensity curve of seed 002 (eq. 4-5 family) and RMS the loudness.
Levels come from the song's own terciles of per-beat energy, so a quiet ballad and a loud
rock song each use all three levels; a song whose energy barely changes (spread below
``flat_spread``) is all level 2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robodance.types import MusicAnalysis


def frame_energy(analysis: MusicAnalysis) -> np.ndarray:
    """(F,) float64 per-feature-frame energy in [0, 1.5], see module docstring."""
    terms = []
    for arr in (analysis.onset_strength, analysis.rms):
        a = np.asarray(arr, dtype=np.float64).ravel()
        a = np.where(np.isfinite(a), np.maximum(a, 0.0), 0.0)
        if a.size == 0:
            continue
        ref = float(np.percentile(a, 95))
        terms.append(np.clip(a / ref, 0.0, 1.5) if ref > 0 else np.zeros_like(a))
    if not terms:
        return np.zeros(0)
    n = min(t.size for t in terms)
    return np.mean([t[:n] for t in terms], axis=0)


class EnergyCurve:
    """Means of a per-frame energy (F,) float64 over time spans, O(1) per span (cumulative sum)."""

    def __init__(self, energy: np.ndarray, *, frame_rate_hz: float) -> None:
        self.energy = np.asarray(energy, dtype=np.float64)
        self.frame_rate_hz = float(frame_rate_hz)
        self._csum = np.concatenate(([0.0], np.cumsum(self.energy)))

    def mean(self, starts_s: np.ndarray, ends_s: np.ndarray) -> np.ndarray:
        """(K,) float64 mean energy over each [starts_s[k], ends_s[k]) seconds.

        A span shorter than one frame takes the nearest frame; empty energy gives zeros.
        """
        starts = np.atleast_1d(np.asarray(starts_s, dtype=np.float64))
        ends = np.atleast_1d(np.asarray(ends_s, dtype=np.float64))
        n = self.energy.size
        if n == 0:
            return np.zeros(starts.shape)
        i0 = np.clip(np.floor(starts * self.frame_rate_hz).astype(np.int64), 0, n - 1)
        i1 = np.clip(np.ceil(ends * self.frame_rate_hz).astype(np.int64), i0 + 1, n)
        return (self._csum[i1] - self._csum[i0]) / (i1 - i0)

    def mean1(self, start_s: float, end_s: float) -> float:
        """Mean energy over one span [start_s, end_s) seconds."""
        return float(self.mean(np.array([start_s]), np.array([end_s]))[0])


def span_energy(energy: np.ndarray, *, frame_rate_hz: float, starts_s: np.ndarray, ends_s: np.ndarray) -> np.ndarray:
    """(K,) float64 mean of ``energy`` (F,) over each [starts_s[k], ends_s[k]) in seconds."""
    return EnergyCurve(energy, frame_rate_hz=frame_rate_hz).mean(starts_s, ends_s)


@dataclass(frozen=True)
class EnergyScale:
    """Per-song thresholds mapping an energy value to a level 1..3."""

    low: float
    high: float
    flat: bool = False

    def level(self, value: float) -> int:
        """Level 1 (below ``low``), 2, or 3 (at or above ``high``); always 2 for a flat song."""
        if self.flat:
            return 2
        if value < self.low:
            return 1
        return 3 if value >= self.high else 2

    def levels(self, values: np.ndarray) -> np.ndarray:
        """(K,) int64 levels of (K,) ``values``."""
        return np.asarray([self.level(float(v)) for v in np.asarray(values).ravel()], dtype=np.int64)


def energy_scale(values: np.ndarray, *, flat_spread: float = 0.08) -> EnergyScale:
    """Tercile thresholds of ``values`` (K,) (e.g. per-beat energies of one song).

    ``flat`` when fewer than 3 values or the 10-90 % spread is below ``flat_spread``
    (in frame-energy units, where 1.0 is the song's 95th-percentile loudness).
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size < 3:
        return EnergyScale(low=0.0, high=0.0, flat=True)
    p10, low, high, p90 = np.percentile(v, [10, 100 / 3, 200 / 3, 90])
    return EnergyScale(low=float(low), high=float(high), flat=bool(p90 - p10 < flat_spread))
