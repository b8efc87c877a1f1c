"""The beat grid a dance is built on: beats, bars and the fallbacks when beats are missing.

The audio stage gives beats and downbeats (seed 002 §2.1, Ellis DP eq. 6-8). This module
turns them into a clean grid: finite, strictly increasing, inside the song, with every
downbeat snapped to a beat index. When the song has fewer than two beats it falls back to
a steady grid from the tempo estimate, phased on the onset envelope, when that grid lines up
with the music (GRID_FIT_MIN) and without its beats in quiet passages; otherwise (or without a
usable tempo) there is no grid at all and the choreography plays an idle sway.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from robodance.types import MusicAnalysis

log = logging.getLogger(__name__)

#: Tempi outside this range are treated as "no tempo" for the steady-grid fallback.
MIN_TEMPO_BPM = 30.0
MAX_TEMPO_BPM = 300.0
#: The steady-grid fallback is danced only when its beats carry at least this times the mean onset
#: strength of the same grid over 16 phases: a tempo the music keeps. (Session 11, cc-recordings: the
#: solo trumpet's grid 2.2, the humpback whale's 1.06 and Hungarian Dance No. 5's 1.16, a full routine
#: on a grid the music did not follow; songs with tracked beats 2.2-4.3.)
GRID_FIT_MIN = 1.5


@dataclass(frozen=True, eq=False)
class BeatGrid:
    """Beats and bars of one song.

    beats_s: (B,) float64 seconds, strictly increasing, inside [0, duration].
    downbeat_index: (D,) int64 indices into ``beats_s``, strictly increasing (bar starts).
    source: "analysis" (the song's beats), "tempo" (steady grid from the tempo estimate)
    or "none" (no beats, no usable tempo; B may be 0).
    notes: human-readable warnings about what was repaired or assumed.
    """

    beats_s: np.ndarray
    downbeat_index: np.ndarray
    beats_per_bar: int
    source: str
    notes: tuple[str, ...] = ()

    @property
    def n_beats(self) -> int:
        return int(self.beats_s.shape[0])

    @property
    def downbeats_s(self) -> np.ndarray:
        """(D,) float64 seconds of the bar starts."""
        return self.beats_s[self.downbeat_index]

    def is_downbeat(self) -> np.ndarray:
        """(B,) bool, True where a bar starts."""
        mask = np.zeros(self.n_beats, dtype=bool)
        mask[self.downbeat_index] = True
        return mask

    def beat_periods_s(self) -> np.ndarray:
        """(B-1,) float64 inter-beat intervals in seconds."""
        return np.diff(self.beats_s)


def _onset_at(analysis: MusicAnalysis, times_s: np.ndarray) -> np.ndarray:
    """(N,) float64 onset strength sampled at the nearest feature frame of ``times_s``."""
    onset = np.asarray(analysis.onset_strength, dtype=np.float64)
    if onset.size == 0 or not np.isfinite(analysis.frame_rate_hz) or analysis.frame_rate_hz <= 0:
        return np.zeros(len(times_s))
    idx = np.clip(np.rint(np.asarray(times_s) * analysis.frame_rate_hz).astype(np.int64), 0, onset.size - 1)
    vals = onset[idx]
    return np.where(np.isfinite(vals), vals, 0.0)


def _clean_times(times_s: np.ndarray, duration_s: float, what: str, notes: list[str]) -> np.ndarray:
    """Finite, inside [0, duration], sorted, de-duplicated (1 ms) copy of ``times_s``."""
    t = np.asarray(times_s, dtype=np.float64).ravel()
    keep = np.isfinite(t) & (t >= 0.0) & (t <= duration_s + 1e-9)
    t = np.sort(t[keep])
    if t.size > 1:
        t = t[np.concatenate(([True], np.diff(t) > 1e-3))]
    dropped = int(np.asarray(times_s).size) - int(t.size)
    if dropped:
        msg = f"dropped {dropped} {what} that were non-finite, outside 0..{duration_s:.2f} s or duplicated"
        notes.append(msg)
        log.warning(msg)
    return t


def _steady_grid(analysis: MusicAnalysis, beats: np.ndarray, period_s: float) -> tuple[np.ndarray, float]:
    """(B,) float64 steady beat grid of ``period_s`` covering the song, and how well it fits.

    Anchored on the one known beat if there is one, else phased to maximise the mean
    onset strength at the grid points (16 candidate phases). The fit is the grid's mean onset
    strength over the mean of the 16 phases' (1: no better than chance; nan without onsets).
    """
    dur = analysis.duration_s
    phases = (np.arange(16) / 16.0) * period_s
    scores = np.array([_onset_at(analysis, np.arange(p, dur + 1e-9, period_s)).mean() if p <= dur else np.nan
                       for p in phases])
    if beats.size:
        t0 = beats[0] - np.floor(beats[0] / period_s) * period_s
    else:
        t0 = float(phases[int(np.nanargmax(scores))]) if np.isfinite(scores).any() else 0.0
    grid = np.arange(t0, dur + 1e-9, period_s)
    mean = float(np.nanmean(scores)) if np.isfinite(scores).any() else 0.0
    fit = float(_onset_at(analysis, grid).mean() / mean) if mean > 0 and grid.size else float("nan")
    return grid, fit


def audible(analysis: MusicAnalysis, times_s: np.ndarray) -> np.ndarray:
    """(N,) bool: the music is audible at each time, by the beat trackers' own quiet rule
    (robodance.audio.beats.loud_frames: within QUIET_DB of the loudest, smoothed); all True
    without a usable loudness envelope. No dancing through silence."""
    from robodance.audio.beats import loud_frames

    rms = np.asarray(analysis.rms, dtype=np.float64)
    fr = float(analysis.frame_rate_hz)
    if rms.size == 0 or not np.isfinite(rms).all() or not (np.isfinite(fr) and fr > 0) or rms.max() <= 0:
        return np.ones(len(times_s), dtype=bool)
    return loud_frames(np.rint(np.asarray(times_s) * fr).astype(np.int64), rms)


def _downbeat_indices(analysis: MusicAnalysis, beats: np.ndarray, beats_per_bar: int,
                      use_given: bool, notes: list[str]) -> np.ndarray:
    """(D,) int64 bar-start indices into ``beats``.

    Given downbeats are snapped to the nearest beat (within a quarter beat); gaps longer
    than 1.5 bars between them, and the tail after the last one, are filled every
    ``beats_per_bar`` beats. Without usable downbeats the bar phase is the one whose
    beats carry the most onset strength.
    """
    n = beats.size
    bpb = beats_per_bar
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    idx = np.zeros(0, dtype=np.int64)
    if use_given and n >= 2:
        down = _clean_times(analysis.downbeats_s, analysis.duration_s, "downbeats", notes)
        if down.size:
            tol = 0.25 * float(np.median(np.diff(beats)))
            pos = np.clip(np.searchsorted(beats, down), 1, n - 1)
            nearest = np.where(np.abs(beats[pos - 1] - down) <= np.abs(beats[pos] - down), pos - 1, pos)
            ok = np.abs(beats[nearest] - down) <= tol
            idx = np.unique(nearest[ok]).astype(np.int64)
            if (~ok).any():
                msg = f"{int((~ok).sum())} downbeats are not within a quarter beat of any beat; ignored"
                notes.append(msg)
                log.warning(msg)
    if idx.size == 0:
        phase_scores = [_onset_at(analysis, beats[p::beats_per_bar]).mean() for p in range(min(beats_per_bar, n))]
        phase = int(np.argmax(phase_scores))
        if use_given:
            msg = f"no usable downbeats; assuming bars of {beats_per_bar} beats starting at beat {phase}"
            notes.append(msg)
            log.info(msg)
        return np.arange(phase, n, beats_per_bar, dtype=np.int64)
    # Fill missed downbeats inside long gaps, before the first and after the last given one,
    # every beats_per_bar beats (no sliver bar shorter than half a bar before a given one).
    marks = [int(i) for i in idx]
    filled: list[int] = []
    k = marks[0] - bpb
    if marks[0] > 1.5 * bpb:
        while k >= 0:
            filled.append(k)
            k -= bpb
    for a, b in zip(marks, marks[1:] + [n]):
        filled.append(a)
        tail = b == n
        if tail or b - a > 1.5 * bpb:
            stop = n if tail else b - (bpb + 1) // 2 + 1
            k = a + bpb
            while k < stop:
                filled.append(k)
                k += bpb
    return np.unique(np.asarray(filled, dtype=np.int64))


def beat_grid(analysis: MusicAnalysis, *, tempo_fallback: bool = True) -> BeatGrid:
    """Clean beat grid of ``analysis`` with bar starts, falling back when beats are missing.

    Fallbacks (each logged as a warning and listed in ``BeatGrid.notes``):
    fewer than 2 beats and a tempo in 30-300 bpm (and ``tempo_fallback``) -> a steady
    grid at that tempo, when it lines up with the onsets (GRID_FIT_MIN; its beats in quiet
    passages dropped); otherwise ``source="none"`` (the choreography plays an idle sway).
    Tempo changes need no special case: the grid is the song's own beat times and every
    later step works with local inter-beat intervals.
    """
    notes: list[str] = []
    bpb = int(analysis.beats_per_bar) if int(analysis.beats_per_bar) >= 1 else 4
    if bpb != analysis.beats_per_bar:
        notes.append(f"beats_per_bar={analysis.beats_per_bar!r} is not a positive integer; using 4")
        log.warning(notes[-1])
    beats = _clean_times(analysis.beats_s, analysis.duration_s, "beats", notes)
    source = "analysis"
    if beats.size < 2:
        tempo = float(analysis.tempo_bpm)
        usable = tempo_fallback and np.isfinite(tempo) and MIN_TEMPO_BPM <= tempo <= MAX_TEMPO_BPM
        steady, fit = _steady_grid(analysis, beats, 60.0 / tempo) if usable else (beats, float("nan"))
        fits = usable and fit >= GRID_FIT_MIN
        loud = audible(analysis, steady) if fits else np.zeros(0, dtype=bool)
        if loud.sum() >= 2:
            # bars are counted on the whole steady grid, then its beats in quiet passages dropped (a gap
            # that is not whole bars shifted every bar after it: review)
            down = _downbeat_indices(analysis, steady, bpb, use_given=False, notes=[])
            keep = np.flatnonzero(loud)
            beats = steady[keep]
            source = "tempo"
            msg = (f"the song has fewer than 2 beats; dancing on a steady grid at {tempo:.1f} bpm "
                   f"({beats.size} beats" + (f"; {int((~loud).sum())} in quiet passages dropped" if (~loud).any() else "")
                   + ")")
            notes.append(msg)
            log.warning(msg)
            bar = np.searchsorted(keep, down[np.isin(down, keep)])
            if bar.size == 0:
                bar = np.arange(0, beats.size, bpb)
            return BeatGrid(beats_s=beats, downbeat_index=bar.astype(np.int64), beats_per_bar=bpb, source=source,
                            notes=tuple(notes))
        elif fits:
            beats = np.zeros(0)
            source = "none"
            msg = (f"the song has fewer than 2 beats and is too quiet for a steady grid at {tempo:.1f} bpm; "
                   "the robot will only sway gently")
        elif usable:
            beats = np.zeros(0)
            source = "none"
            msg = (f"the song has no steady beat (a steady grid at {tempo:.1f} bpm lines up with its onsets "
                   + (f"only {fit:.2f}x" if np.isfinite(fit) else "no")
                   + f" better than chance, {GRID_FIT_MIN:g}x needed); the robot will only sway gently")
        elif not tempo_fallback:
            beats = np.zeros(0)
            source = "none"
            msg = "the song has fewer than 2 beats; the robot will only sway gently"
        else:
            beats = np.zeros(0)
            source = "none"
            msg = (f"the song has fewer than 2 beats and no usable tempo ({tempo!r} bpm, expected "
                   f"{MIN_TEMPO_BPM:.0f}-{MAX_TEMPO_BPM:.0f}); the robot will only sway gently")
        notes.append(msg)
        log.warning(msg)
    down = _downbeat_indices(analysis, beats, bpb, use_given=(source == "analysis"), notes=notes)
    return BeatGrid(beats_s=beats, downbeat_index=down, beats_per_bar=bpb, source=source, notes=tuple(notes))
