"""The built-in demo song, made by the robodance project itself.

A deterministic numpy synthesis (no samples, no third-party audio): 4/4 at
DEMO_TEMPO_BPM, a one-bar count-in on sticks and hats, then kick on 1 and 3 (plus a pickup on
the "and" of 3 every second bar), snare on 2 and 4, eighth-note hats, an
eighth-note bass line following the chord roots and soft sustained triads in the
progression C - G - Am - F, ending on a final hit on the "one" of the next
bar. Its beats and downbeats are known exactly, so it is
also a known-answer test signal for the beat tracker.

Released with robodance under the project's licence.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: Tempo of the demo song, beats per minute.
DEMO_TEMPO_BPM = 116.0
#: Beats per bar (4/4).
DEMO_BEATS_PER_BAR = 4
#: Number of bars (the first is a count-in on sticks and hats).
DEMO_N_BARS = 14
#: Time of the first beat (a downbeat), seconds from the start of the file.
DEMO_FIRST_BEAT_S = 0.5
#: Time after the final beat (the closing hit on the "one"), seconds.
DEMO_TAIL_S = 1.5
#: Sample rate used by :func:`write_demo_wav` unless told otherwise.
DEMO_SAMPLE_RATE_HZ = 44100

_BEAT_S = 60.0 / DEMO_TEMPO_BPM
# 14 full bars and a final hit on the "one" of bar 15 (kick + tonic chord) that rings out.
_N_BEATS = DEMO_N_BARS * DEMO_BEATS_PER_BAR + 1

# Chord progression C - G - Am - F (MIDI note numbers of the triads, roots for the bass).
_CHORDS = ((60, 64, 67), (59, 62, 67), (57, 60, 64), (57, 60, 65))
_ROOTS = (36, 43, 45, 41)


def demo_duration_s() -> float:
    """Length of the demo song in seconds."""
    return DEMO_FIRST_BEAT_S + _N_BEATS * _BEAT_S + DEMO_TAIL_S


def demo_beats_s() -> np.ndarray:
    """(B,) float64 exact beat times of the demo song, seconds."""
    return DEMO_FIRST_BEAT_S + np.arange(_N_BEATS) * _BEAT_S


def demo_downbeats_s() -> np.ndarray:
    """(D,) float64 exact downbeat (bar start) times of the demo song, seconds."""
    return demo_beats_s()[::DEMO_BEATS_PER_BAR]


def _midi_hz(note: float) -> float:
    return 440.0 * 2.0 ** ((note - 69.0) / 12.0)


def _kick(sr: int) -> np.ndarray:
    t = np.arange(int(0.35 * sr)) / sr
    f = 45.0 + 110.0 * np.exp(-t / 0.03)                 # pitch sweep 155 -> 45 Hz
    phase = 2 * np.pi * np.cumsum(f) / sr
    return (np.sin(phase) * np.exp(-t / 0.12) * 0.9).astype(np.float32)


def _snare(sr: int, rng: np.random.Generator) -> np.ndarray:
    n = int(0.22 * sr)
    t = np.arange(n) / sr
    noise = rng.standard_normal(n)
    noise = np.diff(noise, prepend=0.0)                  # first difference: tilt towards highs
    body = np.sin(2 * np.pi * 185.0 * t) * np.exp(-t / 0.04)
    return ((0.25 * noise * np.exp(-t / 0.06) + 0.5 * body) * 0.8).astype(np.float32)


def _hat(sr: int, rng: np.random.Generator, *, decay_s: float) -> np.ndarray:
    n = int(0.08 * sr)
    t = np.arange(n) / sr
    noise = rng.standard_normal(n)
    noise = np.diff(np.diff(noise, prepend=0.0), prepend=0.0)   # second difference: bright
    return (0.06 * noise * np.exp(-t / decay_s)).astype(np.float32)


def _stick(sr: int) -> np.ndarray:
    """Drumstick click for the count-in: a short woody 1.6 kHz + 2.9 kHz burst."""
    t = np.arange(int(0.05 * sr)) / sr
    tone = np.sin(2 * np.pi * 1600.0 * t) + 0.5 * np.sin(2 * np.pi * 2900.0 * t)
    return (0.35 * tone * np.exp(-t / 0.01)).astype(np.float32)


def _bass_note(sr: int, note: int, length_s: float) -> np.ndarray:
    t = np.arange(int(length_s * sr)) / sr
    f0 = _midi_hz(note)
    wave = sum(np.sin(2 * np.pi * k * f0 * t) / k for k in range(1, 6))   # soft saw, 5 partials
    env = np.minimum(t / 0.005, 1.0) * np.exp(-t / 0.25)
    return (0.22 * wave * env).astype(np.float32)


def _chord(sr: int, notes: tuple[int, ...], length_s: float) -> np.ndarray:
    t = np.arange(int(length_s * sr)) / sr
    out = np.zeros_like(t)
    for note in notes:
        f0 = _midi_hz(note)
        out += np.sin(2 * np.pi * f0 * t) + 0.3 * np.sin(2 * np.pi * 2 * f0 * t) + 0.1 * np.sin(2 * np.pi * 3 * f0 * t)
    env = np.minimum(t / 0.02, 1.0) * np.exp(-t / 1.2) * np.minimum((length_s - t) / 0.05, 1.0)
    return (0.05 * out * env).astype(np.float32)


def _add(buf: np.ndarray, sound: np.ndarray, at_s: float, sr: int) -> None:
    i = int(round(at_s * sr))
    n = min(sound.size, buf.size - i)
    if n > 0:
        buf[i:i + n] += sound[:n]


def demo_song(*, sample_rate_hz: int) -> tuple[np.ndarray, int]:
    """Synthesize the demo song.

    Returns ``(samples, sample_rate_hz)``: (N,) float32 mono, peak 0.9 full scale,
    N = round(demo_duration_s() * sample_rate_hz). Deterministic (fixed RNG seed).
    Beats at :func:`demo_beats_s`, downbeats at :func:`demo_downbeats_s`.
    """
    sr = int(sample_rate_hz)
    if sr < 8000:
        raise ValueError(f"demo_song needs sample_rate_hz >= 8000, got {sample_rate_hz}")
    rng = np.random.default_rng(20240611)
    buf = np.zeros(int(round(demo_duration_s() * sr)), dtype=np.float32)
    kick, snare, stick = _kick(sr), _snare(sr, rng), _stick(sr)
    hat_closed, hat_open = _hat(sr, rng, decay_s=0.012), _hat(sr, rng, decay_s=0.03)
    half = _BEAT_S / 2
    bass_cache: dict[int, np.ndarray] = {}
    chord_cache: dict[int, np.ndarray] = {}
    beats = demo_beats_s()
    for b, t in enumerate(beats):
        bar, pos = divmod(b, DEMO_BEATS_PER_BAR)
        if b == _N_BEATS - 1:       # closing hit: kick, bass root and the tonic chord
            _add(buf, kick, t, sr)
            _add(buf, _bass_note(sr, _ROOTS[0], 1.2), t, sr)
            _add(buf, _chord(sr, _CHORDS[0], DEMO_TAIL_S), t, sr)
            continue
        # Hats on every eighth, accent on the beat.
        _add(buf, hat_closed * (1.0 if pos % 2 == 0 else 0.8), t, sr)
        _add(buf, hat_open if pos == 3 and bar % 2 == 1 else hat_closed * 0.6, t + half, sr)
        if bar == 0:
            _add(buf, stick, t, sr)          # count-in: "1, 2, 3, 4" on the sticks
            continue
        if pos in (0, 2):
            _add(buf, kick, t, sr)
        if pos == 2 and bar % 2 == 0:
            _add(buf, kick * 0.6, t + half, sr)
        if pos in (1, 3):
            _add(buf, snare, t, sr)
        chord_i = (bar - 1) % len(_CHORDS)
        root = _ROOTS[chord_i]
        for k, note in enumerate((root, root + 12)):
            if note not in bass_cache:
                bass_cache[note] = _bass_note(sr, note, half * 0.95)
            _add(buf, bass_cache[note] * (1.0 if k == 0 else 0.7), t + k * half, sr)
        if pos == 0:
            if chord_i not in chord_cache:
                chord_cache[chord_i] = _chord(sr, _CHORDS[chord_i], DEMO_BEATS_PER_BAR * _BEAT_S)
            _add(buf, chord_cache[chord_i], t, sr)
    peak = float(np.max(np.abs(buf)))
    buf *= np.float32(0.9 / peak)
    return buf, sr


def write_demo_wav(path: str | Path, *, sample_rate_hz: int = DEMO_SAMPLE_RATE_HZ) -> Path:
    """Write the demo song to ``path`` as 16-bit PCM mono WAV, atomically (concurrent runs
    never read a torn file); return the path."""
    import io

    import soundfile as sf

    from robodance.fileio import atomic_write_bytes

    y, sr = demo_song(sample_rate_hz=sample_rate_hz)
    buf = io.BytesIO()
    sf.write(buf, y, sr, format="WAV", subtype="PCM_16")
    return atomic_write_bytes(Path(path), buf.getvalue())
