"""Beat, tempo and downbeat tracking on an onset-strength envelope.

numpy/scipy only (no numba JIT): every function takes frame-rate-explicit arrays.
The pipeline, called by :func:`robodance.audio.analysis.analyze`:

1. **Onset envelopes** (:func:`band_onset_envelopes`): half-wave rectified
   log-mel spectral flux, averaged over all mel bands and over the low band
   (< 250 Hz: bass and kick), each detrended by a 1 s moving average.
2. **Tempo** (:func:`estimate_tempo`): the product of a Fourier tempogram and an
   autocorrelation tempogram, both averaged over ~9 s windows, times a dance
   tempo prior (flat from 70 to 170 bpm, log-Gaussian tails). The Fourier part
   has energy only at harmonics of the pulse (it rejects the 3:2 and 2:3 errors
   an autocorrelation makes when the eighth-note level is strong, because 2/3 of
   a beat is no harmonic of the tatum); the autocorrelation part has energy only
   at multiples of the pulse period (it rejects the tatum the Fourier part
   prefers); a broad preference for ~120 bpm breaks near-ties between
   metrical levels. The idea of combining the two is from G. Peeters, "Template-based
   estimation of time-varying tempo", EURASIP J. Adv. Signal Process. 2007.
3. **Beats** (:func:`dp_beats`): Ellis's dynamic programming, seed 002 eq. 6-8:
   ``C*(t) = O(t) + max_tau { alpha * F(t - tau, tau_p(t)) + C*(tau) }``, where the
   ideal interval tau_p(t) follows a local tempo curve
   (:func:`local_period_frames`: the tempogram peak within +-20 % of the global
   tempo in each window), so a tight alpha (300) holds the phase through
   sections with louder off-beats without losing a tempo change; with
   ``F(dt, tau) = -(log(dt / tau))**2`` (D. Ellis, "Beat tracking by dynamic
   programming", J. New Music Res. 2007; the seed's typesetting drops the
   square, which the method needs so that too short and too long intervals are
   both penalised).
4. **Phase** (:func:`choose_phase`): the DP path maximises broadband onset
   energy, which locks onto the off-beat when off-beats are louder (hi-hats,
   "oom-pah" accompaniment, accented swung eighths). Swing is detected from
   where the in-beat onsets sit (1/3 or 2/3 of the interval rather than 1/2):
   the long note of a swung pair starts on the beat, so the path moves by 1/3
   beat when the onsets follow it at 1/3. Otherwise the path and the path
   shifted by half a beat are compared on a beat salience that counts the low
   band twice (bass and kick mark the beat in most dance music).
5. **Downbeats** (:func:`estimate_downbeats`): beat-synchronous bass-harmony
   (bass chroma) change; the meter (3 or 4 beats per bar) is the lag of the
   larger autocorrelation of that sequence (lags 3+6 against 4+8), the bar
   phase is the beat position with the largest mean accent.
6. **No beat**: when the tempogram's periodicity is not significantly above
   what white noise gives (noise, whale song, free-time or strongly rubato
   music) no beats are returned rather than a forced grid.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import uniform_filter1d

log = logging.getLogger(__name__)

#: Tempo search range, bpm.
MIN_TEMPO_BPM = 40.0
MAX_TEMPO_BPM = 240.0
#: The dance tempo prior is flat on this range (bpm) with log-Gaussian tails.
PRIOR_FLAT_BPM = (70.0, 170.0)
PRIOR_TAIL_OCTAVES = 0.15
#: Preferred tempo (log-normal centre, bpm) and its std in octaves.
PREFERRED_BPM = 120.0
PREFERRED_OCTAVES = 1.0
#: Ellis DP tightness alpha (seed 002 eq. 6), on an envelope of unit std.
DP_TIGHTNESS = 300.0
#: Local tempo may deviate this much (relative) from the global tempo.
LOCAL_TEMPO_RANGE = 0.2
#: Low band (Hz) whose onsets count extra for the beat phase and downbeats.
LOW_BAND_HZ = 250.0
LOW_BAND_WEIGHT = 2.0
#: A beat needs periodicity this many standard errors above what noise gives.
MIN_BEAT_SIGNIFICANCE = 5.0
#: Onsets at 1/3 or 2/3 of the beat this much stronger than at 1/2 mean swing.
SWING_RATIO = 1.5
#: Beats in passages quieter than this (dB below the song's loudest frame) are dropped.
QUIET_DB = 40.0

_TEMPO_WINDOW_S = 8.9
_TEMPO_HOP_S = 1.0
_N_TEMPO_BINS = 600


@dataclass(frozen=True, eq=False)
class TempoEstimate:
    """Global tempo of a song.

    tempo_bpm: the chosen beat rate. confidence: 0..1, the mean normalised
    autocorrelation at the beat period (steady music 0.3-0.8). significance:
    confidence divided by its standard error for white noise,
    ``1 / sqrt(window_frames * n_independent_windows)``; noise gives < ~4.
    """

    tempo_bpm: float
    confidence: float
    significance: float
    tempograms: Tempograms | None = None


@dataclass(frozen=True)
class BeatResult:
    """Beats of a song. beat_frames: (B,) int64 frame indices, increasing."""

    beat_frames: np.ndarray
    tempo: TempoEstimate
    phase_correction: str       # "none" | "swing" | "half"


def detrend(envelope: np.ndarray, *, frame_rate_hz: float, window_s: float = 1.0) -> np.ndarray:
    """Subtract a moving average (``window_s`` s) and half-wave rectify; (F,) float64."""
    w = max(1, round(window_s * frame_rate_hz))
    m = uniform_filter1d(envelope.astype(np.float64), w, mode="nearest")
    return np.maximum(envelope - m, 0.0)


def unit_std(x: np.ndarray) -> np.ndarray:
    """Scale to unit standard deviation (unchanged if constant)."""
    s = float(np.std(x))
    return x / s if s > 0 else x.astype(np.float64)


def band_onset_envelopes(
    log_mel_db: np.ndarray, *, mel_frequencies_hz: np.ndarray, frame_rate_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """Broadband and low-band onset envelopes from a log-mel spectrogram.

    log_mel_db: (n_mels, F) float log power in dB (floored 80 dB below its max).
    mel_frequencies_hz: (n_mels,) band centre frequencies.
    Returns ``(all_band, low_band)``: two (F,) float64 envelopes, detrended,
    unit standard deviation, >= 0. Frame i is the flux from frame i-1 to i
    (a log-compressed spectral flux, cf. seed 002 eq. 4).
    """
    flux = np.maximum(np.diff(log_mel_db, axis=1, prepend=log_mel_db[:, :1]), 0.0)
    low = mel_frequencies_hz < LOW_BAND_HZ
    if not np.any(low):
        low = np.zeros_like(low)
        low[0] = True
    o_all = unit_std(detrend(flux.mean(axis=0), frame_rate_hz=frame_rate_hz))
    o_low = unit_std(detrend(flux[low].mean(axis=0), frame_rate_hz=frame_rate_hz))
    return o_all, o_low


def _windows(n: int, *, frame_rate_hz: float) -> tuple[int, list[int]]:
    w = min(n, round(_TEMPO_WINDOW_S * frame_rate_hz))
    h = max(1, round(_TEMPO_HOP_S * frame_rate_hz))
    starts = list(range(0, n - w + 1, h)) or [0]
    return w, starts


def tempo_prior(tempi_bpm: np.ndarray, *, preferred: bool = True,
                flat_bpm: tuple[float, float] | None = None) -> np.ndarray:
    """Dance tempo prior on a tempo grid ((K,) bpm -> (K,) weights in 0..1).

    The dance range PRIOR_FLAT_BPM with log-Gaussian tails (PRIOR_TAIL_OCTAVES),
    times (if ``preferred``) a broad log-normal around the preferred tempo
    PREFERRED_BPM with PREFERRED_OCTAVES std (the resonance of human tapping
    near 120 bpm, D. Moelants, "Preferred tempo reconsidered", ICMPC 2002; the
    same default as librosa's tempo estimator), which only decides between
    metrical levels the tempograms find about equally strong. Zero outside
    MIN_TEMPO_BPM..MAX_TEMPO_BPM. ``flat_bpm`` replaces PRIOR_FLAT_BPM (the learned path's prior).
    """
    flat = PRIOR_FLAT_BPM if flat_bpm is None else flat_bpm
    lg = np.log2(tempi_bpm)
    lo, hi = np.log2(flat[0]), np.log2(flat[1])
    d = np.where(lg < lo, lo - lg, np.where(lg > hi, lg - hi, 0.0))
    p = np.exp(-0.5 * (d / PRIOR_TAIL_OCTAVES) ** 2)
    if preferred:
        p = p * np.exp(-0.5 * ((lg - np.log2(PREFERRED_BPM)) / PREFERRED_OCTAVES) ** 2)
    p[(tempi_bpm < MIN_TEMPO_BPM) | (tempi_bpm > MAX_TEMPO_BPM)] = 0.0
    return p


@dataclass(frozen=True, eq=False)
class Tempograms:
    """Windowed Fourier and autocorrelation tempograms of an onset envelope.

    tempi_bpm: (K,) log-spaced grid 30-300 bpm. fourier, acf: (K, W) float64,
    one column per ~9 s Hann window (hop 1 s): DFT magnitude at each tempo, and
    autocorrelation (normalised to 1 at lag 0) at each tempo's lag, clipped at
    0. centres_frames: (W,) centre frame of each window.
    """

    tempi_bpm: np.ndarray
    fourier: np.ndarray
    acf: np.ndarray
    centres_frames: np.ndarray
    window_frames: int


def tempograms(onset: np.ndarray, *, frame_rate_hz: float) -> Tempograms:
    """Fourier and autocorrelation tempograms of ``onset`` ((F,) float), see :class:`Tempograms`."""
    tempi = np.exp(np.linspace(np.log(30.0), np.log(300.0), _N_TEMPO_BINS))
    x = onset.astype(np.float64)
    w, starts = _windows(x.size, frame_rate_hz=frame_rate_hz)
    win = np.hanning(w)
    segs = np.stack([x[s:s + w] for s in starts], axis=1)              # (w, n_win)
    segs = (segs - segs.mean(axis=0, keepdims=True)) * win[:, None]
    # Fourier tempogram at exactly the grid tempi.
    cyc_per_frame = tempi / 60.0 / frame_rate_hz
    basis = np.exp(-2j * np.pi * np.outer(cyc_per_frame, np.arange(w)))  # (n_bins, w)
    fourier = np.abs(basis @ segs)
    # Autocorrelation tempogram via FFT.
    nfft = 1 << int(np.ceil(np.log2(2 * w)))
    spec = np.fft.rfft(segs, n=nfft, axis=0)
    ac = np.fft.irfft(np.abs(spec) ** 2, n=nfft, axis=0)[:w]
    ac0 = ac[0:1]
    ac = np.where(ac0 > 0, ac / np.where(ac0 > 0, ac0, 1.0), 0.0)
    lags = 60.0 * frame_rate_hz / tempi
    i = np.floor(lags).astype(int)
    frac = (lags - i)[:, None]
    valid = (i + 1 < w)[:, None]
    i = np.clip(i, 0, w - 2)
    acf = np.where(valid, ac[i] * (1 - frac) + ac[i + 1] * frac, 0.0)
    centres = np.asarray(starts, dtype=np.float64) + w / 2.0
    return Tempograms(tempi_bpm=tempi, fourier=fourier, acf=np.maximum(acf, 0.0), centres_frames=centres,
                      window_frames=w)


def local_period_frames(
    tg: Tempograms, *, tempo_bpm: float, n_frames: int, frame_rate_hz: float, max_dev: float = LOCAL_TEMPO_RANGE
) -> np.ndarray:
    """(n_frames,) float64 local beat period in frames, following tempo changes.

    In each tempogram window the Fourier x autocorrelation product is searched
    within ``tempo_bpm * [1 / (1 + max_dev), 1 + max_dev]`` (the metrical level
    stays the global one); the per-window tempi are median-filtered over 5
    windows and linearly interpolated to every frame.
    """
    t = tg.tempi_bpm
    band = (t >= tempo_bpm / (1 + max_dev)) & (t <= tempo_bpm * (1 + max_dev))
    if not np.any(band) or tg.fourier.shape[1] < 2:
        return np.full(n_frames, 60.0 * frame_rate_hz / tempo_bpm)
    prod = tg.fourier[band] * tg.acf[band]
    # A gentle pull towards the global tempo keeps empty windows from wandering.
    pull = np.exp(-0.5 * (np.log2(t[band] / tempo_bpm) / 0.1) ** 2)[:, None]
    local = t[band][np.argmax(prod * pull, axis=0)]
    if local.size >= 5:
        from scipy.signal import medfilt

        local = medfilt(local, 5)
    periods = 60.0 * frame_rate_hz / local
    return np.interp(np.arange(n_frames), tg.centres_frames, periods)


def estimate_tempo(onset: np.ndarray, *, frame_rate_hz: float, preferred: bool = True,
                   flat_bpm: tuple[float, float] | None = None) -> TempoEstimate:
    """Global tempo from the Fourier x autocorrelation tempogram product and the dance prior.

    onset: (F,) float onset envelope at ``frame_rate_hz``. The tempograms are
    kept in the result (``tempograms``) for :func:`local_period_frames`.
    ``preferred``, ``flat_bpm``: the prior's options (:func:`tempo_prior`).
    """
    tg = tempograms(onset, frame_rate_hz=frame_rate_hz)
    tempi, fourier, acf = tg.tempi_bpm, tg.fourier.mean(axis=1), tg.acf.mean(axis=1)
    f_max, a_max = float(fourier.max()), float(acf.max())
    if f_max <= 0 or a_max <= 0:
        return TempoEstimate(tempo_bpm=120.0, confidence=0.0, significance=0.0, tempograms=tg)
    score = (fourier / f_max) * (acf / a_max) * tempo_prior(tempi, preferred=preferred, flat_bpm=flat_bpm)
    k = int(np.argmax(score))
    # Parabolic refinement on the log-tempo grid.
    tempo = float(tempi[k])
    if 0 < k < tempi.size - 1:
        a, b, c = score[k - 1], score[k], score[k + 1]
        den = a - 2 * b + c
        if den < 0:
            delta = 0.5 * (a - c) / den
            step = np.log(tempi[1] / tempi[0])
            tempo = float(np.exp(np.log(tempi[k]) + delta * step))
    conf = float(np.clip(acf[k], 0.0, 1.0))
    w, _ = _windows(onset.size, frame_rate_hz=frame_rate_hz)
    n_independent = max(1.0, onset.size / max(w, 1))
    stderr = 1.0 / np.sqrt(max(w, 1) * n_independent)
    return TempoEstimate(tempo_bpm=tempo, confidence=conf, significance=conf / stderr, tempograms=tg)


def dp_beats(
    onset: np.ndarray, *, period_frames: float | np.ndarray, tightness: float = DP_TIGHTNESS
) -> np.ndarray:
    """Ellis dynamic-programming beat tracker, seed 002 eq. 6-8.

    onset: (F,) float envelope O(t), unit std. period_frames: ideal beat interval
    tau_p in frames, a scalar or (F,) per frame (a local tempo curve). Maximises
    ``sum O(t_i) + alpha * sum F(t_i - t_{i-1}, tau_p(t_i))`` with
    ``F(dt, tau) = -(log(dt / tau))**2`` and alpha = ``tightness``, by the
    recursion of eq. 8 over predecessors in [tau_p / 2, 2 tau_p].
    Returns (B,) int64 increasing beat frames.
    """
    o = np.asarray(onset, dtype=np.float64)
    n = o.size
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    p = np.broadcast_to(np.asarray(period_frames, dtype=np.float64), (n,))
    offs = np.arange(max(1, int(np.floor(p.min() / 2))), int(np.ceil(2 * p.max())) + 1)
    log_offs = np.log(offs)
    # Penalty rows per period quantised to 1/16 frame (the period changes slowly).
    q = np.round(p * 16.0).astype(np.int64)
    rows: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    score = o.copy()
    back = np.full(n, -1, dtype=np.int64)
    for t in range(int(offs[0]), n):
        key = int(q[t])
        row = rows.get(key)
        if row is None:
            pq = key / 16.0
            ok = (offs >= pq / 2) & (offs <= 2 * pq)
            row = (offs[ok], -tightness * (log_offs[ok] - np.log(pq)) ** 2)
            rows[key] = row
        o_k, pen = row
        if o_k.size == 0 or t < o_k[0]:
            continue
        prev = t - o_k
        if prev[-1] < 0:
            valid = prev >= 0
            prev, pen = prev[valid], pen[valid]
        cand = score[prev] + pen
        j = int(np.argmax(cand))
        if cand[j] > 0:
            score[t] = o[t] + cand[j]
            back[t] = prev[j]
    tail = np.arange(max(0, n - round(float(p[-1]))), n)
    t = int(tail[np.argmax(score[tail])])
    beats = [t]
    while back[t] >= 0:
        t = int(back[t])
        beats.append(t)
    return np.asarray(beats[::-1], dtype=np.int64)


def _peak_near(x: np.ndarray, frames: np.ndarray, *, before: int = 1, after: int = 2) -> np.ndarray:
    """(len(frames),) max of x in [f - before, f + after] for each frame."""
    if frames.size == 0:
        return np.zeros(0)
    idx = np.clip(frames[:, None] + np.arange(-before, after + 1)[None, :], 0, x.size - 1)
    return x[idx].max(axis=1)


def choose_phase(
    beat_frames: np.ndarray, *, onset: np.ndarray, salience: np.ndarray, swing_ratio: float = SWING_RATIO
) -> tuple[np.ndarray, str]:
    """Correct the DP path's phase: swung off-beat, or straight off-beat.

    beat_frames: (B,) int frames from :func:`dp_beats`. onset: (F,) broadband
    envelope. salience: (F,) beat salience (all-band + weighted low-band onset).

    1. Swing: in a swung rhythm the beat starts the long note and the off-beat
       eighth sits 2/3 through the beat, so a path on the beats sees onsets at
       +2/3 of each interval, a path on the swung off-beats sees them at +1/3.
       If onsets at +1/3 or +2/3 beat exceed ``swing_ratio`` times those at
       +1/2 (the music swings) and +1/3 wins, the path moves by 1/3 beat.
    2. Otherwise the path and the path shifted by half a beat are compared on
       ``salience``; the stronger one wins.

    Returns ``(frames, correction)`` with correction "none", "swing" or "half".
    """
    if beat_frames.size < 4:
        return beat_frames, "none"
    b = beat_frames
    iv = np.diff(b).astype(np.float64)
    at = {k: np.round(b[:-1] + iv * k).astype(np.int64) for k in (1 / 3, 1 / 2, 2 / 3)}
    e13, e12, e23 = (float(_peak_near(onset, at[k], before=1, after=1).mean()) for k in (1 / 3, 1 / 2, 2 / 3))
    if max(e13, e23) > swing_ratio * e12 and e13 > e23:
        return at[1 / 3], "swing"
    on = float(_peak_near(salience, b).mean())
    off = float(_peak_near(salience, at[1 / 2]).mean())
    if off > on:
        return at[1 / 2], "half"
    return b, "none"


def loud_frames(frames: np.ndarray, rms: np.ndarray, *, quiet_db: float = QUIET_DB) -> np.ndarray:
    """(N,) bool: the RMS around each frame (~0.5 s smoothing) is within ``quiet_db`` dB of the song's
    loudest frame. rms: (F,) float RMS envelope on the frames' grid, with a positive peak."""
    smooth = uniform_filter1d(np.asarray(rms, dtype=np.float64), 21, mode="nearest")
    level_db = 20 * np.log10(np.maximum(smooth[np.clip(frames, 0, rms.size - 1)], 1e-12) / float(np.max(rms)))
    return level_db > -quiet_db


def drop_quiet_beats(beat_frames: np.ndarray, rms: np.ndarray, *, quiet_db: float = QUIET_DB) -> np.ndarray:
    """Remove beats in passages more than ``quiet_db`` dB below the song's loudest frame.

    rms: (F,) float RMS envelope on the same frame grid.
    """
    if beat_frames.size == 0:
        return beat_frames
    if float(rms.max()) <= 0:
        return beat_frames[:0]
    return beat_frames[loud_frames(beat_frames, rms, quiet_db=quiet_db)]


def trim_weak_ends(beat_frames: np.ndarray, onset: np.ndarray, *, ratio: float = 0.5, run: int = 1) -> np.ndarray:
    """Drop leading and trailing beats whose onset is below ``ratio`` x the RMS beat onset.

    The DP path runs on through a fade-out or a ringing last chord; a beat with
    no onset at either end of the song is not heard as a beat. (librosa's
    beat_track trims the same way, with a smoothed envelope.) With ``run`` > 1 the
    first and last kept beats must start/end a run of ``run`` strong beats (an
    isolated strong onset in a ringing tail is not a beat).
    """
    if beat_frames.size < 3:
        return beat_frames
    v = _peak_near(onset, beat_frames)
    thr = ratio * float(np.sqrt(np.mean(v ** 2)))
    ok = v >= thr
    if run > 1:
        win = np.convolve(ok.astype(int), np.ones(run, dtype=int), mode="valid") == run   # ok[i:i+run] all
        starts = np.flatnonzero(win)
        if starts.size == 0:
            return beat_frames[:0]
        return beat_frames[starts[0]:starts[-1] + run]
    strong = np.flatnonzero(ok)
    if strong.size == 0:
        return beat_frames[:0]
    return beat_frames[strong[0]:strong[-1] + 1]


def track_beats(
    onset_all: np.ndarray,
    onset_low: np.ndarray,
    rms: np.ndarray,
    *,
    frame_rate_hz: float,
) -> BeatResult:
    """Tempo, DP beats, phase choice and quiet-passage trimming (module docstring steps 2-4, 6).

    onset_all, onset_low, rms: (F,) float on one frame grid at ``frame_rate_hz``.
    """
    tempo = estimate_tempo(onset_all, frame_rate_hz=frame_rate_hz)
    empty = np.zeros(0, dtype=np.int64)
    if tempo.significance < MIN_BEAT_SIGNIFICANCE:
        log.info("no steady beat (periodicity significance %.1f < %.1f)", tempo.significance, MIN_BEAT_SIGNIFICANCE)
        return BeatResult(beat_frames=empty, tempo=tempo, phase_correction="none")
    period = local_period_frames(tempo.tempograms, tempo_bpm=tempo.tempo_bpm, n_frames=onset_all.size,
                                 frame_rate_hz=frame_rate_hz)
    frames = dp_beats(onset_all, period_frames=period)
    salience = onset_all + LOW_BAND_WEIGHT * onset_low
    frames, correction = choose_phase(frames, onset=onset_all, salience=salience)
    frames = trim_weak_ends(frames, onset_all)
    frames = drop_quiet_beats(frames, rms)
    return BeatResult(beat_frames=frames, tempo=tempo, phase_correction=correction)


def estimate_downbeats(
    beat_frames: np.ndarray,
    *,
    bass_chroma: np.ndarray,
    onset_low: np.ndarray,
    down_act: np.ndarray | None = None,
    phase: str = "global",
) -> tuple[np.ndarray, int]:
    """Choose meter (3 or 4 beats per bar) and bar phase from bass harmony changes.

    beat_frames: (B,) int beat frames. bass_chroma: (12, F) chroma of the
    spectrum below ~300 Hz (per-frame normalised; all-zero in frames without
    bass). onset_low: (F,) low-band onset.

    Harmony tends to change at bar lines, and the bass states the new chord on
    the "one" (cf. M. Goto, "An audio-based real-time beat tracking system for
    music with or without drum-sounds", J. New Music Res. 2001, which uses
    chord changes for the bar level). The accent of beat i is the cosine
    distance between the mean bass chroma of beat segment i and of segment i-1
    (z-scored), plus 0.05 x the z-scored low-band onset at the beat as a tie
    breaker for music without pitched bass. Meter: the larger of ac(3)+ac(6)
    and ac(4)+ac(8), the autocorrelation of the accent sequence. Phase: the
    position k in the bar whose beats have the largest mean accent.
    down_act: (F,) the learned network's downbeat activation, or None; given, the accent is
    z(that accent) + z(the activation's peak within +-1 frame of each beat) (session 10's study 3,
    equal weights; models/beatnet.md).
    phase: "global" (one phase for the song, as above) or "hmm" (session 11's study 4: the bar position
    of each beat by :func:`bar_positions` on p = sigmoid(z(accent)), so the phase can change mid-song).
    Returns ``(downbeat indices into beat_frames, beats_per_bar)``.
    """
    b = np.asarray(beat_frames, dtype=np.int64)
    if b.size < 8:
        return np.arange(0, b.size, 4, dtype=np.int64), 4

    def z(x: np.ndarray) -> np.ndarray:
        s = x.std()
        return (x - x.mean()) / s if s > 0 else np.zeros_like(x)

    # Segment i: the first 3/4 of beat interval i (the STFT window smears the next
    # beat's onset into the frames just before it).
    n_frames = bass_chroma.shape[1]
    ends = np.concatenate([b[1:], [min(n_frames, b[-1] + int(np.median(np.diff(b))))]])
    stops = b + np.maximum(1, np.round(0.75 * (ends - b)).astype(np.int64))
    seg = np.stack([bass_chroma[:, b[i]:max(b[i] + 1, stops[i])].mean(axis=1) for i in range(b.size)])
    norm = np.linalg.norm(seg, axis=1)
    present = norm > 1e-6
    seg = seg / np.maximum(norm, 1e-6)[:, None]
    cos_dist = 1.0 - np.sum(seg[1:] * seg[:-1], axis=1)
    # New bass harmony arriving is the accent: bass appearing counts as a full change,
    # bass vanishing or staying absent as none.
    cos_dist = np.where(present[1:] & present[:-1], cos_dist, np.where(present[1:], 1.0, 0.0))
    change = np.concatenate([[0.0], cos_dist])
    accent = z(change) + 0.05 * z(_peak_near(onset_low, b))
    if down_act is not None:
        accent = z(accent) + z(_peak_near(np.asarray(down_act, dtype=np.float64), b, before=1, after=1))

    def ac(lag: int) -> float:
        if accent.size <= lag + 2:
            return 0.0
        x = accent - accent.mean()
        return float(np.dot(x[:-lag], x[lag:]) / max(np.dot(x, x), 1e-12))

    beats_per_bar = 3 if ac(3) + ac(6) > ac(4) + ac(8) else 4
    if phase == "hmm":
        zs = z(accent)
        lp_one, lp_other = -np.logaddexp(0.0, -zs), -np.logaddexp(0.0, zs)      # log sigmoid(+-z)
        _, pos = bar_positions(lp_one, lp_other, beats_per_bar)
        return np.flatnonzero(pos == 0).astype(np.int64), beats_per_bar
    means = [accent[k::beats_per_bar].mean() for k in range(beats_per_bar)]
    k = int(np.argmax(means))
    return np.arange(k, b.size, beats_per_bar, dtype=np.int64), beats_per_bar


# --------------------------------------------------------------------------------------
# Learned activations (robodance.audio.beatnet): decoding into beats and downbeats.
# --------------------------------------------------------------------------------------

#: Beats whose activation peak is below this are "unheard"; runs of them are dropped.
ACT_BEAT_THRESHOLD = 0.15
#: A run of at least this many unheard beats is removed (silence, free time, whale song).
ACT_MIN_GAP_BEATS = 4
#: Leading/trailing beats with activation below this x the RMS beat activation are trimmed.
ACT_END_RATIO = 0.3
#: A song needs this many frames per minute with beat activation > 0.5 to be tracked at all.
ACT_MIN_PEAKS_PER_MIN = 8.0
#: The network must believe the typical tracked beat: the median beat-activation peak over the tracked
#: beats must be at least this. Below it the learned tracker reports no beats and the default tracker
#: asks the DSP tracker instead (whose own periodicity gate then decides). Chosen on the composed sets
#: (dev 80 songs, dev-x 40, beatless 30) together with the shipped checkpoint: with it 0.3-0.35 keep the
#: full dev score and leave no beatless sound with beats (0.4-0.45 drop rubato dev-x songs); with the
#: previous checkpoint 0.35-0.45 did. 0.35 works for both.
ACT_MIN_MEDIAN_BEAT = 0.35
#: Tempo prior of the learned path: flat over the range of notated beat tempi the network was trained
#: on (synth_midi: 60-210 bpm), same tails, no preference for 120 bpm (the network marks the notated
#: beat, not a tapping level). Chosen on the composed dev sets over the DSP prior (70-170 flat with the
#: 120-bpm preference): mean (F + AMLt)/2 over dev + dev-x 0.936 vs 0.931.
ACT_PRIOR_FLAT_BPM = (60.0, 210.0)
#: End beats of the learned path need a DSP onset of at least this x the RMS onset at the beats (composed
#: dev + dev-x: mean (F + AMLt)/2 0.9360 without, 0.9355 at 0.2, 0.9348 at 0.3; the composed songs have no
#: endings, so the dev sets cannot show the gain: the smallest tested value is used).
ACT_END_ONSET_RATIO = 0.2
#: DP tightness on the activation (unit std), tuned on the composed dev set.
ACT_DP_TIGHTNESS = 100.0
#: "dp" (Ellis DP along the tempogram's local tempo) or "dbn" (beat DBN, :func:`dbn_beats`); tied on the
#: dev set (F 0.931 vs 0.932), the DP is 2-3x cheaper.
ACT_DECODER = "dp"
#: The DBN searches tempi within the tempogram estimate x/÷ this factor (0: 55-215 bpm).
DBN_TEMPO_SPAN = 1.4
#: Bar lengths (beats) considered by the downbeat decoder, with log prior weights (2/4 and 6/8 are
#: reported as bars of 4 beats, like the DSP path; 2 vs 4 only changes where the choreography's phrases start).
#: 5 added in session 2, its weight chosen on the composed dev sets (dev + dev-x, 120 songs: downbeat F
#: 0.678 -> 0.691, meter right 87 % -> 89 %; -1, -2 and -3 tied, the middle one kept).
METER_LOG_PRIOR = {4: 0.0, 3: -1.0, 5: -2.0}
#: Per-beat probability that the bar pointer restarts (phase change, odd bar).
BAR_RESTART_PROB = 0.01
#: Metrical-level check of the learned path (:func:`slower_level`): when every k-th tracked beat (k = 2 or 3)
#: has a clearly stronger activation than the others (median ratio above this), the network marks the notated
#: beat at k x the tracked period and the beats are decoded again at that period. 0 disables the check.
#: Chosen on the composed dev sets with the shipped network (session 3): mean (F + AMLt)/2 on dev-s 0.858 (off)
#: -> 0.910 / 0.914 / 0.899 / 0.880 at 1.2 / 1.3 / 1.4 / 1.5; dev + dev-x 0.925 (off) -> 0.931 / 0.932 / 0.932.
ACT_LEVEL_RATIO = 1.3


def slower_level(beat_frames: np.ndarray, beat_act: np.ndarray, *, ratio: float | None = None) -> int:
    """The factor k in (1, 2, 3) by which the tracked beat period should grow, from the activation's hierarchy.

    beat_frames: (B,) int frames of the tracked beats; beat_act: (F,) float 0..1. For k = 2 and 3 the
    beats are split into k interleaved classes (every k-th beat); r_k is the largest class median
    activation over the median of the other classes' medians. A network that half-believes the
    subdivision (the eighths of a 2/4 rag, the triplet eighths of a slow 12/8 blues, the quarters of
    a 6/4 piece) marks its notated beat higher; k is the one with the larger r_k if r_k > ``ratio``,
    else 1 (``ratio`` None: ACT_LEVEL_RATIO). Needs at least 8 beats per class and a believed tracked
    grid (median activation at least ACT_MIN_MEDIAN_BEAT; a slower level picked out of a grid on weak
    peaks would pass the belief gate on the strongest of them).
    """
    ratio = ACT_LEVEL_RATIO if ratio is None else ratio
    b = np.asarray(beat_frames, dtype=np.int64)
    if ratio <= 0 or b.size < 16:
        return 1
    v = _peak_near(np.asarray(beat_act, dtype=np.float64), b, before=1, after=1)
    if float(np.median(v)) < ACT_MIN_MEDIAN_BEAT:
        return 1                # the tracked grid itself is not believed: no slower level from it
    best, best_r = 1, ratio
    for k in (2, 3):
        if b.size < 8 * k:
            continue
        m = np.array([np.median(v[p::k]) for p in range(k)])
        j = int(np.argmax(m))
        r = float(m[j] / max(float(np.median(np.delete(m, j))), 1e-3))
        if r > best_r:
            best, best_r = k, r
    return best


def level_from_activation(beat_frames: np.ndarray, beat_act: np.ndarray) -> tuple[np.ndarray, str]:
    """The DSP grid at the metrical level the learned beat activation marks (session 11's study 5, opt-in).

    beat_frames: (B,) int DSP beats; beat_act: (F,) the network's beat activation. Slower: when
    :func:`slower_level` finds every k-th beat marked, the strongest class b[p::k] is kept. Faster: when the
    activation at the midpoints between beats is believed (median >= ACT_MIN_MEDIAN_BEAT) and within
    ACT_LEVEL_RATIO of the activation at the beats, the midpoints are added. Fewer than 16 beats: unchanged.
    Returns ``(frames, what was done: "kept", "every k-th" or "doubled")``.
    """
    b = np.asarray(beat_frames, dtype=np.int64)
    if b.size < 16:
        return b, "kept"
    a = np.asarray(beat_act, dtype=np.float64)
    k = slower_level(b, a)
    if k > 1:
        v = _peak_near(a, b, before=1, after=1)
        p = int(np.argmax([np.median(v[j::k]) for j in range(k)]))
        return b[p::k], f"every {k}-th"
    mid = np.round(0.5 * (b[1:] + b[:-1])).astype(np.int64)
    v_b = float(np.median(_peak_near(a, b, before=1, after=1)))
    v_m = float(np.median(_peak_near(a, mid, before=1, after=1)))
    if v_m >= ACT_MIN_MEDIAN_BEAT and v_m > v_b / ACT_LEVEL_RATIO:
        return np.unique(np.concatenate([b, mid])), "doubled"
    return b, "kept"


def refine_peaks(frames: np.ndarray, activation: np.ndarray) -> np.ndarray:
    """Sub-frame beat positions by parabolic interpolation of the activation peak.

    frames: (B,) int beat frames; activation: (F,) float. Each frame first moves to
    the largest activation within +-1 frame, then by the vertex of the parabola
    through that frame and its neighbours (|shift| <= 0.5). Returns (B,) float64 frames.
    """
    a = np.asarray(activation, dtype=np.float64)
    n = a.size
    if frames.size == 0:
        return frames.astype(np.float64)
    f = np.asarray(frames, dtype=np.int64)
    cand = np.clip(f[:, None] + np.arange(-1, 2)[None, :], 0, n - 1)
    f = cand[np.arange(f.size), np.argmax(a[cand], axis=1)]
    lo, hi = np.clip(f - 1, 0, n - 1), np.clip(f + 1, 0, n - 1)
    y0, y1, y2 = a[lo], a[f], a[hi]
    den = y0 - 2 * y1 + y2
    shift = np.where(den < -1e-9, 0.5 * (y0 - y2) / np.where(den < -1e-9, den, -1.0), 0.0)
    return f + np.clip(shift, -0.5, 0.5)


def drop_unheard_runs(beat_frames: np.ndarray, activation: np.ndarray, *, threshold: float = ACT_BEAT_THRESHOLD,
                      min_run: int = ACT_MIN_GAP_BEATS) -> np.ndarray:
    """Remove runs of >= ``min_run`` consecutive beats whose activation peak is below ``threshold``.

    The DP bridges short gaps (a rest, a missing kick) with the tempo it has, which
    is right; a long run of beats nobody hears (silence, a free-time intro, a whale
    song) is not a beat. Leading and trailing runs of any length are removed.
    """
    if beat_frames.size == 0:
        return beat_frames
    v = _peak_near(activation, beat_frames, before=1, after=1)
    weak = v < threshold
    keep = ~weak
    i = 0
    n = weak.size
    while i < n:
        if weak[i]:
            j = i
            while j < n and weak[j]:
                j += 1
            inner = i > 0 and j < n
            if inner and (j - i) < min_run:
                keep[i:j] = True           # a short gap inside the music: keep the bridging beats
            i = j
        else:
            i += 1
    return beat_frames[keep]


def track_beats_activation(
    beat_act: np.ndarray,
    rms: np.ndarray,
    *,
    frame_rate_hz: float,
    tightness: float = ACT_DP_TIGHTNESS,
    decoder: str | None = None,
    onset: np.ndarray | None = None,
) -> tuple[BeatResult, np.ndarray]:
    """Tempo and beats from a learned beat activation (module docstring steps 2-3 and 6 on the activation).

    beat_act: (F,) float in 0..1 (:mod:`robodance.audio.beatnet`); rms: (F,) RMS.
    onset: optional (F,) DSP onset envelope; leading and trailing beats without an
    onset (below ACT_END_ONSET_RATIO x the RMS onset at the beats) are then dropped:
    the network was trained on songs cut while the music plays, so at a real ending
    (a ringing last chord, silence) it keeps predicting the beat.
    Tempo by the same Fourier x autocorrelation tempogram and prior as the DSP path
    (the activation has peaks at the beat level only, so octave errors are rarer),
    beats by the Ellis DP along the local tempo curve, then runs of unheard beats
    and quiet passages removed; when every 2nd or 3rd tracked beat is clearly the
    stronger one (:func:`slower_level`) the DP runs again at 2 or 3 x the period.
    No phase correction: the network decides the phase.
    Returns ``(result, refined)``: refined is (B,) float64 sub-frame beat positions
    (:func:`refine_peaks`).
    """
    a = np.asarray(beat_act, dtype=np.float64)
    decoder = ACT_DECODER if decoder is None else decoder
    empty = np.zeros(0, dtype=np.int64)
    tempo = estimate_tempo(a, frame_rate_hz=frame_rate_hz, preferred=False, flat_bpm=ACT_PRIOR_FLAT_BPM)
    minutes = a.size / frame_rate_hz / 60.0
    n_peaks = int(np.count_nonzero((a[1:-1] > 0.5) & (a[1:-1] >= a[:-2]) & (a[1:-1] >= a[2:])))
    if n_peaks < ACT_MIN_PEAKS_PER_MIN * max(minutes, 1.0 / 12.0) or n_peaks < 3:
        log.info("no steady beat (%d activation peaks in %.2f min)", n_peaks, minutes)
        return BeatResult(beat_frames=empty, tempo=tempo, phase_correction="none"), empty.astype(np.float64)
    period = local_period_frames(tempo.tempograms, tempo_bpm=tempo.tempo_bpm, n_frames=a.size,
                                 frame_rate_hz=frame_rate_hz)
    if decoder == "dbn":
        lo, hi = (tempo.tempo_bpm / DBN_TEMPO_SPAN, tempo.tempo_bpm * DBN_TEMPO_SPAN) if DBN_TEMPO_SPAN else (55, 215)
        pos = dbn_beats(a, frame_rate_hz=frame_rate_hz, min_bpm=lo, max_bpm=hi)
        frames = np.unique(np.clip(np.round(pos).astype(np.int64), 0, a.size - 1))
    else:
        period = local_period_frames(tempo.tempograms, tempo_bpm=tempo.tempo_bpm, n_frames=a.size,
                                     frame_rate_hz=frame_rate_hz)
        frames = dp_beats(unit_std(a), period_frames=period, tightness=tightness)
    frames = trim_weak_ends(drop_unheard_runs(frames, a), a, ratio=ACT_END_RATIO, run=2)
    k = slower_level(frames, a) if decoder != "dbn" else 1
    if k > 1:
        log.info("the activation marks every %d-th tracked beat: decoding at %d x the period", k, k)
        frames = dp_beats(unit_std(a), period_frames=period * k, tightness=tightness)
        frames = trim_weak_ends(drop_unheard_runs(frames, a), a, ratio=ACT_END_RATIO, run=2)
    if onset is not None:
        frames = trim_weak_ends(frames, np.asarray(onset, dtype=np.float64), ratio=ACT_END_ONSET_RATIO)
    frames = drop_quiet_beats(frames, rms)
    return BeatResult(beat_frames=frames, tempo=tempo, phase_correction="none"), refine_peaks(frames, a)


def activation_confidence(beat_frames: np.ndarray, beat_act: np.ndarray) -> float:
    """Median beat-activation peak (within +-1 frame) over ``beat_frames`` ((B,) int); 0 without beats.

    Compared with ACT_MIN_MEDIAN_BEAT: on sounds without a beat (free-time notes) the network's
    tracked grid sits on weak peaks (composed beatless set: medians 0.2-0.45), on music on strong
    ones (composed dev set: median 0.9).
    """
    if beat_frames.size == 0:
        return 0.0
    return float(np.median(_peak_near(np.asarray(beat_act, dtype=np.float64), beat_frames, before=1, after=1)))


def bar_positions(lp_one: np.ndarray, lp_other: np.ndarray, m: int, *,
                  restart_prob: float = BAR_RESTART_PROB) -> tuple[float, np.ndarray]:
    """Viterbi over each beat's position in a bar of m beats: (best log likelihood, (B,) positions).

    The position advances by one per beat, or restarts at 0 from any position with ``restart_prob``
    (a phase change or an odd bar); uniform start. lp_one / lp_other: (B,) log likelihood of each beat's
    observation at position 0 / elsewhere. (The bar pointer of N. Whiteley, A. T. Cemgil and S. Godsill,
    "Bayesian modelling of temporal structure in musical audio", ISMIR 2006, reduced to the beat level.)
    """
    n = lp_one.size
    l_adv, l_rst = np.log1p(-restart_prob), np.log(restart_prob)
    delta = np.where(np.arange(m) == 0, lp_one[0], lp_other[0]) - np.log(m)
    back = np.zeros((n, m), dtype=np.int64)
    src = np.roll(np.arange(m), 1)
    for i in range(1, n):
        new = np.roll(delta, 1) + l_adv                        # from position p-1 to p
        bk = src.copy()
        rst_src = int(np.argmax(delta))
        if delta[rst_src] + l_rst > new[0]:                    # restart to position 0 from anywhere
            new[0] = delta[rst_src] + l_rst
            bk[0] = rst_src
        emis = np.full(m, lp_other[i])
        emis[0] = lp_one[i]
        delta = new + emis
        back[i] = bk
    pos = np.zeros(n, dtype=np.int64)
    pos[-1] = int(np.argmax(delta))
    for i in range(n - 1, 0, -1):
        pos[i - 1] = back[i, pos[i]]
    return float(delta.max()), pos


def downbeats_from_activation(
    beat_frames: np.ndarray, down_act: np.ndarray, *, meters: dict | None = None,
    restart_prob: float = BAR_RESTART_PROB,
) -> tuple[np.ndarray, int]:
    """Meter and downbeats by a beat-level bar-pointer HMM on the learned downbeat activation.

    beat_frames: (B,) int; down_act: (F,) float 0..1. For each bar length M in
    ``meters`` (default METER_LOG_PRIOR), the hidden state is the position of each
    beat in its bar (0..M-1); it advances by one per beat, or restarts at 0 with
    ``restart_prob`` (a phase change or an odd bar); the observation at beat i is
    d_i, the activation peak near it, with likelihood d_i at position 0 and 1 - d_i
    elsewhere (the bar pointer of N. Whiteley, A. T. Cemgil and S. Godsill,
    "Bayesian modelling of temporal structure in musical audio", ISMIR 2006, reduced
    to the beat level). Viterbi per M; the M with the best log likelihood plus log
    prior wins. Returns ``(downbeat indices into beat_frames, beats_per_bar)``.
    """
    b = np.asarray(beat_frames, dtype=np.int64)
    meters = METER_LOG_PRIOR if meters is None else meters
    if b.size < 4:
        return np.arange(0, b.size, 4, dtype=np.int64), 4
    d = np.clip(_peak_near(np.asarray(down_act, dtype=np.float64), b, before=1, after=1), 1e-3, 1 - 1e-3)
    lp_one, lp_other = np.log(d), np.log1p(-d)
    best: tuple[float, int, np.ndarray] | None = None
    for m, prior in meters.items():
        score, pos = bar_positions(lp_one, lp_other, m, restart_prob=restart_prob)
        if best is None or score + prior > best[0]:
            best = (score + prior, m, pos)
    assert best is not None
    _, m, pos = best
    return np.flatnonzero(pos == 0).astype(np.int64), int(m)


#: Beat DBN: relative tempo change penalty at each beat and width of the beat region (1/lambda of a beat).
DBN_TRANSITION_LAMBDA = 100.0
DBN_OBSERVATION_LAMBDA = 16
#: The DBN runs on the activation upsampled by this factor (finer tempo resolution).
DBN_UPSAMPLE = 2


def dbn_beats(
    beat_act: np.ndarray,
    *,
    frame_rate_hz: float,
    min_bpm: float,
    max_bpm: float,
    transition_lambda: float = DBN_TRANSITION_LAMBDA,
    observation_lambda: int = DBN_OBSERVATION_LAMBDA,
    upsample: int = DBN_UPSAMPLE,
) -> np.ndarray:
    """Beats by Viterbi decoding of a bar-less beat dynamic Bayesian network on an activation.

    beat_act: (F,) float 0..1 beat activation at ``frame_rate_hz``. The hidden state
    is (beat interval tau in frames, position in the beat 0..tau-1); the position
    advances by one each frame; at the end of a beat the interval may change to
    tau' with probability proportional to ``exp(-lambda |tau'/tau - 1|)``. The
    first 1/``observation_lambda`` of each beat is the "beat" region, observed with
    likelihood a(t); the rest with (1 - a(t)) / (observation_lambda - 1). This is
    the state space of F. Krebs, S. Böck and G. Widmer, "An efficient state-space
    model for joint tempo and meter tracking", ISMIR 2015, with the observation
    model of madmom's DBNBeatTrackingProcessor (code written here, not copied).
    The activation is linearly upsampled by ``upsample`` for a finer tempo grid.
    Returns (B,) float64 beat positions in frames of the input rate (the frame
    of each beat start, not yet refined).
    """
    a = np.clip(np.asarray(beat_act, dtype=np.float64), 1e-6, 1 - 1e-6)
    n_in = a.size
    if n_in < 4:
        return np.zeros(0)
    fr = frame_rate_hz * upsample
    t_up = np.arange(n_in * upsample) / upsample
    a = np.clip(np.interp(t_up, np.arange(n_in), a), 1e-6, 1 - 1e-6)
    n = a.size
    tau_min = max(2, int(np.floor(60.0 * fr / max_bpm)))
    tau_max = max(tau_min + 1, int(np.ceil(60.0 * fr / min_bpm)))
    taus = np.arange(tau_min, tau_max + 1)
    k_n = taus.size
    starts = np.concatenate([[0], np.cumsum(taus)[:-1]])
    ends = starts + taus - 1
    n_states = int(taus.sum())
    phase = np.concatenate([np.arange(t) for t in taus])
    beat_region = np.concatenate([np.arange(t) < max(1.0, t / observation_lambda) for t in taus])
    # Interval transitions at beat ends.
    ratio = taus[None, :] / taus[:, None]
    trans = np.exp(-transition_lambda * np.abs(ratio - 1.0))
    trans /= trans.sum(axis=1, keepdims=True)
    log_t = np.log(np.maximum(trans, 1e-30))
    log_t[trans < 1e-12] = -np.inf
    beat_idx = np.flatnonzero(beat_region)
    lb = np.log(a)
    lnb = np.log((1.0 - a) / (observation_lambda - 1))
    gain = lb - lnb                                   # extra log likelihood of the beat region
    delta = np.full(n_states, -np.log(n_states)) + np.where(beat_region, lb[0], lnb[0])
    back_start = np.zeros((n, k_n), dtype=np.int16)
    cols = np.arange(k_n)
    new = np.empty(n_states)
    for t in range(1, n):
        cand = delta[ends][:, None] + log_t               # (from k, to j)
        j_best = np.argmax(cand, axis=0)
        new[1:] = delta[:-1]                              # position advances by one frame
        new[starts] = cand[j_best, cols]
        back_start[t] = j_best
        new[beat_idx] += gain[t]
        delta, new = new, delta                           # (lnb[t] is common to all states: dropped)
        if t % 64 == 0:
            delta -= delta.max()
    # Backtrack.
    state_k = np.repeat(np.arange(k_n), taus)
    s = int(np.argmax(delta))
    beats = []
    for t in range(n - 1, 0, -1):
        if phase[s] == 0:
            beats.append(t)
            s = int(ends[back_start[t, state_k[s]]])
        else:
            s -= 1
    if phase[s] == 0:
        beats.append(0)
    return np.asarray(beats[::-1], dtype=np.float64) / upsample


# --- A committee of trackers --------------------------------------------------------------------------
# Holzapfel, Davies, Zapata, Oliveira & Gouyon, "Selective sampling for beat tracking evaluation" (IEEE TASLP
# 2012) and Zapata, Davies & Gómez, "Multi-feature beat tracking" (IEEE/ACM TASLP 2014): several trackers
# rarely fail on the same song in the same way, and the one that agrees most with the others is usually
# right. Written here from the papers' description (no code of theirs).

#: Tolerance of the agreement between two trackers' beats (mir_eval's F-measure window), s.
AGREEMENT_WINDOW_S = 0.07
#: Beats before this time are left out of the agreement (mir_eval.beat.trim_beats' default).
AGREEMENT_SKIP_S = 5.0


def beat_agreement(a_s: np.ndarray, b_s: np.ndarray, *, window_s: float = AGREEMENT_WINDOW_S,
                   skip_s: float = AGREEMENT_SKIP_S) -> float:
    """F-measure of beats ``b_s`` against beats ``a_s`` (symmetric): 2 x matched / (|a| + |b|), each beat
    matched at most once within ``window_s``, beats before ``skip_s`` left out. Two trackers that both
    report (almost) no beats agree (1.0); one that does and one that does not, do not (0.0)."""
    a_full, b_full = np.asarray(a_s, dtype=np.float64), np.asarray(b_s, dtype=np.float64)
    if a_full.size < 3 and b_full.size < 3:
        return 1.0
    if a_full.size < 3 or b_full.size < 3:
        return 0.0
    a, b = np.sort(a_full[a_full >= skip_s]), np.sort(b_full[b_full >= skip_s])
    if a.size == 0 or b.size == 0:
        return 0.0
    # On a line with one tolerance window, matching each beat of a to the earliest unmatched beat of b
    # within reach gives a maximum matching (the greedy choice never blocks a later pair).
    i = j = matched = 0
    while i < a.size and j < b.size:
        if b[j] < a[i] - window_s:
            j += 1
        elif b[j] > a[i] + window_s:
            i += 1
        else:
            matched += 1
            i += 1
            j += 1
    return 2.0 * matched / (a.size + b.size)


def committee_choice(members: list[np.ndarray], *, skip_s: float = AGREEMENT_SKIP_S) -> tuple[int, np.ndarray]:
    """Index of the member (beat times, s) with the highest mean agreement with the others (ties: the
    earlier member), and each member's mean agreement (beats before ``skip_s`` left out)."""
    n = len(members)
    if n < 2:
        raise ValueError("a committee needs at least two members")
    m = np.eye(n)
    for i in range(n):
        for j in range(i + 1, n):
            m[i, j] = m[j, i] = beat_agreement(members[i], members[j], skip_s=skip_s)
    mean = (m.sum(axis=1) - 1.0) / (n - 1)
    return int(np.argmax(mean)), mean
