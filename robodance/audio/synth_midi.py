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
import json
import logging
import os
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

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
        compound = spec.denominator == 8 and spec.numerator % 3 == 0
        #: quarter notes per beat, beats per bar, subdivisions per beat.
        self.q_per_beat = 1.5 if compound else 4.0 / spec.denominator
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


@dataclass(frozen=True)
class RenderedSong:
    """A rendered song. samples: (N,) float32 mono at sample_rate_hz; beats_s, downbeats_s: (B,), (D,) float64."""

    samples: np.ndarray
    sample_rate_hz: int
    beats_s: np.ndarray
    downbeats_s: np.ndarray
    spec: SongSpec


def soundfont_path() -> str:
    """Path of the TimGM6mb.sf2 General MIDI font inside the pretty_midi package."""
    import pretty_midi

    return os.path.join(os.path.dirname(pretty_midi.__file__), "TimGM6mb.sf2")


def render(pm, *, sample_rate_hz: int, duration_s: float) -> np.ndarray:
    """Render a PrettyMIDI to (N,) float32 mono with tinysoundfont (chunked; a huge generate() crashes)."""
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
        k = int(round(note.start * sr))
        m = min(x.size, n_samples - k)
        if m > 0:
            y[k:k + m] += x[:m]
    return y


def make_song(seed: int, *, duration_s: float, sample_rate_hz: int, spec: SongSpec | None = None,
              synth_drums: bool = False, extras: bool = False) -> RenderedSong:
    """Compose and render one song; ground truth restricted to where music plays.

    Beats before the first note (minus half a beat) and after the last note end
    are dropped, so a silent lead-in is not annotated.
    """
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
    lo, hi = first - 0.5 * period, duration_s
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
