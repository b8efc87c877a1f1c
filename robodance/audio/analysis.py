"""Music analysis: beats, downbeats, tempo and the choreography's features.

Everything is computed from one STFT on one frame grid: ANALYSIS_SAMPLE_RATE_HZ
(22050 Hz) with hop ANALYSIS_HOP_LENGTH (512 samples), i.e. a frame rate of
22050 / 512 = 43.07 Hz; frame ``i`` is centred at ``i / frame_rate_hz`` s.

Features (seed 002 §2.1): onset strength (intensity, log-mel spectral flux),
spectral flux (seed 002 eq. 4-5), RMS loudness, 13 MFCCs, log-mel spectrogram,
chroma. Beats and tempo by robodance's tracker (:mod:`robodance.audio.beats`,
Ellis DP, seed 002 eq. 6-8), downbeats by beat-synchronous accent analysis (bass harmony changes plus,
when its weights are there, the learned network's downbeat activation).
"""

from __future__ import annotations

import logging
import warnings
from pathlib import Path

import numpy as np

from robodance.audio.load import load_audio, resample, validate_samples
from robodance.errors import AudioError
from robodance.types import MusicAnalysis

log = logging.getLogger(__name__)

#: All analysis happens at this rate (input is resampled to it).
ANALYSIS_SAMPLE_RATE_HZ = 22050
#: STFT hop and window (samples at ANALYSIS_SAMPLE_RATE_HZ).
ANALYSIS_HOP_LENGTH = 512
ANALYSIS_N_FFT = 2048
N_MELS = 128
N_MFCC = 13
MEL_FMAX_HZ = 11025.0
#: Upper edge of the "bass" spectrum used for the downbeat's bass chroma, Hz.
BASS_MAX_HZ = 300.0
#: Floor of the log-mel spectrogram below its maximum, dB.
TOP_DB = 80.0


def spectral_flux(magnitude: np.ndarray) -> np.ndarray:
    """Spectral flux of seed 002 eq. 4-5.

    magnitude: (n_bins, F) STFT magnitude |X_i(k)|. Each frame is normalised to
    sum 1, ``E_i(k) = X_i(k) / sum_l X_i(l)`` (eq. 5), and
    ``SF_i = sum_k (E_i(k) - E_{i-1}(k))**2`` (eq. 4). Returns (F,) float32 with
    SF_0 = 0; silent frames (all-zero spectrum) have E = 0.
    """
    total = magnitude.sum(axis=0, keepdims=True)
    e = magnitude / np.where(total > 0, total, 1.0)       # all-zero frames stay 0
    d = e[:, 1:] - e[:, :-1]
    sf = np.zeros(magnitude.shape[1], dtype=np.float64)
    sf[1:] = np.einsum("ij,ij->j", d, d)
    return sf.astype(np.float32)


def _frame_max_normalise(x: np.ndarray) -> np.ndarray:
    """Scale each column to max 1 (all-zero columns stay 0), like librosa's chroma norm=inf."""
    m = x.max(axis=0, keepdims=True)
    return np.where(m > 1e-12, x / np.where(m > 1e-12, m, 1.0), 0.0)


def log_mel_spectrogram(y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """STFT magnitude and log-mel spectrogram of mono samples at ANALYSIS_SAMPLE_RATE_HZ.

    y: (N,) float32. Returns ``(mag, mel_db)``: (1 + ANALYSIS_N_FFT // 2, F) float32
    STFT magnitude (hop ANALYSIS_HOP_LENGTH, centred frames) and (N_MELS, F) float64
    mel power in dB, floored TOP_DB below its maximum. The learned beat activation
    (:mod:`robodance.audio.beatnet`) is trained on exactly this ``mel_db``.
    """
    import librosa

    sr = ANALYSIS_SAMPLE_RATE_HZ
    stft = librosa.stft(y, n_fft=ANALYSIS_N_FFT, hop_length=ANALYSIS_HOP_LENGTH, center=True)
    mag = np.abs(stft)                       # float32 (librosa keeps the input's precision)
    del stft
    mel_fb = librosa.filters.mel(sr=sr, n_fft=ANALYSIS_N_FFT, n_mels=N_MELS, fmax=MEL_FMAX_HZ)
    mel_power = (mel_fb @ (mag * mag)).astype(np.float64)
    mel_db = 10.0 * np.log10(np.maximum(mel_power, 1e-10))
    mel_db = np.maximum(mel_db, mel_db.max() - TOP_DB)
    return mag, mel_db


#: Beat trackers :func:`analyze` can use.
TRACKERS = ("auto", "learned", "dsp", "committee")
#: What "auto" means ("learned", "committee" or "dsp"). With "learned", "auto" falls back to the DSP tracker when the
#: weights are missing, the network finds no beat, or it does not believe its own grid (beats.ACT_MIN_MEDIAN_BEAT).
#: The DSP tracker stays the default: the learned tracker (with that fallback) is far ahead on the
#: composed dev sets (dev, dev-x and the styled dev-s) but behind on the held-out OpenMSX set (session 3:
#: F 0.805 / AMLt 0.800 vs 0.839 / 0.857; session 2: 0.815 / 0.827; models/beatnet.md).
#: "committee" (session 7) is ahead of both on the real-score dev set through four fonts, but with it as the
#: default the network's downbeats fail an accented-click known-answer test; OpenMSX 0.828 / 0.870.
AUTO_TRACKER = "dsp"
#: Where the DSP tracker's downbeats come from: "dsp" (beat-synchronous bass chroma and low onsets,
#: beats.estimate_downbeats), "learned" (the network's downbeat activation through the bar-pointer
#: HMM on the DSP beats) or "combined" (both accents, z-scored and added, in estimate_downbeats); the
#: DSP estimate when the weights are missing. Session 10's registered studies (benchmarks/study_downbeats.py,
#: models/beatnet.md): "combined" won (downbeat F on the unheard dev sets 0.371 -> 0.429, composed sets
#: 0.24-0.40 -> 0.46-0.58, beats unchanged); "learned" alone did not. "combined_hmm" (session 11's study 4):
#: the same accent and meter, the bar phase per beat by a bar-pointer HMM (beats.bar_positions).
DSP_DOWNBEATS = "combined"
#: "off" or "net" (session 11's study 5, opt-in): the DSP grid at the metrical level the network's beat
#: activation marks (beats.level_from_activation); unchanged when the weights are missing.
DSP_LEVEL = "off"
#: The default tracker asks the learned one (with its belief gate) when the DSP tracker finds no beat at all
#: (session 11's registered study 6, shipped: (F + AMLt) / 2 on the unheard dev sets 0.706 -> 0.708, dev-x
#: 0.630 -> 0.663, no set lower, beatless sounds unchanged; Hungarian Dance No. 5 gets its beats).
DSP_EMPTY_FALLBACK = True


def grid_tempo_bpm(beats_s: np.ndarray) -> float:
    """Mean beat rate (bpm) over the intervals of a beat grid of 2 or more beats (not the
    frame-quantised median interval). A gap, an interval more than 1.5 x the median of the nine
    intervals around it (a silence between two passages, even with a stray beat in it; missed
    beats), is not a beat interval: 10 s of silence in 117 bpm music made the mean over the span
    74 bpm. A half-time section is a run of long intervals: the local median is long there, and
    it stays in the mean (a cut at the global median dropped it)."""
    ibi = np.diff(np.asarray(beats_s, dtype=np.float64))
    local = np.array([np.median(ibi[max(0, i - 4):i + 5]) for i in range(ibi.size)])
    keep = ibi <= 1.5 * local
    return float(60.0 / ibi[keep].mean())


def analyze(samples: np.ndarray, *, sample_rate_hz: int, tracker: str = "auto") -> MusicAnalysis:
    """Analyse a mono song.

    samples: (N,) float mono, full scale +-1, at ``sample_rate_hz`` (resampled to
    ANALYSIS_SAMPLE_RATE_HZ internally). Raises AudioError for empty, too short,
    silent or non-finite input. Returns a MusicAnalysis with every field filled;
    ``sample_rate_hz`` there is the analysis rate. A song without a steady beat
    (noise, whale song) gets empty ``beats_s``/``downbeats_s``; its ``tempo_bpm``
    is then the strongest periodicity found (not a beat grid).

    tracker: "learned" decodes the beat/downbeat activations of the shipped TCN
    (:mod:`robodance.audio.beatnet`, weights in models/beatnet.npz; AudioError if
    they are missing), "dsp" uses the signal-processing onset envelope with phase
    correction and bass-harmony downbeats, "auto" (default) AUTO_TRACKER ("dsp": the DSP tracker, asking the
    learned one, with its belief gate, when it finds no beat at all: DSP_EMPTY_FALLBACK), falling
    back to the DSP tracker when AUTO_TRACKER is "learned" and the weights are missing, the network
    finds no beat, or its grid is not believed (median beat activation below
    ``beats.ACT_MIN_MEDIAN_BEAT``; the explicit "learned" tracker then gives no beats);
    "committee" runs the learned tracker (with that fallback; AudioError without the weights), the DSP
    tracker and librosa's default ``beat_track`` and takes the beats of the one that agrees most with the
    other two (:func:`robodance.audio.beats.committee_choice`), with that tracker's downbeats (librosa's:
    the DSP downbeat estimate on its beats).
    """
    if tracker not in TRACKERS:
        raise AudioError(f"unknown beat tracker {tracker!r}; expected one of {', '.join(TRACKERS)}")
    import librosa

    from robodance.audio import beats as bt

    y = validate_samples(np.asarray(samples), sample_rate_hz=int(sample_rate_hz), source="the audio")
    if int(sample_rate_hz) != ANALYSIS_SAMPLE_RATE_HZ:
        y = resample(y, from_rate_hz=int(sample_rate_hz), to_rate_hz=ANALYSIS_SAMPLE_RATE_HZ)
    sr = ANALYSIS_SAMPLE_RATE_HZ
    frame_rate_hz = sr / ANALYSIS_HOP_LENGTH
    duration_s = y.size / sr

    mag, mel_db = log_mel_spectrogram(y)
    power = mag * mag
    mel_freqs = librosa.mel_frequencies(n_mels=N_MELS, fmax=MEL_FMAX_HZ)

    onset_all, onset_low = bt.band_onset_envelopes(mel_db, mel_frequencies_hz=mel_freqs, frame_rate_hz=frame_rate_hz)
    flux = np.maximum(np.diff(mel_db, axis=1, prepend=mel_db[:, :1]), 0.0).mean(axis=0)
    rms = librosa.feature.rms(S=mag, frame_length=ANALYSIS_N_FFT)[0]
    mfcc = librosa.feature.mfcc(S=mel_db, n_mfcc=N_MFCC)
    # Chroma (seed 002 §2.1 "note chromaticity"): one tuning estimate, one filter bank
    # for the full spectrum and for the bass spectrum (downbeats).
    # Tuning is a property of the whole song: estimate it on every 8th frame (piptrack is costly).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")         # "empty frequency set" on unpitched input -> tuning 0
        tuning = float(librosa.estimate_tuning(S=mag[:, ::8], sr=sr, n_fft=ANALYSIS_N_FFT))
    if not np.isfinite(tuning):
        tuning = 0.0
    chroma_fb = librosa.filters.chroma(sr=sr, n_fft=ANALYSIS_N_FFT, tuning=tuning).astype(np.float32)
    chroma = _frame_max_normalise(chroma_fb @ power)
    n_bass = int(np.searchsorted(librosa.fft_frequencies(sr=sr, n_fft=ANALYSIS_N_FFT), BASS_MAX_HZ, side="right"))
    bass_power = power[:n_bass]
    bass_chroma = _frame_max_normalise(chroma_fb[:, :n_bass] @ bass_power)
    # Frames without bass (less than 1 % of the frame's energy below BASS_MAX_HZ) get no bass chroma.
    has_bass = bass_power.sum(axis=0) > 0.01 * np.maximum(power.sum(axis=0), 1e-20)
    bass_chroma = bass_chroma * has_bass[None, :]

    if tracker == "auto":
        tracker = {"learned": "auto-learned", "committee": "committee"}.get(
            AUTO_TRACKER, "auto-dsp" if DSP_EMPTY_FALLBACK else "dsp")

    def dsp_member():
        res = bt.track_beats(onset_all, onset_low, rms, frame_rate_hz=frame_rate_hz)
        if DSP_LEVEL == "net" and res.beat_frames.size:
            from robodance.audio import beatnet

            net = beatnet.beat_activations(mel_db)
            if net is not None:
                frames, what = bt.level_from_activation(res.beat_frames, net[0])
                log.info("DSP grid level from the network: %s", what)
                res = bt.BeatResult(beat_frames=frames, tempo=res.tempo, phase_correction=res.phase_correction)
        return res, res.beat_frames.astype(np.float64) / frame_rate_hz, None

    def learned_member(fallback: bool, missing_ok: bool):
        """(result, beats_s, beat activations) of the network; None with ``fallback`` when it does not
        believe its own grid, and with ``missing_ok`` when its weights are missing (the caller then asks
        the DSP tracker)."""
        from robodance.audio import beatnet

        act = beatnet.beat_activations(mel_db)
        if act is None:
            if missing_ok:
                return None
            raise AudioError(f"the learned beat tracker needs {beatnet.MODEL_FILE} in the models folder, which "
                             "is missing; reinstall robodance or use tracker='dsp'")
        res, refined = bt.track_beats_activation(act[0], rms, frame_rate_hz=frame_rate_hz, onset=onset_all)
        if fallback and not res.beat_frames.size:
            # no beat at all: on timbres it never heard the network can miss a grid the DSP tracker finds
            # (dev-r: 8 renders of 275, +0.8-1.0 each; composed sets: none); the DSP tracker decides
            log.info("the network found no beat: asking the DSP tracker")
            return None
        confidence = bt.activation_confidence(res.beat_frames, act[0])
        if res.beat_frames.size and confidence < bt.ACT_MIN_MEDIAN_BEAT:
            # The network does not believe its own grid (a sound without a steady beat, or music it
            # cannot read): the default tracker asks the DSP tracker, the explicit learned one gives none.
            log.info("learned beats not believed (median activation %.2f < %.2f): %s", confidence,
                     bt.ACT_MIN_MEDIAN_BEAT, "using the DSP tracker" if fallback else "no beats")
            if fallback:
                return None
            res = bt.BeatResult(beat_frames=np.zeros(0, dtype=np.int64), tempo=res.tempo, phase_correction="none")
            refined = np.zeros(0)
        return res, refined / frame_rate_hz, act

    if tracker == "dsp":
        result, beats_s, act = dsp_member()
    elif tracker == "auto-dsp":
        result, beats_s, act = dsp_member()
        if not result.beat_frames.size:            # no beat for the DSP: the network, if it believes one
            learned = learned_member(fallback=False, missing_ok=True)
            if learned is not None and learned[0].beat_frames.size:
                log.info("the DSP tracker found no beat; the learned tracker found %d", learned[0].beat_frames.size)
                result, beats_s, act = learned
    elif tracker == "learned":
        result, beats_s, act = learned_member(fallback=False, missing_ok=False)
    elif tracker == "auto-learned":
        result, beats_s, act = learned_member(fallback=True, missing_ok=True) or dsp_member()
    else:
        # committee: the learned tracker (with its DSP fallback; its weights must be there), the DSP
        # tracker and librosa's default beat_track; the one that agrees most with the other two is taken
        dsp = dsp_member()
        learned = learned_member(fallback=True, missing_ok=False)
        first = "learned" if learned is not None else "learned (not believed: dsp)"
        learned = learned or dsp
        lib_frames = librosa.beat.beat_track(y=y, sr=sr, hop_length=ANALYSIS_HOP_LENGTH, units="frames")[1]
        lib_frames = np.asarray(lib_frames, dtype=np.int64)
        lib = (bt.BeatResult(beat_frames=lib_frames, tempo=dsp[0].tempo, phase_correction="none"),
               lib_frames.astype(np.float64) / frame_rate_hz, None)
        # mir_eval leaves the first 5 s out; a short clip keeps its last 80 % (else nothing is compared)
        skip_s = min(bt.AGREEMENT_SKIP_S, 0.2 * duration_s)
        pick, agreement = bt.committee_choice([learned[1], dsp[1], lib[1]], skip_s=skip_s)
        log.info("committee: mean agreement learned %.2f, dsp %.2f, librosa %.2f: %s", *agreement,
                 (first, "dsp", "librosa")[pick])
        result, beats_s, act = (learned, dsp, lib)[pick]
    beat_frames = result.beat_frames
    if not beat_frames.size:
        db_idx, beats_per_bar = np.zeros(0, dtype=np.int64), 4
    else:
        down_act = None
        if act is None and DSP_DOWNBEATS != "dsp":
            from robodance.audio import beatnet

            net = beatnet.beat_activations(mel_db)            # None without the weights
            if DSP_DOWNBEATS == "learned":
                act = net
            elif net is not None:
                down_act = net[1]
        if act is not None:
            db_idx, beats_per_bar = bt.downbeats_from_activation(beat_frames, act[1])
        else:
            db_idx, beats_per_bar = bt.estimate_downbeats(
                beat_frames, bass_chroma=bass_chroma, onset_low=onset_low, down_act=down_act,
                phase="hmm" if DSP_DOWNBEATS == "combined_hmm" and down_act is not None else "global")
    tempo_bpm = result.tempo.tempo_bpm
    if beats_s.size >= 2:
        tempo_bpm = grid_tempo_bpm(beats_s)
    log.info("analysed %.1f s: %.1f bpm, %d beats, %d/bar, periodicity %.2f (significance %.1f), phase "
             "correction %s", duration_s, tempo_bpm, beats_s.size, beats_per_bar, result.tempo.confidence,
             result.tempo.significance, result.phase_correction)

    return MusicAnalysis(
        duration_s=float(duration_s),
        sample_rate_hz=sr,
        tempo_bpm=float(tempo_bpm),
        beats_s=beats_s,
        downbeats_s=beats_s[db_idx],
        beats_per_bar=int(beats_per_bar),
        frame_rate_hz=float(frame_rate_hz),
        onset_strength=flux.astype(np.float32),
        spectral_flux=spectral_flux(mag),
        rms=rms.astype(np.float32),
        mfcc=mfcc.astype(np.float32),
        mel=mel_db.astype(np.float32),
        chroma=chroma.astype(np.float32),
    )


def analyze_file(path: str | Path, *, tracker: str = "auto") -> MusicAnalysis:
    """Load a song file (any rate/channels, see load_audio) and analyse it (``tracker``: see analyze)."""
    y, sr = load_audio(path, sample_rate_hz=ANALYSIS_SAMPLE_RATE_HZ)
    return analyze(y, sample_rate_hz=sr, tracker=tracker)
