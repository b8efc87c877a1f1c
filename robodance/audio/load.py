"""Load a song file as mono float32 samples at a requested rate.

Reads wav/flac/ogg (and mp3 with libsndfile >= 1.1) through ``soundfile``, at any
input rate and channel count; falls back to ``librosa``/``audioread`` for formats
libsndfile cannot decode. Every problem a user can cause (missing file, a pipe,
not audio, empty, an implausible sample rate, too short, too long, silent,
non-finite samples) raises :class:`AudioError` with one line that says what was
found and what to do. A file shorter than its header promises, and stereo whose
channels cancel out in the mono mix, load with a warning; so does a file whose decoder
fails part-way (a FLAC cut short: libsndfile says "lost sync"), with what decodes before the
damage. An mp3 without a Xing/Info/VBRI tag is decoded to its end: libsndfile only estimates
its length and would stop at the estimate.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import shutil
import stat
import sys
import threading
from pathlib import Path

import numpy as np

from robodance.errors import AudioError

log = logging.getLogger(__name__)

#: Shortest song robodance analyses: beat tracking needs a few beats.
MIN_DURATION_S = 2.0
#: Longest song robodance analyses. A dance is one song; 30 min covers extended mixes, and
#: analysis memory grows with length (about 1 GB for 15 min), so longer input is refused
#: from the header before anything is decoded.
MAX_DURATION_S = 30 * 60.0
#: Lowest plausible sample rate (Hz): 1 kHz still carries kick drums; a header claiming less
#: is damaged (a 1 Hz header made a 20 s file a 5-day song and a 36 GiB resample).
MIN_SAMPLE_RATE_HZ = 1000
#: Peak level below which a song counts as silent (dBFS).
SILENCE_PEAK_DBFS = -60.0
#: Samples beyond this many times full scale (+18 dBFS) are clipped to it, with a warning: float files
#: may go past +-1, but one sample of 1e3 made a click track beatless and 1e30 crashed a tracker (QA).
MAX_SAMPLE_FULL_SCALE = 8.0
#: A mono mix this far (dB) below the loudest channel means the channels cancel
#: (e.g. one is phase-inverted): the loudest channel is used instead.
MONO_CANCEL_DB = 20.0
#: Fraction of the header's length a read may fall short by without a warning
#: (mp3 lengths without a Xing header are estimates, ~0.3 % off).
SHORT_READ_TOLERANCE = 0.01

# libsndfile cuts a header length that does not fit the file to what is there and logs it,
# e.g. "data : 882000 (should be 293970)" (RIFF/data: wav, FORM/SSND: aiff, riff: w64).
_LOGGED_LENGTH = re.compile(
    r"^\s*(?:RIFF|RIFX|riff|Riff size|data|FORM|SSND)\s*:\s*(\d+)\s*\(should be (\d+)\)", re.MULTILINE)
# claimed lengths this large are the "unknown length" placeholders of streaming writers
# (ffmpeg to a pipe writes 0xFFFFFFFF), not a promise
_PLACEHOLDER_LENGTH = 0x7FFFF000
# an mp3 frame header starts with 11 set bits (frame sync)
_MP3_SYNC = re.compile(rb"\xff[\xe0-\xff]")
#: Frames per read when salvaging a file whose decoder fails part-way: the failing read's frames
#: are lost (soundfile raises instead of returning them), so this bounds what is dropped before
#: the damage (~23 ms at 44.1 kHz).
_SALVAGE_BLOCK = 1024
_READ_LOCK = threading.Lock()  # one song read at a time: the sys.unraisablehook swap below is global


@contextlib.contextmanager
def _raise_callback_errors():
    """Re-raise, on exit, any exception this thread raised inside a cffi callback.

    soundfile reads a Python file object through libsndfile's virtual IO, i.e. cffi
    callbacks, and cffi cannot pass an exception from a callback up through C: it
    hands it to sys.unraisablehook ("Exception ignored from cffi callback") and the
    read just returns fewer bytes. A Ctrl-C nearly always lands there (the callback
    is the first Python code run after the C decoder), so it used to be swallowed
    and the song silently cut short; here it reaches the caller instead.
    """
    caught: list[BaseException] = []
    me, prev = threading.get_ident(), sys.unraisablehook

    def hook(u):
        if threading.get_ident() == me and u.exc_value is not None:
            caught.append(u.exc_value)
        else:
            prev(u)

    with _READ_LOCK:
        sys.unraisablehook = hook
        try:
            yield
        finally:
            sys.unraisablehook = prev
            if caught:
                raise caught[0]


def _check_rate_and_length(path: Path, rate_hz: int, frames: int) -> None:
    """Refuse an implausible sample rate or a song longer than MAX_DURATION_S (from the header)."""
    if rate_hz < MIN_SAMPLE_RATE_HZ:
        raise AudioError(
            f"{path}: the header says the sample rate is {rate_hz} Hz, below any real recording "
            f"(robodance needs at least {MIN_SAMPLE_RATE_HZ} Hz); the file is damaged: re-export it"
        )
    if frames / rate_hz > MAX_DURATION_S:
        raise AudioError(
            f"{path} is {frames / rate_hz / 60:.1f} min long; robodance dances to songs of at most "
            f"{MAX_DURATION_S / 60:g} min: cut it (e.g. ffmpeg -i IN -t {MAX_DURATION_S:g} OUT.wav)"
        )


def _header_frames(snd) -> int:
    """Frames the file's header promises: libsndfile's count, or more if it cut the header's length."""
    frames = snd.frames
    for claimed, actual in _LOGGED_LENGTH.findall(snd.extra_info):
        claimed, actual = int(claimed), int(actual)
        if 0 < actual < claimed < _PLACEHOLDER_LENGTH:
            frames = max(frames, round(snd.frames * claimed / actual))
    return frames


def _sf_message(err: BaseException) -> str:
    """libsndfile's one-line reason, without soundfile's file-object repr or the "Error : " prefix."""
    msg = getattr(err, "error_string", None) or str(err).strip()
    msg = msg.splitlines()[0] if msg else type(err).__name__
    return msg.removeprefix("Error : ").rstrip(".")


def _mp3_length_is_exact(path: Path) -> bool:
    """Whether an mp3's first frame is a Xing/Info/VBRI tag, i.e. carries the exact frame count.

    Without one, libsndfile (mpg123) estimates the length from the file size and the first
    frame's bitrate - far off for VBR (a loud first frame: a 10 s song read as 1.3 s) - and
    never reads past the estimate.
    """
    with open(path, "rb") as f:
        head = f.read(10)
        start = 0
        if len(head) == 10 and head[:3] == b"ID3":  # skip an ID3v2 tag: 4 x 7-bit size (+ a footer)
            size = sum((b & 0x7F) << (7 * (3 - i)) for i, b in enumerate(head[6:10]))
            start = 10 + size + (10 if head[5] & 0x10 else 0)
        f.seek(start)
        buf = f.read(4096)
    sync = _MP3_SYNC.search(buf)
    if sync is None:
        return False
    # the tag follows the 4-byte header and the side info (<= 32 bytes, + 2 with CRC)
    window = buf[sync.start() + 4:sync.start() + 44]
    return any(tag in window for tag in (b"Xing", b"Info", b"VBRI"))


def _read_to_eof(path: Path, max_duration_s: float) -> tuple[np.ndarray, int]:
    """(N, C) float32 samples and the rate, decoded by libsndfile to the end of the data.

    libsndfile never reads past the length it reports; on a pipe mpg123 cannot estimate one,
    so libsndfile reports none and decodes until the data ends: the file is fed through a pipe.
    A song longer than ``max_duration_s`` is refused as soon as decoding passes it (memory stays
    bounded). A read error of the file is raised, never a shortened song. No cffi callbacks here,
    so a Ctrl-C surfaces after the current block.
    """
    import soundfile as sf

    src = open(path, "rb")  # here, not in the thread: an error opening it reaches the caller
    r, w = os.pipe()
    feed_error: list[OSError] = []

    def feed():
        try:
            with src, open(w, "wb") as dst:
                shutil.copyfileobj(src, dst)
        except BrokenPipeError:  # the reader stopped early (refused, failed or interrupted)
            pass
        except OSError as e:     # the file itself failed (a disk, a network mount): the decoder
            feed_error.append(e)  # saw an end of data, so the song would be silently short

    feeder = threading.Thread(target=feed, name="robodance-song-feed", daemon=True)
    feeder.start()
    blocks, n = [], 0
    try:
        with sf.SoundFile(r, closefd=False) as snd:
            rate, channels = int(snd.samplerate), snd.channels
            while True:
                block = snd.read(1 << 16, dtype="float32", always_2d=True)
                if not len(block):
                    break
                blocks.append(block)
                n += len(block)
                if n > max_duration_s * rate:
                    raise AudioError(
                        f"{path} is longer than {max_duration_s / 60:g} min (decoding stopped there); robodance "
                        f"dances to songs of at most {max_duration_s / 60:g} min: cut it "
                        f"(e.g. ffmpeg -i IN -t {max_duration_s:g} OUT.wav)")
    except Exception:
        os.close(r)              # a feeder still writing gets EPIPE and ends
        r = -1
        feeder.join()
        if feed_error:           # the decoder failed because the file did: say which (no fallback decoder)
            raise _read_failed(path, feed_error[0]) from None
        raise
    finally:
        if r >= 0:
            os.close(r)          # a feeder still writing gets EPIPE and ends
            feeder.join()
    if feed_error:
        raise _read_failed(path, feed_error[0])
    return (np.concatenate(blocks) if blocks else np.zeros((0, channels), np.float32)), rate


def _read_failed(path: Path, e: OSError) -> AudioError:
    return AudioError(f"{path} could not be read to its end ({e.strerror or e}); check the disk or copy the "
                      "song somewhere local")


def _salvage(path: Path, frames: int, channels: int) -> np.ndarray:
    """(N, C) float32: what decodes of ``path`` before its decoder fails, read in small blocks."""
    import soundfile as sf

    out = np.empty((frames, channels), dtype=np.float32)
    n = 0
    with _raise_callback_errors(), open(path, "rb") as f, sf.SoundFile(f) as snd:
        with contextlib.suppress(sf.LibsndfileError):
            while n < frames:
                got = snd.read(dtype="float32", always_2d=True, out=out[n:n + _SALVAGE_BLOCK])
                if not len(got):
                    break
                n += len(got)
    return out[:n]


def _read_soundfile(path: Path) -> tuple[np.ndarray, int]:
    """(N, C) float32 samples and the file's rate via libsndfile.

    Rate and length are checked from the header before decoding (an mp3 without a length
    tag: its length after decoding to the end, the header's is a guess). Frames read are
    compared with the header's count in this one place: fewer means a truncated file
    (warning), as does a decoder failing part-way (what decoded before is kept; nothing:
    AudioError) - a Ctrl-C or read error inside libsndfile is re-raised before that.
    """
    import soundfile as sf

    failed = None
    # through a Python file object: libsndfile refuses paths longer than its own buffer (~1 KB)
    # that the OS opens fine
    with _raise_callback_errors(), open(path, "rb") as f, sf.SoundFile(f) as snd:
        rate, channels, guessed = int(snd.samplerate), snd.channels, snd.frames
        to_eof = snd.format == "MP3" and not _mp3_length_is_exact(path)
        _check_rate_and_length(path, rate, 0 if to_eof else snd.frames)
        promised = _header_frames(snd)
        if not to_eof:
            try:
                data = snd.read(dtype="float32", always_2d=True)
            except sf.LibsndfileError as err:  # salvaged below, once a swallowed Ctrl-C is re-raised
                failed = err
    if to_eof:  # nothing is promised: whatever decodes to the end is the song
        data, rate = _read_to_eof(path, MAX_DURATION_S)       # refuses a song past the maximum itself
        _check_rate_and_length(path, rate, data.shape[0])
        return data, rate
    if failed is not None:
        data = _salvage(path, guessed, channels)
        if data.shape[0] == 0:
            raise AudioError(
                f"{path} is cut short or damaged: its header promises {promised / rate:.2f} s of audio but "
                f"none of it decodes ({_sf_message(failed)}); re-download or re-export the song"
            ) from failed
    n = data.shape[0]
    if failed is not None:
        log.warning("%s is cut short or damaged: its header promises %.2f s of audio, %.2f s decode before "
                    "the damage (%s); using what is there (re-download or re-export the song for all of it)",
                    path, promised / rate, n / rate, _sf_message(failed))
    elif n < promised * (1.0 - SHORT_READ_TOLERANCE):
        log.warning("%s is cut short: its header promises %.2f s of audio, the file holds %.2f s; "
                    "using what is there (re-download or re-export the song for all of it)",
                    path, promised / rate, n / rate)
    return data, rate


def _read_fallback(path: Path) -> tuple[np.ndarray, int]:
    """(N, 1) float32 samples via librosa/audioread (mp3 on old libsndfile)."""
    import warnings

    import librosa

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        y, rate = librosa.load(str(path), sr=None, mono=True)
    return np.asarray(y, dtype=np.float32)[:, None], int(rate)


def _starts_with(path: Path, magic: bytes) -> bool:
    with open(path, "rb") as f:
        return f.read(len(magic)) == magic


def resample(samples: np.ndarray, *, from_rate_hz: int, to_rate_hz: int) -> np.ndarray:
    """Resample a (N,) float32 signal with a polyphase filter (scipy.signal.resample_poly)."""
    if from_rate_hz == to_rate_hz:
        return samples.astype(np.float32, copy=False)
    from math import gcd

    from scipy.signal import resample_poly

    g = gcd(int(from_rate_hz), int(to_rate_hz))
    up, down = int(to_rate_hz) // g, int(from_rate_hz) // g
    return resample_poly(samples, up, down).astype(np.float32)


def clip_outliers(y: np.ndarray, *, source: str) -> np.ndarray:
    """``y`` with samples beyond +-MAX_SAMPLE_FULL_SCALE clipped to it (a warning names how many)."""
    over = np.abs(y) > MAX_SAMPLE_FULL_SCALE
    if not over.any():
        return y
    log.warning("%s: %d sample(s) beyond %g x full scale (largest %.3g) clipped to it; the file may be damaged",
                source, int(over.sum()), MAX_SAMPLE_FULL_SCALE, float(np.max(np.abs(y[over]))))
    return np.clip(y, -MAX_SAMPLE_FULL_SCALE, MAX_SAMPLE_FULL_SCALE)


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
    y = clip_outliers(y, source=source)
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

    Raises AudioError for a missing path, a directory or pipe, a file that is not
    audio, an empty file, a header rate below MIN_SAMPLE_RATE_HZ or length above
    MAX_DURATION_S (both before decoding), audio shorter than MIN_DURATION_S,
    silence (peak below SILENCE_PEAK_DBFS) and non-finite samples. Warns (and goes
    on) for a file shorter than its header, for one whose decoder fails part-way
    (what decodes before the damage is used) and for channels that cancel in the
    mix (then the loudest channel is used). A KeyboardInterrupt while reading
    always propagates: never a shortened song.
    """
    if int(sample_rate_hz) <= 0:
        raise AudioError(f"sample rate must be a positive number of Hz, got {sample_rate_hz!r}")
    sample_rate_hz = int(sample_rate_hz)
    p = Path(path)
    if not p.exists():
        raise AudioError(f"song file {p} does not exist; check the path")
    if p.is_dir():
        raise AudioError(f"{p} is a directory, not a song file; give a .wav/.mp3/.ogg/.flac file")
    st = p.stat()
    if not stat.S_ISREG(st.st_mode):  # a pipe's size is 0 and it cannot be seeked: say what it is
        kind = "a pipe" if stat.S_ISFIFO(st.st_mode) else "not a regular file"
        raise AudioError(f"{p} is {kind}; robodance reads songs from files: save the song to a file "
                         "(e.g. cat ... > song.wav) and give that path")
    if st.st_size == 0:
        raise AudioError(f"{p} is empty (0 bytes); give a real audio file")

    try:
        data, file_rate = _read_soundfile(p)
    except AudioError:  # rate/length refused from the header: no fallback
        raise
    except Exception as sf_err:  # soundfile raises LibsndfileError/RuntimeError/TypeError
        # LibsndfileError's str() names the file object (<_io.BufferedReader name=...>): use its bare
        # message, the path is ours
        sf_msg = _sf_message(sf_err)
        if p.suffix.lower() in (".mp3", ".m4a", ".aac", ".mp4", ".wma"):
            try:
                data, file_rate = _read_fallback(p)
            except Exception as fb_err:
                raise AudioError(
                    f"{p} is not an audio file soundfile can read: {sf_msg}; "
                    f"the librosa/audioread fallback failed too: {str(fb_err) or type(fb_err).__name__}"
                ) from fb_err
            log.info("loaded %s through the librosa/audioread fallback", p)
            _check_rate_and_length(p, file_rate, data.shape[0])
        elif _starts_with(p, b"fLaC"):  # a FLAC cut inside its metadata fails to open, not to read
            raise AudioError(f"{p} is a FLAC file cut short or damaged ({sf_msg}); "
                             "re-download or re-export the song") from sf_err
        else:
            raise AudioError(
                f"{p} is not an audio file soundfile can read: {sf_msg}; "
                "convert it to wav, flac, ogg or mp3"
            ) from sf_err

    if data.shape[0] == 0:
        raise AudioError(f"{p} is empty (0 audio samples); give a song of at least {MIN_DURATION_S:g} s")
    n_channels = data.shape[1]
    if n_channels > 1:
        mono = data.mean(axis=1, dtype=np.float64).astype(np.float32)
        # Loud channels that cancel in the mix (one phase-inverted) would look silent: use the
        # loudest channel. Peaks via max/min avoid an |data| copy of the whole song.
        ch_peak = np.maximum(data.max(axis=0), -data.min(axis=0))
        loud = int(np.argmax(ch_peak))
        mix_peak = float(np.max(np.abs(mono)))
        audible = ch_peak[loud] >= 10 ** (SILENCE_PEAK_DBFS / 20)  # else it is plain silence: say so below
        if audible and mix_peak < ch_peak[loud] * 10 ** (-MONO_CANCEL_DB / 20):
            mix_db = 20 * np.log10(mix_peak) if mix_peak > 0 else -np.inf
            log.warning("%s: the channels cancel out when mixed to mono (mix peak %.1f dBFS, channel %d "
                        "peak %.1f dBFS; one is probably phase-inverted); using channel %d alone",
                        p, mix_db, loud + 1, 20 * np.log10(ch_peak[loud]), loud + 1)
            mono = np.ascontiguousarray(data[:, loud])
    else:
        mono = data[:, 0]
    del data
    if not np.all(np.isfinite(mono)):
        validate_samples(mono, sample_rate_hz=file_rate, source=str(p))
    duration_s = mono.size / float(file_rate)
    if duration_s < MIN_DURATION_S:
        raise AudioError(
            f"{p} is too short: {duration_s:.2f} s of audio, robodance needs at least "
            f"{MIN_DURATION_S:g} s to find beats"
        )
    y = resample(clip_outliers(mono, source=str(p)), from_rate_hz=file_rate, to_rate_hz=sample_rate_hz)
    # the resampler overshoots clipped samples a little: clipped again, without a second warning
    y = np.clip(y, -MAX_SAMPLE_FULL_SCALE, MAX_SAMPLE_FULL_SCALE)
    y = validate_samples(y, sample_rate_hz=sample_rate_hz, source=str(p))
    log.debug("loaded %s: %d ch at %d Hz -> mono %d Hz, %.2f s", p, n_channels, file_rate,
              sample_rate_hz, y.size / sample_rate_hz)
    return y, sample_rate_hz
