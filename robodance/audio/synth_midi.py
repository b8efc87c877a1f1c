"""Random songs with exact beats: composed MIDI rendered through a General MIDI soundfont.

A development and training source for the beat tracker that shares nothing with
the OpenMSX evaluation songs except the soundfont: every song is composed here
from a seed (drum patterns, a bass line, chords and a melody over a random
chord progression, at a random tempo, metre and swing, with optional tempo
changes, drum breaks, pickups and silent gaps), and the beat and downbeat
times come exactly from the MIDI tempo map (``pretty_midi.get_beats`` /
``get_downbeats``; compound metres such as 6/8 beat on the dotted quarter).

Rendering uses ``tinysoundfont`` and the ``TimGM6mb.sf2`` General MIDI font
shipped inside the ``pretty_midi`` wheel (see the project's data-sources
reference §4.2). Both are development dependencies (``pip install pretty_midi``
and ``pip install --no-deps tinysoundfont==0.3.7``), imported only here.

The composed MIDI is the project's own work, so audio rendered from it may be
redistributed together with the soundfont's licence (TimGM6mb: GPL-2.0).

Command line (writes NAME.wav, NAME.beats.txt, NAME.downbeats.txt, NAME.json)::

    python -m robodance.audio.synth_midi OUT_DIR --n 40 --seed 1000 --seconds 60
"""

from __future__ import annotations

import argparse
import contextlib
import contextvars
import json
import logging
import os
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from robodance.audio.chip_synth import VERSION as CHIP_VERSION

log = logging.getLogger(__name__)

#: General MIDI drum keys (channel 10).
KICK, SNARE, RIM, CLAP, HAT_CLOSED, HAT_PEDAL, HAT_OPEN, RIDE, CRASH, TOM_LO, TOM_HI, SHAKER, COWBELL = (
    36, 38, 37, 39, 42, 44, 46, 51, 49, 45, 50, 70, 56)

#: GM programs by role (0-based program numbers).
BASS_PROGRAMS = [32, 33, 34, 35, 36, 37, 38, 39, 43, 58, 0, 19, 70, 42]
CHORD_PROGRAMS = [0, 1, 2, 4, 5, 6, 7, 16, 17, 18, 19, 24, 25, 26, 27, 29, 30, 46, 48, 49, 50, 52, 61, 62, 88, 89,
                  90, 11, 8, 21, 22]
LEAD_PROGRAMS = [40, 41, 56, 57, 60, 64, 65, 66, 68, 71, 72, 73, 74, 75, 78, 80, 81, 82, 9, 10, 12, 13, 14, 105,
                 22, 105, 79, 83, 84]

#: Chord qualities as semitone offsets.
_MAJOR, _MINOR, _DOM7, _MIN7 = (0, 4, 7), (0, 3, 7), (0, 4, 7, 10), (0, 3, 7, 10)


@dataclass(frozen=True)
class SongSpec:
    """What a composed song is made of (all drawn from the seed).

    tempo_bpm: the quarter-note tempo at the start. beats_per_bar / beat_unit:
    the time signature (6/8 counts 2 dotted-quarter beats per bar).
    swing: 0 (straight) .. 1/3 (triplet swing): the off-beat eighth is delayed
    by ``swing`` of a beat. tempo_changes: (bar, new quarter bpm) pairs; ramp:
    gradual change instead of a step. drums: whether a drum kit plays.
    """

    seed: int
    tempo_bpm: float
    numerator: int
    denominator: int
    swing: float
    drums: bool
    tempo_changes: tuple[tuple[int, float], ...]
    ramp: bool
    style: str
    drift: float = 0.0
    programs: dict = field(default_factory=dict)
    #: Extra variation (:func:`draw_extras`): phrase-scale expressive tempo modulation (relative
    #: amplitude) and note-onset timing jitter (s, std).
    rubato: float = 0.0
    jitter_s: float = 0.004
    #: Styled songs (:func:`compose_styled`): (first bar, end bar, tempo factor reached at the end bar,
    #: hold) slowings; with ``hold`` the slower tempo stays (a final ritardando), else "a tempo" after it.
    ritardandi: tuple[tuple[int, int, float, bool], ...] = ()
    #: Styled songs: time (s) of the final chord when the piece ends inside the rendered window, else 0.
    end_s: float = 0.0


def _draw_spec(rng: np.random.Generator, seed: int) -> SongSpec:
    metre = rng.choice(["4/4", "3/4", "6/8", "2/4", "5/4", "12/8"], p=[0.5, 0.18, 0.14, 0.06, 0.05, 0.07])
    num, den = (int(v) for v in metre.split("/"))
    # Beat tempo 60-200 bpm, log-uniform-ish with more mass in 80-160.
    u = rng.random()
    beat_bpm = float(np.exp(rng.uniform(np.log(60.0), np.log(210.0))) if u < 0.5
                     else rng.uniform(80.0, 165.0) if u < 0.8 else rng.uniform(165.0, 210.0))
    # pretty_midi/MIDI tempo is quarter notes per minute; in x/8 compound metres the beat is 3 eighths.
    quarter_bpm = beat_bpm * 1.5 if (den == 8 and num % 3 == 0) else beat_bpm
    swing = 0.0
    if den == 4 and rng.random() < 0.3:
        swing = float(rng.uniform(0.08, 1.0 / 6.0))      # off-beat at 0.58 .. 0.67 of the beat
    drums = bool(rng.random() < 0.6)
    changes: list[tuple[int, float]] = []
    ramp = False
    u = rng.random()
    if u < 0.2:
        changes.append((int(rng.integers(6, 16)), quarter_bpm * float(rng.uniform(0.8, 1.25))))
    elif u < 0.35:
        ramp = True
        changes.append((int(rng.integers(4, 12)), quarter_bpm * float(rng.choice([0.85, 0.9, 1.1, 1.2]))))
    style = str(rng.choice(["rock", "four_floor", "boogie", "oompah", "funk", "ballad", "latin", "march", "shuffle",
                            "tresillo"]))
    # Slow expressive tempo drift (relative amplitude of a sinusoidal tempo modulation).
    drift = float(rng.uniform(0.01, 0.05)) if rng.random() < 0.3 else 0.0
    programs = {
        "bass": int(rng.choice(BASS_PROGRAMS)),
        "chords": int(rng.choice(CHORD_PROGRAMS)),
        "lead": int(rng.choice(LEAD_PROGRAMS)),
        "pad": int(rng.choice([48, 49, 50, 52, 88, 89, 91, 19])),
    }
    return SongSpec(seed=seed, tempo_bpm=quarter_bpm, numerator=num, denominator=den, swing=swing, drums=drums,
                    tempo_changes=tuple(changes), ramp=ramp, style=style, drift=drift, programs=programs)


def _progression(rng: np.random.Generator, n_bars: int) -> list[tuple[int, tuple[int, ...]]]:
    key = int(rng.integers(0, 12))
    minor = rng.random() < 0.4
    if minor:
        pool = [(0, _MINOR), (5, _MINOR), (7, _DOM7), (8, _MAJOR), (3, _MAJOR), (10, _MAJOR), (2, _MIN7)]
    else:
        pool = [(0, _MAJOR), (5, _MAJOR), (7, _DOM7), (9, _MINOR), (2, _MIN7), (4, _MINOR), (10, _MAJOR)]
    loop_len = int(rng.choice([2, 4, 4, 8]))
    loop = [pool[0]] + [pool[int(rng.integers(0, len(pool)))] for _ in range(loop_len - 1)]
    # Harmonic rhythm: 1 chord per bar, sometimes 2 bars per chord.
    per = int(rng.choice([1, 1, 2]))
    out = []
    for b in range(n_bars):
        root, q = loop[(b // per) % loop_len]
        out.append(((key + root) % 12, q))
    return out


class _Composer:
    """Places notes on a (bar, beat-fraction) grid and converts to seconds via the tempo map."""

    def __init__(self, spec: SongSpec, rng: np.random.Generator, n_bars: int):
        import pretty_midi

        self.pm_mod = pretty_midi
        self.spec, self.rng, self.n_bars = spec, rng, n_bars
        self.pm = pretty_midi.PrettyMIDI(initial_tempo=spec.tempo_bpm, resolution=480)
        self.pm.time_signature_changes.append(pretty_midi.TimeSignature(spec.numerator, spec.denominator, 0.0))
        # pretty_midi's rule for get_beats: a numerator that is a multiple of 3 above 3 is compound (6/8 and
        # 12/8 beat on the dotted quarter, 6/4 on the dotted half).
        compound = spec.numerator % 3 == 0 and (spec.denominator == 8 or spec.numerator > 3)
        #: quarter notes per beat, beats per bar, subdivisions per beat.
        self.q_per_beat = 3 * 4.0 / spec.denominator if compound else 4.0 / spec.denominator
        self.beats_per_bar = spec.numerator // 3 if compound else spec.numerator
        self.subdiv = 3 if compound else 2
        self._tempo_map()

    def _tempo_map(self) -> None:
        """Quarter-note position -> seconds, with the spec's step or ramp tempo changes."""
        spec = self.spec
        q_per_bar = self.q_per_beat * self.beats_per_bar
        n_q = int(np.ceil(self.n_bars * q_per_bar)) + 8
        bpm = np.full(n_q, spec.tempo_bpm)
        for bar, new in spec.tempo_changes:
            q0 = int(bar * q_per_bar)
            if spec.ramp:
                q1 = min(n_q, q0 + int(4 * q_per_bar))
                bpm[q0:q1] = np.linspace(bpm[q0 - 1] if q0 > 0 else spec.tempo_bpm, new, q1 - q0)
                bpm[q1:] = new
            else:
                bpm[q0:] = new
        for b0, b1, factor, hold in spec.ritardandi:
            q0, q1 = round(b0 * q_per_bar), min(n_q, round(b1 * q_per_bar))
            if q1 > q0:
                bpm[q0:q1] = bpm[q0:q1] * np.linspace(1.0, factor, q1 - q0)
                if hold:
                    bpm[q1:] = bpm[q1:] * factor
        if spec.drift > 0:
            period_q = float(self.rng.uniform(16.0, 64.0))
            phase = float(self.rng.uniform(0, 2 * np.pi))
            bpm = bpm * (1.0 + spec.drift * np.sin(2 * np.pi * np.arange(n_q) / period_q + phase))
        if spec.rubato > 0:
            # Phrase-scale push and pull: a random piecewise-linear curve with knots every 4-12 quarters
            # (drawn from its own stream, so the rest of the song is the same as without rubato).
            xr = np.random.default_rng(spec.seed + 424_242)
            knots = np.arange(0, n_q + 12, float(xr.uniform(4.0, 12.0)))
            curve = np.interp(np.arange(n_q), knots, xr.uniform(-1.0, 1.0, knots.size))
            bpm = bpm * (1.0 + spec.rubato * curve)
        self.q_bpm = bpm
        self.q_time = np.concatenate([[0.0], np.cumsum(60.0 / bpm)])
        # Write tempo changes into the MIDI at every quarter whose tempo differs from the previous.
        ticks_per_q = self.pm.resolution
        tempi = [(0, float(bpm[0]))]
        for i in range(1, n_q):
            if abs(bpm[i] - bpm[i - 1]) > 1e-9:
                tempi.append((i * ticks_per_q, float(bpm[i])))
        self._midi_tempi = tempi

    def time_of(self, bar: float, beat: float) -> float:
        """Seconds at ``beat`` (float, in beats) of ``bar`` (0-based)."""
        q = (bar * self.beats_per_bar + beat) * self.q_per_beat
        i = int(np.floor(q))
        i = min(max(i, 0), self.q_bpm.size - 1)
        return float(self.q_time[i] + (q - i) * 60.0 / self.q_bpm[i])

    def swung(self, beat: float) -> float:
        """Apply swing to a position in beats (the second eighth of each beat is delayed)."""
        if self.spec.swing <= 0 or self.subdiv != 2:
            return beat
        whole = np.floor(beat)
        frac = beat - whole
        if abs(frac - 0.5) < 1e-6:
            return whole + 0.5 + self.spec.swing
        if abs(frac - 0.25) < 1e-6 or abs(frac - 0.75) < 1e-6:
            return whole + frac + 0.5 * self.spec.swing
        return beat

    def note(self, inst, pitch: int, bar: int, beat: float, length_beats: float, velocity: int,
             jitter_s: float | None = None) -> None:
        js = self.spec.jitter_s if jitter_s is None else jitter_s
        start = self.time_of(bar, self.swung(beat)) + float(self.rng.normal(0.0, js))
        end = self.time_of(bar, self.swung(beat) + length_beats)
        start = max(0.0, start)
        v = int(np.clip(velocity + self.rng.normal(0, 6), 20, 127))
        inst.notes.append(self.pm_mod.Note(velocity=v, pitch=int(pitch), start=start, end=max(end, start + 0.03)))


def _drum_pattern(style: str, bpb: int, subdiv: int, rng: np.random.Generator) -> list[tuple[int, float, int]]:
    """(key, beat position, velocity) hits of one bar."""
    hits: list[tuple[int, float, int]] = []
    hat = int(rng.choice([HAT_CLOSED, HAT_CLOSED, RIDE, SHAKER, HAT_PEDAL]))
    step = 1.0 / subdiv
    for b in range(bpb):
        if style == "four_floor":
            hits.append((KICK, b, 110))
            hits.append((HAT_OPEN if rng.random() < 0.5 else hat, b + 0.5, 85))
            if b % 2 == 1:
                hits.append((CLAP if rng.random() < 0.5 else SNARE, b, 95))
        elif style in ("oompah", "march") or bpb == 3:
            hits.append((KICK if b == 0 else SNARE, b, 105 if b == 0 else 75))
            if style == "march" and rng.random() < 0.5:
                hits.append((SNARE, b + 0.5, 60))
        elif style == "boogie":
            hits.append((KICK if b % 2 == 0 else SNARE, b, 100))
            hits.append((hat, b, 70))
            hits.append((hat, b + 0.5, 70))
        elif style == "funk":
            if b == 0 or rng.random() < 0.3:
                hits.append((KICK, b, 105))
            if rng.random() < 0.35:
                hits.append((KICK, b + 0.75 if subdiv == 2 else b + 2 * step, 90))
            if b % 2 == 1:
                hits.append((SNARE, b, 105))
            for k in range(subdiv * 2):
                hits.append((hat, b + k * step / 2, 55 + (15 if k % 2 == 0 else 0)))
        elif style == "shuffle":              # triplet ride/hat: on the beat and 2/3 through it
            hits.append((KICK if b % 2 == 0 else SNARE, b, 100))
            hits.append((hat, b, 75))
            hits.append((hat, b + 2.0 / 3.0, 65))
        elif style == "tresillo":             # 3+3+2 sixteenths kick over straight snare backbeat
            if b % 2 == 0:
                hits.append((KICK, b, 105))
                hits.append((KICK, b + 0.75, 90))
            else:
                hits.append((KICK, b + 0.5, 90))
                hits.append((SNARE, b, 100))
            hits.append((hat, b, 70))
            hits.append((hat, b + 0.5, 60))
        elif style == "latin":
            if b % 2 == 0:
                hits.append((KICK, b, 100))
            hits.append((RIM, b + (0.5 if b % 2 == 0 else 0.0), 80))
            hits.append((COWBELL if rng.random() < 0.3 else hat, b, 70))
            hits.append((hat, b + 0.5, 60))
        elif style == "ballad":
            if b == 0 or (b == bpb // 2 and bpb >= 4):
                hits.append((KICK, b, 90))
            if b % 2 == 1:
                hits.append((RIM if rng.random() < 0.5 else SNARE, b, 70))
            hits.append((hat, b, 50))
        else:  # rock
            if b % 2 == 0:
                hits.append((KICK, b, 110))
            else:
                hits.append((SNARE, b, 105))
            for k in range(subdiv):
                hits.append((hat, b + k * step, 75 if k == 0 else 60))
            if rng.random() < 0.15:
                hits.append((KICK, b + 0.5, 85))
    return hits


def draw_extras(spec: SongSpec) -> SongSpec:
    """More variation for training songs, drawn from a stream of its own (the base song is unchanged).

    One song in 5 gets phrase-scale rubato (3-12 % tempo push and pull), one in 3
    looser timing (onset jitter 6-18 ms std). (:func:`compose` with ``extras`` also
    changes the arrangement by sections of 4-16 bars.)
    """
    xr = np.random.default_rng(spec.seed + 777_777)
    rubato = float(xr.uniform(0.03, 0.12)) if xr.random() < 0.2 else 0.0
    jitter = float(xr.uniform(0.006, 0.018)) if xr.random() < 0.33 else spec.jitter_s
    return replace(spec, rubato=rubato, jitter_s=jitter)


def compose(seed: int, *, duration_s: float = 60.0, spec: SongSpec | None = None, extras: bool = False):
    """Compose a song. Returns ``(pretty_midi.PrettyMIDI, SongSpec)``; deterministic in ``seed``.

    ``spec`` fixes tempo, metre, swing, drums, tempo changes and style (tests with
    known answers); otherwise they are drawn from the seed too. ``extras`` adds
    :func:`draw_extras` to a drawn spec (the training set of the second model; the
    dev set of the benchmark stays without them).
    """
    import pretty_midi

    rng = np.random.default_rng(seed)
    drawn = _draw_spec(rng, seed)
    if extras:
        drawn = draw_extras(drawn)
    spec = drawn if spec is None else spec
    if not spec.programs:
        spec = replace(spec, programs=drawn.programs)
    beat_s0 = 60.0 / spec.tempo_bpm * (1.5 if (spec.denominator == 8 and spec.numerator % 3 == 0)
                                       else 4.0 / spec.denominator)
    probe_bpb = spec.numerator // 3 if (spec.denominator == 8 and spec.numerator % 3 == 0) else spec.numerator
    n_bars = int(np.ceil(duration_s / (beat_s0 * probe_bpb) * 1.35)) + 2
    c = _Composer(spec, rng, n_bars)
    bpb, sub = c.beats_per_bar, c.subdiv
    prog = _progression(rng, n_bars)

    def inst(program: int, is_drum: bool = False):
        i = pretty_midi.Instrument(program=program, is_drum=is_drum)
        c.pm.instruments.append(i)
        return i

    drums = inst(0, True) if spec.drums else None
    bass = inst(spec.programs["bass"]) if rng.random() < 0.9 else None
    chords = inst(spec.programs["chords"]) if rng.random() < 0.85 else None
    lead = inst(spec.programs["lead"]) if rng.random() < 0.75 else None
    pad = inst(spec.programs["pad"]) if rng.random() < 0.3 else None
    if bass is None and chords is None and drums is None:
        chords = inst(spec.programs["chords"])

    # Sections: an intro bar without drums, breaks (no drums) and gaps (near-silence).
    pickup_bars = int(rng.integers(0, 2))
    drum_off = set(range(pickup_bars))
    if rng.random() < 0.35:
        s = int(rng.integers(4, max(5, n_bars - 4)))
        drum_off |= set(range(s, s + int(rng.integers(2, 5))))
    gap = set()
    if rng.random() < 0.1:
        s = int(rng.integers(6, max(7, n_bars - 3)))
        gap = set(range(s, s + 2))
    base_pattern = _drum_pattern(spec.style, bpb, sub, rng)
    bass_rhythm = rng.choice(["roots", "root_fifth", "walking", "eighths", "syncop", "tresillo", "dotted",
                              "boogie_walk"])
    triplet_lead = sub == 2 and rng.random() < 0.25
    chord_rhythm = rng.choice(["whole", "beats", "offbeats", "oompah", "arp", "stride", "charleston", "syncop"])
    syncopated_lead = rng.random() < 0.35
    accent_offbeat = rng.random() < 0.25
    melody_density = float(rng.uniform(0.25, 0.8))
    lead_oct = int(rng.choice([60, 72]))
    scale = np.array([0, 2, 4, 5, 7, 9, 11] if rng.random() < 0.6 else [0, 2, 3, 5, 7, 8, 10])
    key0 = prog[0][0]
    step = 1.0 / sub
    # extras: the arrangement changes by sections (new drum groove, bass and chord rhythm, melody density,
    # drums in or out), drawn from a stream of its own.
    xs = np.random.default_rng(seed + 555_555)
    section_bars = int(xs.choice([4, 8, 8, 16]))
    styles = ["rock", "four_floor", "boogie", "oompah", "funk", "ballad", "latin", "march", "shuffle", "tresillo"]
    for bar in range(n_bars):
        if extras and bar > 0 and bar % section_bars == 0 and xs.random() < 0.5:
            base_pattern = _drum_pattern(str(xs.choice(styles)), bpb, sub, xs)
            bass_rhythm = xs.choice(["roots", "root_fifth", "walking", "eighths", "syncop", "tresillo", "dotted",
                                     "boogie_walk"])
            chord_rhythm = xs.choice(["whole", "beats", "offbeats", "oompah", "arp", "stride", "charleston",
                                      "syncop"])
            melody_density = float(xs.uniform(0.25, 0.8))
            if xs.random() < 0.25:
                drum_off |= set(range(bar, bar + section_bars))
        if bar in gap:
            continue
        root, q = prog[bar]
        if drums is not None and bar not in drum_off:
            pattern = base_pattern if rng.random() > 0.15 else _drum_pattern(spec.style, bpb, sub, rng)
            for key, pos, vel in pattern:
                if accent_offbeat and pos != int(pos):
                    vel = min(127, vel + 25)
                c.note(drums, key, bar, pos, 0.25, vel)
            if bar % 8 == 0 and rng.random() < 0.6:
                c.note(drums, CRASH, bar, 0.0, 1.0, 95)
            if bar % 4 == 3 and rng.random() < 0.3:     # fill on the last beat
                for k in range(sub * 2):
                    c.note(drums, int(rng.choice([TOM_LO, TOM_HI, SNARE])), bar, bpb - 1 + k * step / 2, 0.2, 90)
        if bass is not None:
            b_root = 36 + root if root < 8 else 24 + root
            for b in range(bpb):
                if bass_rhythm == "roots" and (b == 0 or rng.random() < 0.5):
                    c.note(bass, b_root, bar, b, 0.9, 100 if b == 0 else 85)
                elif bass_rhythm == "root_fifth":
                    c.note(bass, b_root + (0 if b % 2 == 0 else 7), bar, b, 0.8, 95)
                elif bass_rhythm == "walking":
                    c.note(bass, b_root + [0, 4, 7, 9, 12, 10][b % 6] - (0 if q[1] == 4 else (1 if b % 6 == 1 else 0)),
                           bar, b, 0.9, 90)
                elif bass_rhythm == "eighths":
                    for k in range(sub):
                        c.note(bass, b_root + (12 if (k == sub - 1 and rng.random() < 0.3) else 0), bar,
                               b + k * step, step * 0.9, 95 if k == 0 else 80)
                elif bass_rhythm == "tresillo" and b % 2 == 0:   # 3+3+2 sixteenths over two beats
                    for pos, up in ((0.0, 0), (0.75, 7), (1.5, 12)):
                        if b + pos < bpb:
                            c.note(bass, b_root + up, bar, b + pos, 0.6, 100 if pos == 0 else 88)
                elif bass_rhythm == "dotted":                      # dotted eighth + sixteenth
                    c.note(bass, b_root, bar, b, 0.7, 98)
                    c.note(bass, b_root + int(rng.choice([0, 7, 12])), bar, b + 0.75, 0.25, 85)
                elif bass_rhythm == "boogie_walk":                 # root-3-5-6-b7-6-5-3 eighths
                    line = [0, 4, 7, 9, 10, 9, 7, 4]
                    for k in range(sub):
                        c.note(bass, b_root + line[(2 * b + k) % 8], bar, b + k * step, step * 0.9,
                               95 if k == 0 else 82)
                elif bass_rhythm == "syncop":
                    if b == 0:
                        c.note(bass, b_root, bar, 0, 0.7, 105)
                    if rng.random() < 0.5:
                        c.note(bass, b_root + int(rng.choice([0, 7, 12, 10])), bar, b + (1 - step), step, 85)
                elif b == 0:
                    c.note(bass, b_root, bar, b, bpb * 0.9, 100)
        if chords is not None:
            notes = [48 + ((root + iv) % 12) + (12 if (root + iv) % 12 < 5 else 0) for iv in q]
            if chord_rhythm == "whole":
                for p in notes:
                    c.note(chords, p, bar, 0, bpb * 0.95, 70)
            elif chord_rhythm == "beats":
                for b in range(bpb):
                    for p in notes:
                        c.note(chords, p, bar, b, 0.8, 75 if b == 0 else 65)
            elif chord_rhythm == "offbeats":
                for b in range(bpb):
                    for p in notes:
                        c.note(chords, p, bar, b + 0.5 if sub == 2 else b + step, step * 0.8, 80)
            elif chord_rhythm == "oompah":
                for b in range(bpb):
                    if b == 0:
                        c.note(chords, notes[0] - 12, bar, 0, 0.8, 85)
                    else:
                        for p in notes[1:]:
                            c.note(chords, p, bar, b, 0.6, 70)
            elif chord_rhythm == "stride":      # low note on odd beats, chord on even beats (ragtime)
                for b in range(bpb):
                    if b % 2 == 0:
                        c.note(chords, notes[0] - 12, bar, b, 0.45, 85)
                    else:
                        for p in notes:
                            c.note(chords, p, bar, b, 0.45, 75)
            elif chord_rhythm == "charleston":  # on 1 and the "and" of 2, anticipating
                for pos in (0.0, 1.5):
                    if pos < bpb:
                        for p in notes:
                            c.note(chords, p, bar, pos, 0.4, 80)
            elif chord_rhythm == "syncop":      # pushes: "and" positions, long notes
                for b in range(bpb):
                    if rng.random() < 0.6:
                        pos = b + (0.5 if sub == 2 else 2 * step) if rng.random() < 0.7 else float(b)
                        for p in notes:
                            c.note(chords, p, bar, pos, 0.8, 95 if accent_offbeat else 75)
            else:  # arpeggio on the subdivision
                k = 0
                for b in range(bpb):
                    for s in range(sub):
                        c.note(chords, notes[k % len(notes)] + 12 * ((k // len(notes)) % 2), bar, b + s * step,
                               step * 0.9, 70 if s == 0 else 60)
                        k += 1
        if pad is not None and bar % 2 == 0:
            for p in (60 + root % 12, 64 + root % 12):
                c.note(pad, p, bar, 0, bpb * 2 * 0.95, 50)
        if lead is not None and bar >= pickup_bars:
            pos = 0.0
            while pos < bpb:
                dur = float(rng.choice([step, step, 2 * step, 1.0, 1.5 if sub == 2 else 1.0, 2.0]))
                if triplet_lead and rng.random() < 0.5 and pos == int(pos):
                    dur = 1.0 / 3.0
                if rng.random() < melody_density:
                    deg = int(rng.integers(0, 7))
                    pitch = lead_oct + key0 + scale[deg] + (12 if rng.random() < 0.2 else 0)
                    start = pos + (step if (syncopated_lead and rng.random() < 0.3) else 0.0)
                    if start < bpb:
                        c.note(lead, int(pitch), bar, start, min(dur, bpb - start) * 0.9,
                               (70 if start == int(start) else 85) if accent_offbeat else
                               (80 if start == int(start) else 70))
                pos += dur
    # Tempo map into the MIDI (pretty_midi keeps tempo changes in _tick_scales).
    ticks = c.pm.resolution
    scales = []
    for tick, bpm in c._midi_tempi:
        scales.append((int(tick), 60.0 / (float(bpm) * ticks)))
    c.pm._tick_scales = scales
    c.pm._update_tick_to_time(int(np.ceil(duration_s * 1.5 * spec.tempo_bpm / 60 * ticks * 2)) + ticks * 64)
    # Notes were placed in seconds from our own tempo map, which equals the MIDI one.
    for i in c.pm.instruments:
        i.notes = [n for n in i.notes if n.start < duration_s]
        for n in i.notes:
            n.end = min(n.end, duration_s + 2.0)
    return c.pm, spec


# --------------------------------------------------------------------------------------
# Styled pieces: march, waltz, ragtime, swing, blues, boogie, 5/4 and 6/4, with phrase
# structure, motif-based melodies, pickups, tempo changes between sections and endings.
# --------------------------------------------------------------------------------------

#: The styles of :func:`compose_styled` (names only; every pattern below is written from the
#: textbook description of the style, nothing is taken from any evaluation song).
STYLES = ("march", "waltz", "ragtime", "swing", "blues", "boogie", "five_four", "six_four")

# Chords as (root offset from the key, quality).
_I, _IV, _V7, _ii, _vi = (0, _MAJOR), (5, _MAJOR), (7, _DOM7), (2, _MIN7), (9, _MINOR)
_I7, _IV7, _II7, _VI7, _III7 = (0, _DOM7), (5, _DOM7), (2, _DOM7), (9, _DOM7), (4, _DOM7)
_i, _iv, _VI = (0, _MINOR), (5, _MINOR), (8, _MAJOR)
#: Four-bar phrases of functional harmony (major and minor).
_PHRASES_MAJOR = [[_I, _IV, _V7, _I], [_I, _vi, _ii, _V7], [_I, _I, _V7, _V7], [_V7, _V7, _I, _I],
                  [_I, _IV, _I, _V7], [_ii, _V7, _I, _I], [_IV, _I, _V7, _I], [_I, _V7, _vi, _IV],
                  [_VI7, _II7, _V7, _I], [_I, _VI7, _II7, _V7]]
_PHRASES_MINOR = [[_i, _iv, _V7, _i], [_i, _VI, _iv, _V7], [_i, _i, _V7, _V7], [_iv, _i, _V7, _i]]
_BLUES = [_I7, _I7, _I7, _I7, _IV7, _IV7, _I7, _I7, _V7, _IV7, _I7, _V7]
_BLUES_QUICK = [_I7, _IV7, _I7, _I7, _IV7, _IV7, _I7, _I7, _V7, _IV7, _I7, _V7]
_SWING_BRIDGE = [_III7, _III7, _VI7, _VI7, _II7, _II7, _V7, _V7]

#: Per style: (metres with weights, quarter-note bpm range per metre, drums probability, swing
#: probability, programs by role).
_STYLE_TABLE = {
    "march": {"metres": [((2, 4), 0.5), ((6, 8), 0.35), ((4, 4), 0.15)], "drums": 0.75,
              "bass": [58, 57, 32, 33, 43], "chords": [61, 60, 0, 21, 48, 62, 56],
              "lead": [56, 71, 73, 72, 61, 57, 65, 68]},
    "waltz": {"metres": [((3, 4), 1.0)], "drums": 0.3,
              "bass": [32, 33, 43, 0, 58, 42], "chords": [48, 49, 0, 21, 4, 46, 24, 61, 52],
              "lead": [40, 73, 71, 68, 0, 21, 11, 56, 41]},
    "ragtime": {"metres": [((2, 4), 0.6), ((4, 4), 0.4)], "drums": 0.2,
                "bass": [0, 1, 2, 3], "chords": [0, 1, 2, 3, 105], "lead": [0, 1, 2, 3, 105, 56, 71, 24]},
    "swing": {"metres": [((4, 4), 1.0)], "drums": 0.85,
              "bass": [32, 33, 34, 35], "chords": [0, 4, 24, 26, 61, 66, 11, 16],
              "lead": [65, 66, 64, 56, 57, 71, 11, 26, 73]},
    "blues": {"metres": [((4, 4), 0.7), ((12, 8), 0.3)], "drums": 0.8,
              "bass": [32, 33, 34, 35, 0], "chords": [0, 16, 17, 27, 29, 2, 4, 25],
              "lead": [29, 30, 27, 22, 65, 66, 56, 26, 16]},
    "boogie": {"metres": [((4, 4), 1.0)], "drums": 0.5,
               "bass": [0, 1, 2, 3, 32, 33], "chords": [0, 1, 2, 3, 16, 61, 27], "lead": [0, 1, 2, 3, 65, 56, 22]},
    "five_four": {"metres": [((5, 4), 1.0)], "drums": 0.7,
                  "bass": [32, 33, 34, 0, 35], "chords": [0, 4, 5, 11, 24, 16, 48, 88],
                  "lead": [65, 66, 73, 56, 11, 40, 80, 71]},
    "six_four": {"metres": [((6, 4), 1.0)], "drums": 0.5,
                 "bass": [32, 33, 0, 43, 58, 34], "chords": [0, 48, 49, 4, 21, 24, 46, 19, 88],
                 "lead": [73, 40, 71, 65, 68, 56, 0, 11, 60]},
}


def _styled_tempo(style: str, metre: tuple[int, int], rng: np.random.Generator) -> tuple[float, float]:
    """(quarter-note bpm, swing) of a styled piece. Tempi are the usual ones of each style at the notated beat."""
    u = rng.random()
    num, den = metre
    if style == "march":
        beat = rng.uniform(100, 135) if metre != (6, 8) else rng.uniform(95, 130)
        swing = 0.0
    elif style == "waltz":
        beat = rng.uniform(84, 120) if u < 0.35 else rng.uniform(120, 200)
        swing = 0.0
    elif style == "ragtime":
        beat = rng.uniform(70, 112) if metre == (2, 4) else rng.uniform(100, 175)
        swing = float(rng.uniform(0.04, 0.1)) if rng.random() < 0.15 else 0.0
    elif style == "swing":
        beat = rng.uniform(90, 120) if u < 0.3 else rng.uniform(120, 170) if u < 0.7 else rng.uniform(170, 230)
        swing = 1.0 / 6.0 if rng.random() < 0.6 else float(rng.uniform(0.08, 0.15))
        if beat > 190:
            swing = float(rng.uniform(0.04, 0.1))
    elif style == "blues":
        beat = rng.uniform(70, 130) if metre == (4, 4) else rng.uniform(48, 80)
        swing = 1.0 / 6.0 if metre == (4, 4) else 0.0
    elif style == "boogie":
        beat = rng.uniform(110, 190)
        swing = 1.0 / 6.0 if u < 0.5 else float(rng.uniform(0.06, 0.12)) if u < 0.7 else 0.0
    elif style == "five_four":
        beat = rng.uniform(110, 190)
        swing = 1.0 / 6.0 if rng.random() < 0.4 else 0.0
    else:  # six_four: the notated beat is the dotted half (pretty_midi's compound rule)
        beat = rng.uniform(100, 200) / 3.0
        swing = float(rng.uniform(0.08, 1.0 / 6.0)) if rng.random() < 0.25 else 0.0
    compound = num % 3 == 0 and (den == 8 or num > 3)
    q_per_beat = 3 * 4.0 / den if compound else 4.0 / den
    return float(beat * q_per_beat), swing


@dataclass(frozen=True)
class _Section:
    """One section of a styled piece: bars [start, start + n), key (pitch class), chords per bar, drums on."""

    start: int
    n: int
    key: int
    minor: bool
    chords: tuple
    drums: bool
    cells: tuple          # the section's melody rhythm cells (see _melody_cells)


def _melody_cells(style: str, q_bar: float, compound: bool, rng: np.random.Generator) -> list[list[tuple]]:
    """Two one-bar melody rhythm cells [(quarter position, quarter length), ...] in the style's idiom."""
    def fill(units: list[float]) -> list[tuple]:
        out, pos, j = [], 0.0, 0
        while pos < q_bar - 1e-9:                      # the cell's rhythm repeats until the bar is full
            u = units[j % len(units)]
            out.append((pos, min(u, q_bar - pos)))
            pos += u
            j += 1
        return out

    cells = []
    for _ in range(2):
        r = rng.random()
        if style == "march" and not compound:
            pool = [[0.75, 0.25, 0.5, 0.5], [1.0, 0.5, 0.5], [0.5, 0.5, 0.75, 0.25], [0.25, 0.25, 0.5, 1.0],
                    [1.5, 0.5], [0.5, 0.5, 0.5, 0.5]]
        elif compound:                                  # 6/8, 12/8, 6/4: long-short in thirds of a beat
            e = 0.5 if q_bar in (3.0, 6.0) and style != "six_four" else 1.0
            pool = [[2 * e, e], [e, e, e], [3 * e], [1.5 * e, 0.5 * e, e], [2 * e, e, 2 * e, e], [e, 2 * e]]
        elif style == "waltz":
            pool = [[2.0, 1.0], [3.0], [1.0, 1.0, 1.0], [1.5, 0.5, 1.0], [0.5, 0.5, 1.0, 1.0], [2.0, 0.5, 0.5]]
        elif style == "ragtime":
            k = 1.0 if q_bar == 2 else 2.0             # 2/4 in sixteenths, 4/4 in eighths
            pool = [[0.25 * k, 0.5 * k, 0.25 * k, 0.5 * k, 0.5 * k], [0.5 * k, 0.25 * k, 0.5 * k, 0.25 * k, 0.5 * k],
                    [0.25 * k] * 4 + [0.5 * k, 0.5 * k], [0.75 * k, 0.75 * k, 0.5 * k], [0.25 * k, 0.5 * k, 1.25 * k]]
        elif style in ("swing", "blues", "boogie"):
            pool = [[0.5] * 8, [1.0, 0.5, 0.5, 0.5, 1.5], [2 / 3] * 3 + [1.0, 1.0], [0.5, 1.0, 0.5, 2.0],
                    [1.5, 0.5, 0.5, 1.5], [1 / 3] * 3 + [0.5] * 6, [3.5, 0.5]]
        else:
            pool = [[1.0, 0.5, 0.5, 1.0, 1.0, 1.0], [1.5, 0.5, 1.0, 2.0], [0.5] * 6 + [2.0], [2.0, 1.0, 2.0],
                    [1.0] * 6, [0.5, 0.5, 1.0, 0.5, 0.5, 1.0, 1.0]]
        units = list(pool[int(r * len(pool)) % len(pool)])
        # Swing/ragtime/march melodies anticipate: sometimes the bar starts with a rest (a push into the beat).
        if style in ("swing", "ragtime", "blues") and rng.random() < 0.3:
            units = [0.5 if style != "ragtime" else units[0]] + units
            cells.append([(p, d) for p, d in fill(units)][1:])
        else:
            cells.append(fill(units))
    return cells


def _plan_sections(style: str, rng: np.random.Generator, n_bars: int, key: int, minor: bool,
                   q_bar: float, compound: bool, drums_p: float) -> list[_Section]:
    """Form: sections of 8/16 bars (12-bar choruses in blues and boogie, AABA in swing), modulating trios."""
    out = []
    bar = 0
    k = key
    sec_i = 0
    swing_a = None
    while bar < n_bars:
        if style in ("blues", "boogie"):
            n = 12
            chords = _BLUES_QUICK if rng.random() < 0.3 else _BLUES
        elif style == "swing":
            n = 8
            if sec_i % 4 == 2:
                chords = _SWING_BRIDGE
            else:
                if swing_a is None:
                    swing_a = _PHRASES_MAJOR[int(rng.integers(len(_PHRASES_MAJOR)))] + [_ii, _V7, _I, _I]
                chords = swing_a
        else:
            n = int(rng.choice([8, 8, 16]))
            pool = _PHRASES_MINOR if minor else _PHRASES_MAJOR
            chords = []
            for _ in range(n // 4):
                chords += pool[int(rng.integers(len(pool)))]
            chords[-1] = (0, _MINOR if minor else _MAJOR)           # sections end on the tonic
            chords[-2] = _V7
        drums = bool(rng.random() < 0.85) if drums_p >= 0.5 else bool(rng.random() < 0.7)
        out.append(_Section(start=bar, n=n, key=k % 12, minor=minor, chords=tuple(chords), drums=drums,
                            cells=tuple(tuple(c) for c in _melody_cells(style, q_bar, compound, rng))))
        bar += n
        sec_i += 1
        if style in ("march", "ragtime") and sec_i == 2 and rng.random() < 0.6:
            k += 5                                                   # trio / C strain in the subdominant
        elif style not in ("blues", "boogie", "swing") and rng.random() < 0.15:
            k += int(rng.choice([2, 7, -3]))
    return out


def _chord_pitches(key: int, chord: tuple, base: int) -> list[int]:
    root, q = chord
    return [base + ((key + root + iv) % 12) for iv in q]


def compose_styled(seed: int, *, duration_s: float = 60.0, style: str | None = None):
    """Compose a piece in one of STYLES. Returns ``(pretty_midi.PrettyMIDI, SongSpec)``; deterministic in ``seed``.

    Each style has its idiomatic accompaniment (march: oom-pah bass and off-beat
    chords with snare rolls into phrase ends, 2/4, 6/8 or 4/4; waltz: oom-pah-pah
    3/4, sometimes an early second beat and rubato; ragtime: stride left hand with
    a syncopated right hand, 2/4 or 4/4; swing: walking bass, ride "ding ding-a ding"
    and hi-hat on 2 and 4, comping, swung or triplet eighths; blues: 12-bar shuffle,
    4/4 or slow 12/8; boogie: boogie-woogie eighth-note left hand, 12-bar; 5/4 and 6/4
    vamps with 3+2 / 3+3 or 2+2+2 groupings), a form of sections (phrases of 4 bars
    on functional harmony, 12-bar choruses, AABA), melodies built from two rhythm
    cells per section whose contour repeats, an optional pickup (anacrusis) and intro
    vamp, tempo steps between sections (some after a ritardando), drumless pieces
    (bass and chords carry the beat) and, in about half the pieces, an ending inside
    the window: a ritardando over the last two bars and a held final chord. The
    beats are the tempo map's (pretty_midi's notated beat: 6/8 and 12/8 on the dotted
    quarter, 6/4 on the dotted half); ``spec.end_s`` is the final chord's time.
    """
    import pretty_midi

    rng = np.random.default_rng(seed)
    style = str(rng.choice(STYLES)) if style is None else style
    if style not in STYLES:
        raise ValueError(f"unknown style {style!r}; expected one of {', '.join(STYLES)}")
    tab = _STYLE_TABLE[style]
    metres, w = zip(*tab["metres"])
    num, den = metres[int(rng.choice(len(metres), p=np.asarray(w) / sum(w)))]
    quarter_bpm, swing = _styled_tempo(style, (num, den), rng)
    compound = num % 3 == 0 and (den == 8 or num > 3)
    q_bar = num * 4.0 / den
    bar_s = q_bar * 60.0 / quarter_bpm
    bars_fit = duration_s / bar_s
    ends_inside = rng.random() < 0.5 and bars_fit >= 10
    if ends_inside:
        n_bars = max(8, int(bars_fit * rng.uniform(0.6, 0.9)))
    else:
        n_bars = int(np.ceil(bars_fit * 1.3)) + 4
    key = int(rng.integers(0, 12))
    minor = bool(rng.random() < (0.35 if style in ("waltz", "five_four", "six_four", "march") else 0.1))
    sections = _plan_sections(style, rng, n_bars, key, minor, q_bar, compound, tab["drums"])
    drums_on = bool(rng.random() < tab["drums"])
    compound_beat_q = 3 * 4.0 / den if compound else 4.0 / den
    pickup_q = 0.0
    if rng.random() < 0.4:
        pickup_q = float(rng.choice([compound_beat_q, compound_beat_q / 2] if q_bar < 3 * compound_beat_q
                                    else [compound_beat_q, 2 * compound_beat_q, compound_beat_q / 2]))
    # Bar 0 holds the pickup (anacrusis), if any; the piece proper starts at bar ``first``.
    first = 1 if pickup_q > 0 else 0
    # Tempo steps between sections, some after a ritardando; the final ritardando.
    changes: list[tuple[int, float]] = []
    rits: list[tuple[int, int, float, bool]] = []
    cur = quarter_bpm
    for sec in sections[1:]:
        if sec.start >= n_bars - 2:
            break
        if rng.random() < 0.15:
            cur = cur * float(rng.choice([rng.uniform(0.8, 0.93), rng.uniform(1.07, 1.2)]))
            changes.append((first + sec.start, cur))
            if rng.random() < 0.5:
                rits.append((first + sec.start - 1, first + sec.start, float(rng.uniform(0.75, 0.9)), False))
    if ends_inside:
        rits.append((first + max(0, n_bars - 2), first + n_bars, float(rng.uniform(0.6, 0.85)), True))
    rubato = float(rng.uniform(0.02, 0.07)) if (style == "waltz" and rng.random() < 0.4) or rng.random() < 0.1 else 0.0
    programs = {role: int(rng.choice(tab[role])) for role in ("bass", "chords", "lead")}
    if style in ("ragtime", "boogie") and rng.random() < 0.7:
        programs["bass"] = programs["chords"] = programs["lead"] = int(rng.choice([0, 1, 2, 3]))  # solo piano
    spec = SongSpec(seed=seed, tempo_bpm=quarter_bpm, numerator=num, denominator=den, swing=swing, drums=drums_on,
                    tempo_changes=tuple(changes), ramp=False, style=style, programs=programs, rubato=rubato,
                    jitter_s=float(rng.uniform(0.003, 0.012)), ritardandi=tuple(rits))
    c = _Composer(spec, rng, n_bars + 4)
    q_beat = c.q_per_beat
    pm = c.pm

    def inst(program: int, is_drum: bool = False):
        i = pretty_midi.Instrument(program=program, is_drum=is_drum)
        pm.instruments.append(i)
        return i

    drums = inst(0, True) if drums_on else None
    bass = inst(programs["bass"])
    chords_i = inst(programs["chords"]) if rng.random() < 0.92 else None
    lead = inst(programs["lead"]) if rng.random() < 0.9 else None

    def put(ins, pitch: int, bar: int, q: float, q_len: float, vel: int, *, swing_it: bool = True) -> None:
        """A note at quarter position ``q`` of ``bar`` (swing delays the off-beat eighth of each quarter)."""
        if swing_it and swing > 0 and not compound:
            fq = q - np.floor(q)
            if abs(fq - 0.5) < 1e-6:
                q = q + swing
                q_len = max(0.1, q_len - swing)
        beat = q / q_beat
        start = c.time_of(bar, beat) + float(rng.normal(0.0, spec.jitter_s))
        end = c.time_of(bar, beat + q_len / q_beat)
        start = max(0.0, start)
        v = int(np.clip(vel + rng.normal(0, 5), 20, 127))
        ins.notes.append(pretty_midi.Note(velocity=v, pitch=int(np.clip(pitch, 21, 108)), start=start,
                                          end=max(end, start + 0.04)))

    intro = int(rng.choice([0, 0, 1, 2])) if pickup_q == 0 else 0
    end_bar = first + n_bars                                       # the final chord's bar (if ending inside)
    grouping = {5: [3, 2] if rng.random() < 0.6 else [2, 3],
                6: [3, 3] if rng.random() < 0.75 else [2, 2, 2]}.get(num if den == 4 else 0)
    bass_pattern = int(rng.integers(0, 3))
    comp_pattern = int(rng.integers(0, 4))
    early_two = style == "waltz" and rng.random() < 0.3
    lead_base = int(rng.choice([60, 67, 72]))
    melody_pitch = lead_base + key
    hat = int(rng.choice([HAT_CLOSED, HAT_PEDAL, RIDE])) if style != "swing" else RIDE

    def sec_of(bar_i: int) -> _Section:
        for s_ in sections[::-1]:
            if bar_i >= s_.start:
                return s_
        return sections[0]

    # Pickup: the melody walks up to the tonic of bar 1.
    if pickup_q > 0 and lead is not None:
        n_p = max(1, round(pickup_q / (q_beat / 2 if pickup_q >= q_beat else pickup_q)))
        d = pickup_q / n_p
        scale = [0, 2, 4, 5, 7, 9, 11]
        for j in range(n_p):                      # scale degrees just below the tonic, rising to it
            put(lead, melody_pitch - 12 + scale[(7 - n_p + j) % 7], 0, q_bar - pickup_q + j * d, d * 0.9, 80)
    contour_memory: dict[int, list[int]] = {}
    for bi in range(n_bars):
        bar = first + bi
        sec = sec_of(bi)
        chord = sec.chords[(bi - sec.start) % len(sec.chords)]
        nxt = sec_of(bi + 1)
        next_chord = nxt.chords[(bi + 1 - nxt.start) % len(nxt.chords)]
        root_pc = (sec.key + chord[0]) % 12
        b_root = 28 + root_pc if root_pc >= 4 else 40 + root_pc               # E1..D#2 (28..39)... C2..D#2
        if b_root > 40:
            b_root -= 12
        tones = _chord_pitches(sec.key, chord, 60)
        tones = sorted(p if p < 67 else p - 12 for p in tones)
        third_iv = chord[1][1]
        dyn = 0 if (bi // 4) % 2 == 0 else -8
        phrase_end = (bi - sec.start) % 4 == 3
        # ---- bass / left hand
        if style == "march":
            beats_q = [q * q_beat for q in range(c.beats_per_bar)]
            for j, q in enumerate(beats_q):
                put(bass, b_root + (0 if j % 2 == 0 else 7 - 12 * (b_root + 7 > 47)), bar, q, 0.45 * q_beat, 100 + dyn)
        elif style == "waltz":
            put(bass, b_root + (7 if (bi % 2 == 1 and bass_pattern == 1) else 0), bar, 0.0, 0.9, 98 + dyn)
        elif style == "ragtime":
            step = 1.0 if q_bar == 2 else 2.0
            unit = 0.5 if q_bar == 2 else 1.0
            for j in range(int(q_bar / step)):
                low = b_root if j % 2 == 0 else b_root + (7 if bass_pattern else third_iv) - (12 if bass_pattern == 2 else 0)
                put(bass, low, bar, j * step, unit * 0.8, 100 + dyn, swing_it=False)
                put(bass, low + 12, bar, j * step, unit * 0.8, 80 + dyn, swing_it=False)
                for p in tones:
                    put(bass, p - 12 if p > 60 else p, bar, j * step + unit, unit * 0.7, 72 + dyn, swing_it=False)
        elif style == "swing" or (style == "blues" and bass_pattern == 2 and not compound):
            # Walking bass: root, chord tones, a chromatic approach to the next root.
            nr = (nxt.key + next_chord[0]) % 12
            n_root = 28 + nr if nr >= 4 else 40 + nr
            if n_root > 40:
                n_root -= 12
            line = [b_root, b_root + int(rng.choice([third_iv, 7, 2])), b_root + int(rng.choice([7, 9, 12, 5])),
                    n_root + int(rng.choice([-1, 1]))]
            for j in range(4):
                put(bass, line[j], bar, float(j), 0.9, 95 + dyn - (8 if j % 2 else 0))
        elif style in ("blues", "boogie"):
            if compound:                     # slow 12/8: root on each beat with a triplet pickup
                for j in range(4):
                    put(bass, b_root + (0 if j % 2 == 0 else 7), bar, j * 1.5, 1.0, 95 + dyn)
                    put(bass, b_root + (7 if j % 2 == 0 else 9), bar, j * 1.5 + 1.0, 0.45, 80 + dyn)
            else:
                line = ([0, 4, 7, 9, 10, 9, 7, 4] if bass_pattern == 0 or style == "blues" and bass_pattern == 1
                        else [0, 12, 4, 16, 7, 19, 9, 21] if bass_pattern == 1 else [0, 0, 7, 7, 9, 9, 7, 7])
                if style == "blues" and bass_pattern == 0:
                    line = [0, 0, 7, 7, 9, 9, 7, 7]
                for j in range(8):
                    put(bass, b_root + line[j], bar, j * 0.5, 0.45, (96 if j % 2 == 0 else 84) + dyn)
        elif style == "five_four":
            pos = 0
            for g in grouping:
                put(bass, b_root + (0 if pos == 0 else 7), bar, float(pos), 0.9, 98 + dyn)
                if bass_pattern == 1 and g == 3:
                    put(bass, b_root + 12, bar, pos + 2.0, 0.9, 82 + dyn)
                pos += g
        else:  # six_four
            pos = 0
            for j, g in enumerate(grouping):
                put(bass, b_root + (0 if j % 2 == 0 else 7), bar, float(pos), 0.9 * g, 98 + dyn)
                pos += g
        # ---- chords
        if chords_i is not None and style != "ragtime":
            cv = 68 + dyn
            if style == "march":
                if compound:
                    offs = [1.0, 2.5] if comp_pattern % 2 == 0 else [0.5, 1.0, 2.0, 2.5]
                else:
                    offs = [q + 0.5 for q in range(int(q_bar))]
                for q in offs:
                    for p in tones:
                        put(chords_i, p, bar, q, 0.4, cv, swing_it=False)
            elif style == "waltz":
                for q in ((1.0, 2.0) if comp_pattern != 3 else (1.0,)):
                    qq = q - (0.08 if (early_two and q == 1.0) else 0.0)
                    for p in tones:
                        put(chords_i, p, bar, qq, 0.7 if comp_pattern != 3 else 1.8, cv)
            elif style == "swing":
                if comp_pattern == 0:          # Charleston
                    hits = [(0.0, 0.4), (1.5, 0.4)]
                elif comp_pattern == 1:        # four to the bar (rhythm guitar)
                    hits = [(float(j), 0.35) for j in range(4)]
                elif comp_pattern == 2:        # horn stabs on the off-beats of 2 and 4
                    hits = [(1.5, 0.3), (3.5, 0.3)]
                else:                          # sparse random comping on off-beats
                    hits = [(j + 0.5, 0.3) for j in range(4) if rng.random() < 0.4]
                for q, ln in hits:
                    for p in tones:
                        put(chords_i, p, bar, q, ln, cv)
            elif style in ("blues", "boogie"):
                if compound:
                    for j in range(12):
                        if j % 3 != 0 or comp_pattern == 0:
                            for p in tones:
                                put(chords_i, p, bar, j * 0.5, 0.4, cv - (10 if j % 3 else 0))
                elif comp_pattern in (0, 1):   # shuffle "chunk" on every eighth or the off-beats
                    for j in range(8):
                        if comp_pattern == 0 or j % 2 == 1:
                            for p in tones:
                                put(chords_i, p, bar, j * 0.5, 0.35, cv - (6 if j % 2 else 0))
                elif comp_pattern == 2:
                    for p in tones:
                        put(chords_i, p, bar, 0.0, 3.9, cv - 10)
                else:
                    for q in (0.0, 1.5, 2.5):
                        for p in tones:
                            put(chords_i, p, bar, q, 0.4, cv)
            elif style == "five_four":
                hits = ([0.0, 1.5, 2.0, 3.5] if grouping[0] == 3 else [0.0, 1.0, 2.5, 4.0]) if comp_pattern < 2 else \
                    [float(j) for j in range(5) if j not in (0, grouping[0])]
                for q in hits:
                    for p in tones:
                        put(chords_i, p, bar, q, 0.5, cv)
            else:  # six_four
                pos = 0
                for g in grouping:
                    for j in range(1, g):
                        for p in tones:
                            put(chords_i, p, bar, float(pos + j), 0.7, cv)
                    pos += g
        # ---- drums
        if drums is not None and sec.drums and bi >= intro:
            kv = 100 + dyn
            if style == "march":
                for j in range(c.beats_per_bar):
                    put(drums, KICK, bar, j * q_beat, 0.2, kv, swing_it=False)
                    if rng.random() < 0.3:
                        put(drums, CRASH, bar, j * q_beat, 0.2, 70, swing_it=False)
                if phrase_end:                   # a roll into the next phrase
                    n_roll = int(q_beat / 0.125)
                    for j in range(n_roll):
                        put(drums, SNARE, bar, q_bar - q_beat + j * 0.125, 0.1, 55 + int(45 * j / n_roll),
                            swing_it=False)
                else:
                    for j in range(int(q_bar / 0.5)):          # eighths, accented on the beats
                        q = j * 0.5
                        if rng.random() < 0.75:
                            put(drums, SNARE, bar, q, 0.1, 88 if abs(q / q_beat - round(q / q_beat)) < 1e-6 else 62,
                                swing_it=False)
                    if not compound and rng.random() < 0.4:
                        put(drums, SNARE, bar, q_bar - 0.25, 0.1, 60, swing_it=False)
            elif style == "waltz":
                put(drums, KICK, bar, 0.0, 0.2, kv - 10)
                for q in (1.0, 2.0):
                    put(drums, int(rng.choice([SNARE, HAT_CLOSED, RIM])), bar, q, 0.2, 55)
            elif style in ("swing", "five_four") or (style == "blues" and not compound and comp_pattern == 3):
                n_beats = int(q_bar)
                for j in range(n_beats):
                    put(drums, hat, bar, float(j), 0.2, 78 if j % 2 else 70)
                    if j % 2 == 1:
                        put(drums, hat, bar, j + 0.5, 0.2, 60)
                        put(drums, HAT_PEDAL, bar, float(j), 0.2, 70)
                    if style == "swing":
                        put(drums, KICK, bar, float(j), 0.2, 42)             # feathered bass drum
                    elif j in (0, grouping[0] if grouping else 2):
                        put(drums, KICK, bar, float(j), 0.2, kv)
                    if rng.random() < 0.2:
                        put(drums, SNARE, bar, j + 0.5, 0.2, int(rng.integers(50, 90)))
                if style == "five_four":
                    put(drums, SNARE, bar, float(grouping[0] - 1), 0.2, 90)
                    put(drums, SNARE, bar, 4.0, 0.2, 90)
                if phrase_end and rng.random() < 0.5:
                    for j in range(3):
                        put(drums, int(rng.choice([SNARE, TOM_HI, TOM_LO])), bar, q_bar - 1 + j / 3, 0.2, 85)
            elif style in ("blues", "boogie"):
                if compound:
                    for j in range(12):
                        put(drums, hat, bar, j * 0.5, 0.2, 70 if j % 3 == 0 else 55)
                    for j in range(4):
                        put(drums, KICK if j % 2 == 0 else SNARE, bar, j * 1.5, 0.2, kv)
                else:
                    for j in range(4):
                        put(drums, KICK if j % 2 == 0 else SNARE, bar, float(j), 0.2, kv)
                        put(drums, hat, bar, float(j), 0.2, 72)
                        put(drums, hat, bar, j + 0.5, 0.2, 60)
            elif style == "ragtime":
                for j in range(int(q_bar)):
                    put(drums, KICK if j % 2 == 0 else SNARE, bar, float(j), 0.2, 70)
            else:  # six_four
                pos = 0
                for g in grouping:
                    put(drums, KICK, bar, float(pos), 0.2, kv)
                    for j in range(1, g):
                        put(drums, hat if rng.random() < 0.7 else SNARE, bar, float(pos + j), 0.2, 60)
                    pos += g
            if (bi - sec.start) == 0 and rng.random() < 0.6:
                put(drums, CRASH, bar, 0.0, 1.0, 90, swing_it=False)
        # ---- melody: the section's two rhythm cells, phrase [a, a, b, cadence] or [a, b, a, cadence]
        if lead is not None and bi >= intro:
            pos_in = (bi - sec.start) % 4
            order = (0, 0, 1, 2) if (sec.start // 4) % 2 == 0 else (0, 1, 0, 2)
            which = order[pos_in]
            if which == 2:
                cell = [(0.0, min(q_bar, 2 * q_beat) * 0.95)]
            else:
                cell = list(sec.cells[which])
            scale = np.array([0, 2, 3, 5, 7, 8, 10] if sec.minor else [0, 2, 4, 5, 7, 9, 11])
            if style in ("blues", "boogie") and rng.random() < 0.5:
                scale = np.array([0, 3, 5, 6, 7, 10])
            pitches_ok = np.array([12 * (lead_base // 12) - 12 + o * 12 + (sec.key + sd) % 12 for o in range(4)
                                   for sd in scale])
            pitches_ok = np.sort(pitches_ok[(pitches_ok >= lead_base - 5) & (pitches_ok <= lead_base + 16)])
            chord_ok = pitches_ok[np.isin(pitches_ok % 12, [(sec.key + chord[0] + iv) % 12 for iv in chord[1]])]
            key_c = (which, len(cell))
            steps = contour_memory.get(key_c)
            if steps is None:
                steps = [int(rng.choice([-2, -1, -1, 0, 1, 1, 2, 3, -3])) for _ in cell]
                contour_memory[key_c] = steps
            if style in ("blues",) and pos_in in (2, 3) and rng.random() < 0.5:
                cell = []                                        # call and response: the answer is the band's
            for (q, ln), st in zip(cell, steps):
                idx = int(np.searchsorted(pitches_ok, melody_pitch))
                idx = int(np.clip(idx + st, 0, pitches_ok.size - 1))
                p = int(pitches_ok[idx])
                strong = abs(q / q_beat - round(q / q_beat)) < 1e-6
                if (strong or which == 2) and chord_ok.size:
                    p = int(chord_ok[np.argmin(np.abs(chord_ok - p))])
                melody_pitch = p
                put(lead, p, bar, q, ln * 0.92, (86 if strong else 76) + dyn)
    # ---- the ending: a held final chord on the downbeat after the last bar (if ending inside)
    end_s = 0.0
    if ends_inside:
        hold_q = float(rng.uniform(2.0, 4.0)) * quarter_bpm / 60.0
        sec = sections[-1]
        tones = _chord_pitches(sec.key, (0, _MINOR if sec.minor else _MAJOR), 60)
        root_pc = sec.key % 12
        b_root = 28 + root_pc if root_pc >= 4 else 40 + root_pc
        put(bass, b_root, end_bar, 0.0, hold_q, 105, swing_it=False)
        if chords_i is not None:
            for p in tones:
                put(chords_i, p, end_bar, 0.0, hold_q, 85, swing_it=False)
        if lead is not None:
            put(lead, lead_base + sec.key, end_bar, 0.0, hold_q, 90, swing_it=False)
        if drums is not None:
            put(drums, CRASH, end_bar, 0.0, 1.0, 110, swing_it=False)
            put(drums, KICK, end_bar, 0.0, 0.3, 110, swing_it=False)
        end_s = c.time_of(end_bar, 0.0)
    # Remove every note after the final chord's start (the last bar's notes stop there).
    ticks = pm.resolution
    pm._tick_scales = [(int(t), 60.0 / (float(b) * ticks)) for t, b in c._midi_tempi]
    pm._update_tick_to_time(int(np.ceil((duration_s + 30) * 4 * max(b for _, b in c._midi_tempi) / 60 * ticks)))
    for i in pm.instruments:
        i.notes = [n for n in i.notes if n.start < duration_s and (end_s == 0 or n.start <= end_s + 0.05)]
        for n in i.notes:
            n.end = min(n.end, duration_s + 2.0)
    spec = replace(spec, end_s=float(end_s) if end_s < duration_s else 0.0)
    return pm, spec


@dataclass(frozen=True)
class RenderedSong:
    """A rendered song. samples: (N,) float32 mono at sample_rate_hz; beats_s, downbeats_s: (B,), (D,) float64."""

    samples: np.ndarray
    sample_rate_hz: int
    beats_s: np.ndarray
    downbeats_s: np.ndarray
    spec: SongSpec


#: The name that stands for the built-in sound-chip renderer (:mod:`robodance.audio.chip_synth`) where a
#: font path is asked for (``use_soundfont(CHIP)``, ``train_beatnet --extra-soundfont chip``); a font file
#: called "chip" in the working directory is reached by its absolute path instead.
CHIP = "chip"
#: CHIP's part of a cache key: it changes whenever the renderer's sound does.
CHIP_KEY = f"{CHIP}-v{CHIP_VERSION}"


def soundfont_available(path: str | os.PathLike) -> bool:
    """Whether ``path`` can be rendered through: CHIP or an existing font file."""
    return os.fspath(path) == CHIP or os.path.isfile(path)

#: The soundfont :func:`render` uses when not TimGM6mb (set with :func:`use_soundfont`).
_SOUNDFONT: contextvars.ContextVar[str | None] = contextvars.ContextVar("soundfont", default=None)


def soundfont_path() -> str:
    """Path of the font :func:`render` uses: TimGM6mb.sf2 inside the pretty_midi package, unless
    :func:`use_soundfont` chose another (or ``CHIP``, the sound-chip renderer)."""
    chosen = _SOUNDFONT.get()
    if chosen is not None:
        return chosen
    import pretty_midi

    return os.path.join(os.path.dirname(pretty_midi.__file__), "TimGM6mb.sf2")


@contextlib.contextmanager
def use_soundfont(path: str | os.PathLike | None):
    """Within the block every :func:`render` (so every song, beatless sound and MIDI window) goes
    through the General MIDI font ``path`` (an .sf2 file; None: TimGM6mb). The timbre is a property
    of the font, not of the music: training on more than one font keeps the beat network from
    tying beats to one set of samples. ``CHIP`` instead of a path: the sound-chip renderer."""
    if path is not None and not soundfont_available(path):
        raise FileNotFoundError(f"soundfont {path} not found")
    token = _SOUNDFONT.set(None if path is None else os.fspath(path))
    try:
        yield
    finally:
        _SOUNDFONT.reset(token)


def render(pm, *, sample_rate_hz: int, duration_s: float) -> np.ndarray:
    """Render a PrettyMIDI to (N,) float32 mono with tinysoundfont (chunked; a huge generate() crashes),
    or with the sound-chip renderer inside ``use_soundfont(CHIP)``."""
    if soundfont_path() == CHIP:
        from robodance.audio.chip_synth import render_chip

        return render_chip(pm, sample_rate_hz=sample_rate_hz, duration_s=duration_s)
    import tinysoundfont

    with tempfile.TemporaryDirectory() as d:
        mid = os.path.join(d, "song.mid")
        pm.write(mid)
        synth = tinysoundfont.Synth(samplerate=int(sample_rate_hz))
        synth.sfload(soundfont_path())
        seq = tinysoundfont.Sequencer(synth)
        seq.midi_load(mid)
        n = int(duration_s * sample_rate_hz)
        chunk = 5 * int(sample_rate_hz)
        parts = [np.frombuffer(synth.generate(min(chunk, n - i)), dtype=np.float32).reshape(-1, 2)
                 for i in range(0, n, chunk)]
    y = np.concatenate(parts).mean(axis=1)
    peak = float(np.max(np.abs(y))) if y.size else 0.0
    return (0.9 * y / peak).astype(np.float32) if peak > 0 else y.astype(np.float32)


def render_synth_drums(notes, *, sample_rate_hz: int, n_samples: int, rng: np.random.Generator) -> np.ndarray:
    """Render drum notes with synthetic sounds instead of the soundfont kit ((N,) float64).

    One random kit per call: kick = decaying sine (45-130 Hz) with a pitch drop,
    snare/clap = band-limited noise burst with a tone, hats/ride/shaker = short
    high-passed noise or a high sine click, other keys = mid sine bursts. Click
    tracks and electronic music sound like this rather than like General MIDI.
    """
    sr = int(sample_rate_hz)
    y = np.zeros(n_samples)
    kick_f = rng.uniform(45, 130)
    kick_dec = rng.uniform(0.03, 0.25)
    snare_dec = rng.uniform(0.04, 0.2)
    hat_dec = rng.uniform(0.01, 0.06)
    hat_sine = rng.random() < 0.4
    hat_f = rng.uniform(2500, 9000)
    click_f = rng.uniform(300, 3000)
    cache: dict[int, np.ndarray] = {}

    def sound(key: int) -> np.ndarray:
        if key in cache:
            return cache[key]
        if key in (KICK, 35):
            n = int(4 * kick_dec * sr)
            t = np.arange(n) / sr
            f = kick_f * (1 + 1.5 * np.exp(-t / 0.01))
            x = np.sin(2 * np.pi * np.cumsum(f) / sr) * np.exp(-t / kick_dec)
        elif key in (SNARE, CLAP, 40, RIM):
            n = int(4 * snare_dec * sr)
            t = np.arange(n) / sr
            x = (rng.standard_normal(n) * 0.8 + np.sin(2 * np.pi * 190 * t)) * np.exp(-t / snare_dec)
        elif key in (HAT_CLOSED, HAT_PEDAL, HAT_OPEN, RIDE, SHAKER, CRASH):
            dec = hat_dec * (4 if key in (HAT_OPEN, CRASH, RIDE) else 1)
            n = int(4 * dec * sr)
            t = np.arange(n) / sr
            x = (np.sin(2 * np.pi * hat_f * t) if hat_sine else np.diff(rng.standard_normal(n + 1))) * np.exp(-t / dec)
        else:
            n = int(0.12 * sr)
            t = np.arange(n) / sr
            x = np.sin(2 * np.pi * click_f * (1 + (key % 7) / 7) * t) * np.exp(-t / 0.02)
        cache[key] = x
        return x

    for note in notes:
        x = sound(int(note.pitch)) * (note.velocity / 127.0)
        k = round(note.start * sr)
        m = min(x.size, n_samples - k)
        if m > 0:
            y[k:k + m] += x[:m]
    return y


def make_song(seed: int, *, duration_s: float, sample_rate_hz: int, spec: SongSpec | None = None,
              synth_drums: bool = False, extras: bool = False, styled: bool = False,
              style: str | None = None) -> RenderedSong:
    """Compose and render one song; ground truth restricted to where music plays.

    Beats before the first note (minus half a beat) are dropped, so a silent
    lead-in is not annotated; so are beats after a styled piece's final chord.
    ``styled`` (or a ``style`` from STYLES): :func:`compose_styled` instead of the
    random generator (``spec`` and ``extras`` then do not apply).
    """
    if styled or style is not None:
        pm, spec = compose_styled(seed, duration_s=duration_s, style=style)
    else:
        pm, spec = compose(seed, duration_s=duration_s, spec=spec, extras=extras)
    if synth_drums and any(i.is_drum for i in pm.instruments):
        # Drums synthesised here (louder or softer than the rest), other parts through the soundfont.
        rng = np.random.default_rng(seed + 31337)
        drum_notes = [n for i in pm.instruments if i.is_drum for n in i.notes]
        pm.instruments = [i for i in pm.instruments if not i.is_drum]
        n = int(duration_s * sample_rate_hz)
        d = render_synth_drums(drum_notes, sample_rate_hz=sample_rate_hz, n_samples=n, rng=rng)
        if pm.instruments and rng.random() < 0.8:
            rest = render(pm, sample_rate_hz=sample_rate_hz, duration_s=duration_s).astype(np.float64)
            d = d / max(np.std(d), 1e-9) * np.std(rest) * rng.uniform(0.3, 2.0) + rest
        peak = float(np.max(np.abs(d))) or 1.0
        y = (0.9 * d / peak).astype(np.float32)
    else:
        y = render(pm, sample_rate_hz=sample_rate_hz, duration_s=duration_s)
    beats = np.asarray(pm.get_beats(), dtype=np.float64)
    downs = np.asarray(pm.get_downbeats(), dtype=np.float64)
    starts = [n.start for i in pm.instruments for n in i.notes]
    first = min(starts) if starts else 0.0
    period = float(np.median(np.diff(beats))) if beats.size > 1 else 0.5
    lo, hi = first - 0.5 * period, (min(duration_s, spec.end_s + 0.05) if spec.end_s > 0 else duration_s)
    return RenderedSong(samples=y, sample_rate_hz=int(sample_rate_hz),
                        beats_s=beats[(beats >= lo) & (beats < hi)], downbeats_s=downs[(downs >= lo) & (downs < hi)],
                        spec=spec)


def make_beatless(seed: int, *, duration_s: float, sample_rate_hz: int) -> RenderedSong:
    """A sound without a beat (empty ground truth): negatives for the learned tracker.

    Drawn from the seed, one of: "free" (notes of a few GM instruments at Poisson
    times with random lengths: free-time music without a pulse), "glide" (a
    whale-song-like harmonic tone whose pitch and loudness wander slowly, over
    coloured noise) or "noise" (coloured noise with a slow random envelope and
    sparse irregular knocks).
    """
    import pretty_midi

    rng = np.random.default_rng(seed)
    kind = str(rng.choice(["free", "glide", "noise"], p=[0.5, 0.3, 0.2]))
    sr = int(sample_rate_hz)
    n = int(duration_s * sr)
    t = np.arange(n) / sr

    def coloured_noise(alpha: float) -> np.ndarray:
        spec = np.fft.rfft(rng.standard_normal(n))
        f = np.fft.rfftfreq(n, 1 / sr)
        spec /= np.maximum(f, 20.0) ** (alpha / 2)
        x = np.fft.irfft(spec, n)
        return x / max(np.std(x), 1e-12)

    def slow_walk(n_points: int, scale: float) -> np.ndarray:
        pts = np.cumsum(rng.normal(0, scale, n_points))
        return np.interp(t, np.linspace(0, duration_s, n_points), pts)

    if kind == "free":
        pm = pretty_midi.PrettyMIDI(initial_tempo=120.0)
        for _ in range(int(rng.integers(1, 4))):
            inst = pretty_midi.Instrument(program=int(rng.choice(CHORD_PROGRAMS + LEAD_PROGRAMS)))
            rate = rng.uniform(0.3, 3.0)
            tt = float(rng.exponential(1 / rate))
            centre = int(rng.integers(45, 80))
            while tt < duration_s:
                dur = float(rng.uniform(0.2, 3.0))
                inst.notes.append(pretty_midi.Note(velocity=int(rng.integers(40, 110)),
                                                   pitch=int(np.clip(centre + rng.integers(-12, 13), 21, 108)),
                                                   start=tt, end=tt + dur))
                tt += float(rng.exponential(1 / rate))
            pm.instruments.append(inst)
        y = render(pm, sample_rate_hz=sr, duration_s=duration_s).astype(np.float64)
    elif kind == "glide":
        f0 = 150.0 * np.exp(slow_walk(12, 0.35)) * rng.uniform(0.7, 2.5)
        phase = 2 * np.pi * np.cumsum(f0) / sr
        tone = sum((0.6 ** h) * np.sin((h + 1) * phase) for h in range(5))
        env = np.clip(0.5 + slow_walk(20, 0.4), 0, None)
        y = tone * env + rng.uniform(0.05, 0.6) * coloured_noise(rng.uniform(0.5, 2.0)) * np.std(tone * env)
    else:
        y = coloured_noise(rng.uniform(0.0, 2.0)) * np.exp(slow_walk(16, 0.5))
        for tk in np.cumsum(rng.exponential(rng.uniform(0.5, 4.0), 200)):
            k = int(tk * sr)
            if k >= n:
                break
            m = min(n - k, int(0.05 * sr))
            y[k:k + m] += rng.uniform(1, 6) * np.exp(-np.arange(m) / (0.005 * sr)) * rng.standard_normal(m)
    peak = float(np.max(np.abs(y))) or 1.0
    spec = SongSpec(seed=seed, tempo_bpm=0.0, numerator=4, denominator=4, swing=0.0, drums=False,
                    tempo_changes=(), ramp=False, style=f"beatless_{kind}")
    return RenderedSong(samples=(0.9 * y / peak).astype(np.float32), sample_rate_hz=sr, beats_s=np.zeros(0),
                        downbeats_s=np.zeros(0), spec=spec)


def main(argv: list[str] | None = None) -> int:
    import soundfile as sf

    ap = argparse.ArgumentParser(description="Render random composed MIDI songs with exact beats.")
    ap.add_argument("out", type=Path)
    ap.add_argument("--n", type=int, default=40)
    ap.add_argument("--seed", type=int, default=1000, help="first seed (songs use seed, seed+1, ...)")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=int, default=22050)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for k in range(args.n):
        s = args.seed + k
        song = make_song(s, duration_s=args.seconds, sample_rate_hz=args.rate)
        name = f"synth_{s:05d}"
        sf.write(str(args.out / f"{name}.wav"), song.samples, args.rate, subtype="PCM_16")
        np.savetxt(args.out / f"{name}.beats.txt", song.beats_s, fmt="%.6f")
        np.savetxt(args.out / f"{name}.downbeats.txt", song.downbeats_s, fmt="%.6f")
        sp = song.spec
        (args.out / f"{name}.json").write_text(json.dumps({
            "seed": s, "quarter_bpm": sp.tempo_bpm, "metre": f"{sp.numerator}/{sp.denominator}",
            "swing": sp.swing, "drums": sp.drums, "tempo_changes": sp.tempo_changes, "ramp": sp.ramp,
            "style": sp.style, "drift": sp.drift, "programs": sp.programs}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
