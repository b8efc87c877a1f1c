"""A sound-chip renderer for MIDI: square, pulse, triangle, wavetable and two-operator FM voices.

The beat network heard its training music only through sampled General MIDI fonts, and loses about
0.1 F on real scores played through a font it never heard (session 6: FM and other sample sets).
Home-computer and console music is made by sound chips, not samples, so this renders the same MIDI
(composed pieces, MIDI written by people, beatless notes) the way such chips sound, as a further
"font" for training (``synth_midi.use_soundfont(CHIP)``). Everything is drawn from the notes
themselves (a hash of them), so a MIDI file always renders to the same audio.

What it imitates, from the chips' public data sheets and common knowledge of chip music (no
recording of any such music was used): a programmable sound generator in the manner of the
AY-3-8910 (square tones whose pitch is a 12-bit divider of the chip clock, so high notes are out of
tune; 16 logarithmic volume steps; a noise generator whose sample-and-hold rate colours the noise);
32-step 8-bit wavetables in the manner of Konami's SCC; two-operator FM in the manner of the YM2413
(a sine carrier phase-modulated by a sine at a frequency ratio, the modulation decaying); chords of
a voice that has fewer channels than notes played as fast arpeggios at the 50 or 60 Hz frame rate;
note starts on the frame grid; drums from noise and pitch-swept tones.

Written for this project (no code of an emulator was used); numpy and scipy (the low-pass).
"""

from __future__ import annotations

import zlib

import numpy as np

#: AY-3-8910 clock on a home computer (Hz); a tone's pitch is CLOCK / (16 * divider).
PSG_CLOCK_HZ = 1_789_772.5
#: Version of the sound: part of the training cache's recipe, so a change here re-renders
#: (2: arpeggios keep the music's time at 60 Hz frames; the output low-pass stays below Nyquist).
VERSION = 2

_KICKS = {35, 36}
_SNARES = {37, 38, 39, 40}
_HATS = {42, 44, 46, 54, 69, 70, 82}
_CYMBALS = {49, 51, 52, 53, 55, 57, 59}


def _seed_of(pm) -> int:
    """A seed from the notes (start, end, pitch, velocity, program and drum flag of every note, in order)."""
    rows = [(n.start, n.end, n.pitch, n.velocity, float(i.program), float(i.is_drum))
            for i in pm.instruments for n in i.notes]
    return zlib.crc32(np.asarray(rows, dtype=np.float64).tobytes()) if rows else 0


def _hz(pitch) -> float | np.ndarray:
    """Equal-tempered frequency of a MIDI pitch (A4 = 69 = 440 Hz)."""
    return 440.0 * 2.0 ** ((np.asarray(pitch, dtype=np.float64) - 69) / 12.0)


def _stepped(e: np.ndarray) -> np.ndarray:
    """An envelope on 16 levels about 3 dB apart (AY-3-8910 style); level 0 is silence."""
    lvl = np.clip(np.round(15 + 20 * np.log10(np.maximum(e, 1e-6)) / 3.0), 0, 15)
    return np.where(lvl > 0, 10 ** ((lvl - 15) * 3.0 / 20), 0.0)


def _psg_pitch(hz: np.ndarray) -> np.ndarray:
    """The frequency a 12-bit tone divider actually gives for the wanted one."""
    div = np.clip(np.round(PSG_CLOCK_HZ / (16.0 * hz)), 1, 4095)
    return PSG_CLOCK_HZ / (16.0 * div)


def _wave(kind: dict, phase: np.ndarray, env_mod: np.ndarray | None = None) -> np.ndarray:
    """A waveform at ``phase`` (in cycles of the note's frequency): period 1, or 1 / ratio for FM with a
    modulator below the carrier."""
    frac = phase % 1.0
    k = kind["wave"]
    if k == "pulse":
        return np.where(frac < kind["duty"], 1.0, -1.0)
    if k == "triangle":
        # a triangle of 16 steps (4 bits), as on console chips: levels 0-15 mapped to -1..1
        level = np.minimum(np.floor(np.abs(2 * frac - 1) * 16), 15)
        return (level - 7.5) / 7.5
    if k == "table":
        table = kind["table"]
        return table[(frac * table.size).astype(int) % table.size]
    # two-operator FM: sin(2 pi phase + index * sin(2 pi ratio phase + mod_phase))
    index = kind["index"] * (env_mod if env_mod is not None else 1.0)
    return np.sin(2 * np.pi * phase + index * np.sin(2 * np.pi * kind["ratio"] * phase + kind["mod_phase"]))


def _voice(rng: np.random.Generator, palette: str, program: int) -> dict:
    """A voice for one instrument: waveform, envelope, volume steps, vibrato, polyphony."""
    bass = 32 <= program < 40
    if palette == "psg":
        wave = "triangle" if bass and rng.random() < 0.4 else "pulse"
    elif palette == "scc":
        wave = "table" if rng.random() < 0.8 else "pulse"
    else:
        wave = "fm" if rng.random() < 0.85 else "pulse"
    v = {"wave": wave,
         "duty": float(rng.choice([0.5, 0.5, 0.25, 0.125])),
         "attack_s": float(rng.choice([0.0, 0.002, 0.01, 0.03])),
         "decay_s": float(rng.uniform(0.04, 0.8)),
         "sustain": float(rng.choice([0.0, rng.uniform(0.2, 1.0)])),
         "release_s": float(rng.uniform(0.01, 0.2)),
         "steps": bool(palette == "psg" or rng.random() < 0.4),  # 16 logarithmic volume steps
         "vibrato": float(rng.uniform(0.002, 0.01)) if rng.random() < 0.3 else 0.0,
         "vib_hz": float(rng.uniform(4.5, 7.0)),
         "psg_pitch": bool(palette == "psg"),
         "octave": -1 if bass and rng.random() < 0.3 else 0,
         "gain": float(rng.uniform(0.4, 1.0)),
         # a chord on a voice of one channel: an arpeggio of 1-3 frames per note
         "arp_frames": int(rng.choice([1, 2, 3])) if rng.random() < (0.6 if palette == "psg" else 0.3) else 0}
    if wave == "table":
        h = np.arange(1, 9)
        amp = rng.uniform(0, 1, 8) / h ** rng.uniform(0.5, 1.5)
        ph = rng.uniform(0, 2 * np.pi, 8)
        t = np.arange(32) / 32
        table = (amp[:, None] * np.sin(2 * np.pi * h[:, None] * t + ph[:, None])).sum(0)
        v["table"] = np.round(table / max(np.max(np.abs(table)), 1e-9) * 127) / 127  # 8-bit samples
    if wave == "fm":
        v.update(ratio=float(rng.choice([0.5, 1, 1, 2, 2, 3, 4, 7])), index=float(rng.uniform(0.3, 4.0)),
                 mod_decay_s=float(rng.uniform(0.03, 1.0)), mod_phase=float(rng.uniform(0, np.pi)))
    return v


def _envelope(v: dict, n_on: int, n_rel: int, sr: int) -> np.ndarray:
    """Attack-decay-sustain over the held part, then release; stepped if the voice is."""
    t = np.arange(n_on + n_rel) / sr
    att = v["attack_s"]
    e = np.where(t < att, t / max(att, 1e-9), v["sustain"] + (1 - v["sustain"]) * np.exp(-(t - att) / v["decay_s"]))
    if n_rel:
        held = e[n_on - 1] if n_on else 0.0
        e[n_on:] = held * np.exp(-np.arange(n_rel) / (v["release_s"] * sr))
    return _stepped(e) if v["steps"] else e


def _render_notes(v: dict, notes: list, sr: int, n: int, frame_s: float) -> np.ndarray:
    y = np.zeros(n)
    for note in notes:
        start = round(note.start / frame_s) * frame_s  # events happen on the frame interrupt
        k0 = int(start * sr)
        if k0 >= n:
            continue
        n_on = max(1, int((note.end - note.start) * sr))
        n_rel = int(4 * v["release_s"] * sr)
        m = min(n_on + n_rel, n - k0)
        hz = float(_hz(note.pitch + 12 * v["octave"]))
        if v["psg_pitch"]:
            hz = float(_psg_pitch(np.asarray([hz]))[0])
        t = np.arange(m) / sr
        f = hz * (1 + v["vibrato"] * np.sin(2 * np.pi * v["vib_hz"] * t)) if v["vibrato"] else hz
        phase = np.cumsum(np.broadcast_to(f, t.shape)) / sr
        env = _envelope(v, n_on, n_rel, sr)[:m]
        mod = np.exp(-t / v["mod_decay_s"]) if v["wave"] == "fm" else None
        y[k0:k0 + m] += _wave(v, phase, mod) * env * (note.velocity / 127.0)
    return y


def _render_arpeggio(v: dict, notes: list, sr: int, n: int, frame_s: float) -> np.ndarray:
    """One channel for a part with chords: at each step of ``arp_frames`` frames it plays the next of
    the notes that are held, with the volume envelope of the newest of them."""
    step = v["arp_frames"] * frame_s
    n_steps = int(np.ceil(n / sr / step))
    on = np.zeros(n_steps, dtype=bool)
    hz = np.zeros(n_steps)
    vel = np.zeros(n_steps)
    since = np.zeros(n_steps)  # seconds since the newest held note began
    starts = np.array([nt.start for nt in notes])
    ends = np.array([max(nt.end, nt.start + step) for nt in notes])
    pitches = np.array([nt.pitch + 12 * v["octave"] for nt in notes], dtype=float)
    vels = np.array([nt.velocity for nt in notes], dtype=float)
    for j in range(n_steps):
        t = j * step
        held = np.flatnonzero((starts <= t + 1e-9) & (ends > t))
        if held.size == 0:
            continue
        held = held[np.argsort(pitches[held], kind="stable")]
        i = held[j % held.size]
        on[j], hz[j], vel[j] = True, _hz(pitches[i]), vels[held].max()
        since[j] = t - starts[held].max()
    if v["psg_pitch"]:
        hz = np.where(on, _psg_pitch(np.maximum(hz, 1.0)), 0.0)
    # each sample takes the step its own time falls in (a step is not a whole number of samples at
    # 60 Hz: repeating steps of round(step * sr) samples would drift off the music's time)
    t = np.arange(n) / sr
    idx = np.minimum((t / step).astype(np.int64), n_steps - 1)
    f, a = hz[idx], np.where(on, vel / 127.0, 0.0)[idx]
    age = since[idx] + (t - idx * step)
    e = v["sustain"] + (1 - v["sustain"]) * np.exp(-age / v["decay_s"])
    if v["steps"]:
        e = _stepped(e)
    phase = np.cumsum(f) / sr
    mod = np.exp(-age / v["mod_decay_s"]) if v["wave"] == "fm" else None
    return _wave(v, phase, mod) * e * a


def _noise(rng: np.random.Generator, m: int, hold: int) -> np.ndarray:
    """White noise held for ``hold`` samples (a noise generator clocked slower than the output)."""
    return np.repeat(rng.choice([-1.0, 1.0], size=m // hold + 1), hold)[:m]


def _render_drums(rng: np.random.Generator, notes: list, sr: int, n: int, frame_s: float, steps: bool) -> np.ndarray:
    kit = {"kick_hz": rng.uniform(50, 160), "kick_sweep": rng.uniform(1.5, 6.0), "kick_dec": rng.uniform(0.03, 0.2),
           "kick_noise": rng.random() < 0.3, "snare_dec": rng.uniform(0.04, 0.25), "snare_tone": rng.uniform(0, 0.8),
           "snare_hold": int(rng.integers(1, 4)), "hat_dec": rng.uniform(0.01, 0.08), "hat_hold": 1,
           "tone_wave": {"wave": "pulse", "duty": 0.5} if rng.random() < 0.6 else {"wave": "triangle"}}
    y = np.zeros(n)
    cache: dict[int, np.ndarray] = {}

    def sound(key: int) -> np.ndarray:
        if key in cache:
            return cache[key]
        if key in _KICKS:
            m = int(4 * kit["kick_dec"] * sr)
            t = np.arange(m) / sr
            f = kit["kick_hz"] * (1 + kit["kick_sweep"] * np.exp(-t / 0.015))
            x = _wave(kit["tone_wave"], np.cumsum(f) / sr)
            if kit["kick_noise"]:
                x = 0.7 * x + 0.3 * _noise(rng, m, 8)
            x = x * np.exp(-t / kit["kick_dec"])
        elif key in _SNARES:
            m = int(4 * kit["snare_dec"] * sr)
            t = np.arange(m) / sr
            x = (_noise(rng, m, kit["snare_hold"]) + kit["snare_tone"] * _wave(kit["tone_wave"], 200 * t)) \
                * np.exp(-t / kit["snare_dec"])
        elif key in _HATS or key in _CYMBALS:
            dec = kit["hat_dec"] * (8 if key in _CYMBALS or key == 46 else 1)
            m = int(4 * dec * sr)
            t = np.arange(m) / sr
            x = _noise(rng, m, kit["hat_hold"]) * np.exp(-t / dec)
            x = np.diff(x, prepend=0.0) * 0.5  # brighter
        else:  # toms and the rest: a falling tone at the key's pitch
            m = int(0.25 * sr)
            t = np.arange(m) / sr
            f = _hz(key) * (1 + 0.5 * np.exp(-t / 0.03))
            x = _wave(kit["tone_wave"], np.cumsum(f) / sr) * np.exp(-t / 0.08)
        if steps:
            env = np.abs(x)
            x = np.sign(x) * np.round(env * 15) / 15
        cache[key] = x
        return x

    for note in notes:
        k = int(round(note.start / frame_s) * frame_s * sr)
        x = sound(int(note.pitch)) * (note.velocity / 127.0)
        m = min(x.size, n - k)
        if m > 0:
            y[k:k + m] += x[:m]
    return y


def render_chip(pm, *, sample_rate_hz: int, duration_s: float) -> np.ndarray:
    """Render a PrettyMIDI through sound-chip voices to (N,) float32 mono, peak 0.9.

    One palette per file, drawn from its notes: "psg" (square, pulse and triangle tones, stepped
    volume, detuned high notes, arpeggiated chords), "scc" (wavetables) or "fm" (two-operator FM),
    each with a noise-and-tone drum kit; then a one-pole low-pass (the output stage) at 3-12 kHz.
    """
    sr = int(sample_rate_hz)
    n = int(duration_s * sr)
    rng = np.random.default_rng(_seed_of(pm))
    palette = str(rng.choice(["psg", "scc", "fm"]))
    frame_s = 1.0 / float(rng.choice([50.0, 60.0]))
    y = np.zeros(n)
    for inst in pm.instruments:
        if not inst.notes:
            continue
        if inst.is_drum:
            part = _render_drums(rng, inst.notes, sr, n, frame_s, steps=palette == "psg")
            y += part * rng.uniform(0.4, 1.0)
            continue
        v = _voice(rng, palette, int(inst.program))
        notes = sorted(inst.notes, key=lambda x: x.start)
        chords = any(b.start < a.end - 0.02 for a, b in zip(notes, notes[1:]))
        if chords and v["arp_frames"]:
            part = _render_arpeggio(v, notes, sr, n, frame_s)
        else:
            part = _render_notes(v, notes, sr, n, frame_s)
        y += part * v["gain"]
    # the output stage: a one-pole low-pass
    fc = min(rng.uniform(3000, 12000), 0.45 * sr)
    a = float(np.exp(-2 * np.pi * fc / sr))
    from scipy.signal import lfilter

    y = lfilter([1 - a], [1, -a], y)
    peak = float(np.max(np.abs(y))) if y.size else 0.0
    return (0.9 * y / peak).astype(np.float32) if peak > 0 else y.astype(np.float32)
