"""Load a song file as mono float32 samples at a requested rate.

Reads wav/flac/ogg (and mp3 with libsndfile >= 1.1) through ``soundfile``, at any
input rate and channel count; falls back to ``librosa``/``audioread`` for formats
libsndfile cannot decode. Every problem a user can cause (missing file, not audio,
empty, too short, silent, non-finite samples) raises :class:`AudioError` with one
line that says what was found and what to do.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from robodance.errors import AudioError

log = logging.getLogger(__name__)

#: Shortest song robodance analyses: beat tracking needs a few beats.
MIN_DURATION_S = 2.0
#: Peak level below which a song counts as silent (dBFS).
SILENCE_PEAK_DBFS = -60.0


def _read_soundfile(path: Path) -> tuple[np.ndarray, int]:
    """(N, C) float32 samples and the file's rate via libsndfile."""
    import soundfile as sf

    # through a Python file object: libsndfile refuses paths longer than its own buffer (~1 KB)
    # that the OS opens fine
    with open(path, "rb") as f:
        data, rate = sf.read(f, dtype="float32", always_2d=True)
    return data, int(rate)


def _read_fallback(path: Path) -> tuple[np.ndarray, int]:
    """(N, 1) float32 samples via librosa/audioread (mp3 on old libsndfile)."""
    import warnings

    import librosa

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        y, rate = librosa.load(str(path), sr=None, mono=True)
    return np.asarray(y, dtype=np.float32)[:, None], int(rate)


def resample(samples: np.ndarray, *, from_rate_hz: int, to_rate_hz: int) -> np.ndarray:
    """Resample a (N,) float32 signal with a polyphase filter (scipy.signal.resample_poly)."""
    if from_rate_hz == to_rate_hz:
        return samples.astype(np.float32, copy=False)
    from math import gcd

    from scipy.signal import resample_poly

    g = gcd(int(from_rate_hz), int(to_rate_hz))
    up, down = int(to_rate_hz) // g, int(from_rate_hz) // g
    return resample_poly(samples, up, down).astype(np.float32)


def validate_samples(samples: np.ndarray, *, sample_rate_hz: int, source: str) -> np.ndarray:
    """Check a mono signal is finite, long enough and not silent; return it as float32.

    samples: (N,) float array, full scale +-1. Raises AudioError naming ``source``.
    """
    y = np.asarray(samples)
    if y.ndim != 1:
        raise AudioError(f"{source}: expected mono samples of shape (N,), found shape {y.shape}")
    if y.size == 0:
        raise AudioError(f"{source} is empty (0 audio samples); give a song of at least {MIN_DURATION_S:g} s")
    if not np.all(np.isfinite(y)):
        n_bad = int(np.size(y) - np.count_nonzero(np.isfinite(y)))
        raise AudioError(
            f"{source} contains {n_bad} non-finite samples (NaN or inf); re-export the audio as normal PCM"
        )
    duration_s = y.size / float(sample_rate_hz)
    if duration_s < MIN_DURATION_S:
        raise AudioError(
            f"{source} is too short: {duration_s:.2f} s of audio, robodance needs at least "
            f"{MIN_DURATION_S:g} s to find beats"
        )
    peak = float(np.max(np.abs(y)))
    peak_dbfs = 20.0 * np.log10(peak) if peak > 0 else -np.inf
    if peak_dbfs < SILENCE_PEAK_DBFS:
        found = "digital silence" if peak == 0 else f"peak {peak_dbfs:.1f} dBFS"
        raise AudioError(
            f"{source} is silent ({found}, threshold {SILENCE_PEAK_DBFS:g} dBFS); "
            "check the file or turn the recording up"
        )
    return y.astype(np.float32, copy=False)


def load_audio(path: str | Path, *, sample_rate_hz: int) -> tuple[np.ndarray, int]:
    """Load a song as mono float32 at ``sample_rate_hz``.

    Returns ``(samples, sample_rate_hz)``: samples is (N,) float32, full scale +-1,
    the channel mean of the file resampled to the requested rate.

    Raises AudioError for a missing path, a directory, a file that is not audio,
    an empty file, audio shorter than MIN_DURATION_S, silence (peak below
    SILENCE_PEAK_DBFS) and non-finite samples.
    """
    if int(sample_rate_hz) <= 0:
        raise AudioError(f"sample rate must be a positive number of Hz, got {sample_rate_hz!r}")
    sample_rate_hz = int(sample_rate_hz)
    p = Path(path)
    if not p.exists():
        raise AudioError(f"song file {p} does not exist; check the path")
    if p.is_dir():
        raise AudioError(f"{p} is a directory, not a song file; give a .wav/.mp3/.ogg/.flac file")
    if p.stat().st_size == 0:
        raise AudioError(f"{p} is empty (0 bytes); give a real audio file")

    try:
        data, file_rate = _read_soundfile(p)
    except Exception as sf_err:  # soundfile raises LibsndfileError/RuntimeError/TypeError
        sf_msg = str(sf_err).strip().splitlines()[0] if str(sf_err).strip() else type(sf_err).__name__
        if p.suffix.lower() in (".mp3", ".m4a", ".aac", ".mp4", ".wma"):
            try:
                data, file_rate = _read_fallback(p)
            except Exception as fb_err:
                raise AudioError(
                    f"{p} is not an audio file soundfile can read: {sf_msg}; "
                    f"the librosa/audioread fallback failed too: {fb_err}"
                ) from fb_err
            log.info("loaded %s through the librosa/audioread fallback", p)
        else:
            raise AudioError(
                f"{p} is not an audio file soundfile can read: {sf_msg}; "
                "convert it to wav, flac, ogg or mp3"
            ) from sf_err

    if data.shape[0] == 0:
        raise AudioError(f"{p} is empty (0 audio samples); give a song of at least {MIN_DURATION_S:g} s")
    mono = data.mean(axis=1, dtype=np.float64) if data.shape[1] > 1 else data[:, 0].astype(np.float64)
    if not np.all(np.isfinite(mono)):
        validate_samples(mono, sample_rate_hz=file_rate, source=str(p))
    duration_s = mono.size / float(file_rate)
    if duration_s < MIN_DURATION_S:
        raise AudioError(
            f"{p} is too short: {duration_s:.2f} s of audio, robodance needs at least "
            f"{MIN_DURATION_S:g} s to find beats"
        )
    y = resample(mono.astype(np.float32), from_rate_hz=file_rate, to_rate_hz=sample_rate_hz)
    y = validate_samples(y, sample_rate_hz=sample_rate_hz, source=str(p))
    log.debug("loaded %s: %d ch at %d Hz -> mono %d Hz, %.2f s", p, data.shape[1], file_rate,
              sample_rate_hz, y.size / sample_rate_hz)
    return y, sample_rate_hz
