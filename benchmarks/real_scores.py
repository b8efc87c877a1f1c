"""dev-r: a beat-tracking dev set of real compositions (not composed by this project).

The composed dev sets (dev, devx, devs) are in-distribution for the learned beat network,
so they cannot tell which tracker (or committee of trackers) transfers to music written by
people. This set renders scores from the music21 corpus (pip ``music21``; string
quartets by Haydn, Mozart and Beethoven, a Joplin rag, polonaises, a mazurka, songs,
arias, trio sonatas, Bach chorales, Monteverdi madrigals) through the same General MIDI
soundfont, at the tempo of each score's metronome marks (a seeded random beat tempo of
60-180 bpm for the scores that have none: music21 would play them all at 120 quarters per
minute), repeats played once (expanding them costs minutes per quartet movement; the labels
follow the notes either way), and takes the exact beats and
downbeats from the score: one beat per beat unit of the time signature (the dotted
quarter in 6/8), pickup bars and bars split by a bar line counted as one bar
(:func:`robodance.audio.human_midi.bar_grid`). A piece is left out when fewer than 80 % of
its note onsets sit on the 16th or triplet-8th positions of its beats
(:func:`robodance.audio.human_midi.on_grid_share`, the rule for the Freedoom training
windows): where the encoding's bar lengths do not match its notes (ornaments written with
real durations push a bar's notes off its beats) its beats cannot be trusted; the check
also drops a few pieces it cannot judge (32nd-note figures, sextuplets).

It is a dev set (for choosing among trackers and decoder rules), never training data: some
corpus encodings restrict commercial use (music21/corpus/license.txt), so nothing of it is
redistributed; it is rebuilt from the installed music21 package and cached in /tmp.
The OpenMSX test set is not part of it.
"""

from __future__ import annotations

import hashlib
import zlib
from pathlib import Path

import numpy as np

# every file of these works (multi-part music with its own accompaniment; no melody-only tunes)
WORKS = [
    "joplin/maple_leaf_rag.mxl",
    "haydn/opus1no1/movement1.mxl", "haydn/opus1no1/movement2.mxl", "haydn/opus1no1/movement3.mxl",
    "haydn/opus1no1/movement4.mxl", "haydn/opus1no1/movement5.mxl",
    "haydn/opus74no1/movement1.mxl", "haydn/opus74no1/movement2.mxl", "haydn/opus74no1/movement3.mxl",
    "haydn/opus74no1/movement4.mxl",
    "mozart/k155/movement1.mxl", "mozart/k155/movement2.mxl", "mozart/k155/movement3.mxl",
    "mozart/k156/movement1.mxl", "mozart/k156/movement2.mxl", "mozart/k156/movement3.mxl",
    "mozart/k156/movement4.mxl",
    "mozart/k458/movement1.mxl", "mozart/k458/movement2.mxl", "mozart/k458/movement3.mxl",
    "mozart/k458/movement4.mxl",
    "mozart/k545/movement1_exposition.mxl",
    "mozart/k80/movement1.mxl", "mozart/k80/movement2.mxl", "mozart/k80/movement3.mxl", "mozart/k80/movement4.mxl",
    "beethoven/opus18no1/movement1.mxl", "beethoven/opus18no1/movement2.mxl", "beethoven/opus18no1/movement3.mxl",
    "beethoven/opus18no1/movement4.mxl",
    "beethoven/opus18no3.mxl", "beethoven/opus18no4.mxl", "beethoven/opus18no5.mxl", "beethoven/opus74.mxl",
    "schumann_clara/polonaise_op1n1.mxl", "schumann_clara/polonaise_op1n2.mxl",
    "schumann_clara/polonaise_op1n3.mxl", "schumann_clara/polonaise_op1n4.mxl",
    "schumann_robert/opus41no1/movement1.mxl", "schumann_robert/opus41no1/movement2.mxl",
    "schumann_robert/opus41no1/movement3.mxl", "schumann_robert/opus41no1/movement4.mxl",
    "chopin/mazurka06-2.krn", "schubert/Lindenbaum.xml", "verdi/laDonnaEMobile.mxl",
    "weber/concertino_clarinet.mxl", "handel/rinaldo/Lascia_chio_pianga.mxl", "corelli/opus3no1/1grave.xml",
    "cpebach/h186.mxl", "beach/prayer_of_a_tired_child.musicxml", "liliuokalani/aloha_oe.mxl",
    "johnson_j_r/lift_every_voice.mxl",
    "bach/bwv1.6.mxl", "bach/bwv10.7.mxl", "bach/bwv101.7.mxl", "bach/bwv102.7.mxl", "bach/bwv103.6.mxl",
    "monteverdi/madrigal.3.1.mxl", "monteverdi/madrigal.3.10.mxl", "monteverdi/madrigal.3.11.mxl",
]

# GM programs by the part's name, first match (string quartet parts as strings, a "Bass" part of any
# kind as contrabass, voices as choir, else piano or a wind)
_PROGRAMS = (("violin", 40), ("viola", 41), ("violoncello", 42), ("cello", 42), ("bass", 43), ("clarinet", 71),
             ("flute", 73), ("oboe", 68), ("horn", 60), ("soprano", 52), ("alto", 52), ("tenor", 52),
             ("canto", 52), ("quinto", 52), ("voice", 52), ("piano", 0))
CACHE = Path("/tmp/robodance_devr_cache")
#: Part of the cache key: bump it when the beat derivation or the rendering changes.
CACHE_VERSION = 3


def _program(part) -> int:
    name = (part.partName or "").lower()
    for key, prog in _PROGRAMS:
        if key in name:
            return prog
    return 0


#: Scores without any metronome mark play at a beat tempo drawn log-uniformly from this range (seeded by
#: the path), not at music21's default of 120 quarters per minute for all of them.
UNMARKED_BEAT_BPM = (60.0, 180.0)


def unmarked_seconds_per_quarter(path: str, beat_unit_ql: float) -> float:
    """Seconds per quarter note of an unmarked score: a beat tempo drawn from UNMARKED_BEAT_BPM."""
    rng = np.random.default_rng(zlib.crc32(path.encode()))
    bpm = float(np.exp(rng.uniform(*np.log(UNMARKED_BEAT_BPM))))
    return 60.0 / (bpm * beat_unit_ql)


def _seconds_map(score, path: str):
    """Quarter lengths -> seconds, from the score's metronome marks (piecewise constant tempo), or at
    :func:`unmarked_seconds_per_quarter` when it has none."""
    segs = []
    t = 0.0
    if not list(score.recurse().getElementsByClass("MetronomeMark")):
        ts = next(iter(score.parts[0].recurse().getElementsByClass("TimeSignature")), None)
        unit = float(ts.beatDuration.quarterLength) if ts is not None else 1.0
        bounds = [(0.0, float(score.highestTime), None)]
        spq_fixed = unmarked_seconds_per_quarter(path, unit)
    else:
        bounds = score.metronomeMarkBoundaries()
        spq_fixed = None
    for start, end, mm in bounds:
        spq = spq_fixed if spq_fixed is not None else mm.secondsPerQuarter()
        segs.append((start, end, t, spq))
        t += (end - start) * spq
    starts = np.array([s[0] for s in segs])

    def to_s(ql):
        ql = np.asarray(ql, dtype=np.float64)
        i = np.clip(np.searchsorted(starts, ql, side="right") - 1, 0, len(segs) - 1)
        s0 = starts[i]
        t0 = np.array([segs[j][2] for j in np.atleast_1d(i)]).reshape(i.shape)
        spq = np.array([segs[j][3] for j in np.atleast_1d(i)]).reshape(i.shape)
        return t0 + (ql - s0) * spq
    return to_s


def _beats_ql(part):
    """(beats, downbeats) in quarter lengths from the part's bars and time signatures (human_midi.bar_grid)."""
    from robodance.audio.human_midi import bar_grid

    bars = []
    ts = None
    for m in part.getElementsByClass("Measure"):
        # the bar's own signature, else the last one seen (getContextByClass misses one set in bar 1)
        ts = m.timeSignature or ts or m.getContextByClass("TimeSignature")
        if ts is None:
            continue
        bars.append((float(m.offset), float(m.duration.quarterLength), float(ts.beatDuration.quarterLength),
                     float(ts.barDuration.quarterLength), float(m.paddingLeft)))
    return bar_grid(bars)


def score_to_midi(path: str):
    """(pretty_midi.PrettyMIDI, beats_s, downbeats_s) of one corpus score."""
    import pretty_midi
    from music21 import corpus

    score = corpus.parse(path)
    to_s = _seconds_map(score, path)
    pm = pretty_midi.PrettyMIDI(resolution=960, initial_tempo=120.0)
    for part in score.parts:
        inst = pretty_midi.Instrument(program=_program(part))
        for n in part.flatten().stripTies().notes:
            if n.duration.quarterLength <= 0:
                continue                              # grace notes and chord symbols
            on = float(n.offset)
            t0, t1 = (float(x) for x in to_s([on, on + float(n.duration.quarterLength)]))
            vel = int(n.volume.velocity) if n.volume.velocity else 80
            for p in n.pitches:
                inst.notes.append(pretty_midi.Note(velocity=vel, pitch=int(p.midi), start=t0, end=max(t1, t0 + 0.03)))
        if inst.notes:
            pm.instruments.append(inst)
    b, d = _beats_ql(score.parts[0])
    return pm, to_s(b), to_s(d)


def cached_song(name: str, f: Path) -> list:
    """[(name, samples, beats, downbeats)] of a cached render; [] when the piece was left out."""
    with np.load(f) as z:
        return [(name, z["y"], z["beats"], z["downs"])] if bool(z["kept"]) else []


def devr_songs(seconds: float, sample_rate_hz: int, limit: int = 0, soundfont: str | None = None):
    """Yield (name, samples, beats_s, downbeats_s) of the rendered scores (first ``seconds`` s).
    Ground truth only where notes sound (as make_song: from half a beat before the first note).
    ``soundfont``: an .sf2 General MIDI font to render through instead of TimGM6mb (the same
    pieces and labels with other timbres). Rendered pieces and the grid check's verdict are
    cached in CACHE (keyed by the settings)."""
    from robodance.audio.human_midi import GRID_TOLERANCE_S, MIN_ON_GRID, on_grid_share, sounding_beats
    from robodance.audio.synth_midi import CHIP, CHIP_KEY, render, use_soundfont
    from robodance.fileio import atomic_write_npz

    CACHE.mkdir(parents=True, exist_ok=True)
    works = WORKS[:limit] if limit else WORKS
    font_key = None
    if soundfont is not None and str(soundfont) == CHIP:    # the built-in sound-chip renderer
        font_key = CHIP_KEY
    elif soundfont is not None:              # the font's content, not only its name
        h = hashlib.sha1()
        with open(soundfont, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
        font_key = f"{Path(soundfont).name}|{h.hexdigest()[:16]}"
    for path in works:
        name = path.replace("/", "_").rsplit(".", 1)[0]
        settings = f"{path}|{seconds}|{sample_rate_hz}|{MIN_ON_GRID}|{GRID_TOLERANCE_S}|{CACHE_VERSION}"
        if soundfont is not None:            # (TimGM6mb keeps its old keys)
            settings += f"|{font_key}"
        f = CACHE / f"{name}_{hashlib.sha1(settings.encode()).hexdigest()[:12]}.npz"
        if f.exists():
            yield from cached_song(name, f)
            continue
        pm, beats, downs = score_to_midi(path)
        if on_grid_share(pm, beats, 0.0, seconds) < MIN_ON_GRID:
            atomic_write_npz(f, kept=np.array(False))
            continue
        dur = min(seconds, pm.get_end_time())
        with use_soundfont(soundfont):
            y = render(pm, sample_rate_hz=sample_rate_hz, duration_s=dur)
        b, d = sounding_beats(beats, downs, [n for i in pm.instruments for n in i.notes], 0.0, dur)
        atomic_write_npz(f, kept=np.array(True), y=y, beats=b, downs=d)
        yield name, y, b, d
