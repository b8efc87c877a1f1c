"""Beat-network training songs from MIDI written by people (redistributable sources only).

The composed songs of :mod:`robodance.audio.synth_midi` follow this project's own patterns;
a network trained on them alone wins every composed dev set and loses on real music. Two
Debian packages carry MIDI written by people, under licences that allow redistribution:

* **Freedoom** (``freedoom`` 0.12, BSD-3-Clause): the game's 67 music tracks (``D_*`` lumps
  of freedoom1.wad and freedoom2.wad, standard MIDI files), rock, metal, funk, ambient, by
  many composers. Beats are pretty_midi's (quarter notes through the tempo map, dotted
  quarters in compound x/8; pretty_midi reads the tempo events of track 0 only, and the
  rendering follows the same map, so labels and audio agree); tracks under a 6/4-like
  signature are left out (pretty_midi would put their beats on dotted halves). A window is
  used only if its notes sit on the beat grid (:func:`on_grid_share`), which drops
  free-time ambient passages.
* **MMA** (Musical MIDI Accompaniment, ``mma`` 21.09, GPL-2+): about 2,000 accompaniment
  grooves (drums, bass, chords, arpeggios) written by hand for styles from polka and
  march to bossa, swing, boogie and metal. :func:`mma_song` writes a chord chart (random
  key, progression, tempo, groove and its variations by 8-bar sections, sometimes a tempo
  step), runs MMA on it and takes the beats from MMA's beat grid: one MIDI quarter note per
  beat, ``Time`` beats per bar. Grooves under an x/8 time signature are left out: their
  ``Time`` counts eighths in some files and dotted quarters in others.

Get them without installing: ``apt-get download freedoom mma`` and ``dpkg-deb -x`` each .deb
into one folder (``FOLDER/usr/share/games/doom/*.wad``, ``FOLDER/usr/bin/mma``); then
``python3 FOLDER/usr/bin/mma -G`` once with ``MMA_HOME=FOLDER/usr/share/mma`` builds MMA's
groove index. Rendering uses the same soundfont as every other training song.
"""

from __future__ import annotations

import io
import logging
import os
import re
import struct
import subprocess
import sys
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

#: A note onset counts as on the grid within this distance (and 3 % of a beat) of a 16th or triplet-8th, s.
GRID_TOLERANCE_S = 0.015
#: A window is kept when at least this share of its note onsets sits on the grid (random onsets: at most
#: about 0.36, at 120 bpm and faster; fewer at slower tempi).
MIN_ON_GRID = 0.8


@dataclass(frozen=True)
class HumanMidi:
    """A MIDI song with its beats: pm (pretty_midi.PrettyMIDI); beats_s, downbeats_s (B,), (D,) float64."""

    name: str
    pm: object
    beats_s: np.ndarray
    downbeats_s: np.ndarray


def freedoom_midis(wads: list[str | Path]) -> list[tuple[str, bytes]]:
    """(lump name, MIDI bytes) of every music lump (``D_*``, standard MIDI) in the WAD files."""
    out = []
    for w in wads:
        d = Path(w).read_bytes()
        ident, n, off = struct.unpack("<4sii", d[:12])
        if ident not in (b"IWAD", b"PWAD"):
            raise ValueError(f"{w} is not a WAD file")
        for i in range(n):
            pos, size, raw = struct.unpack("<ii8s", d[off + 16 * i: off + 16 * i + 16])
            name = raw.rstrip(b"\0").decode("ascii", "replace")
            if name.startswith("D_") and d[pos:pos + 4] == b"MThd":
                out.append((f"{Path(w).stem}_{name}", d[pos:pos + size]))
    return out


def load_midi(name: str, data: bytes) -> HumanMidi:
    """A standard MIDI file's song with pretty_midi's beats and downbeats (tempo map and time signatures)."""
    import pretty_midi

    pm = pretty_midi.PrettyMIDI(io.BytesIO(data))
    return HumanMidi(name=name, pm=pm, beats_s=np.asarray(pm.get_beats(), dtype=np.float64),
                     downbeats_s=np.asarray(pm.get_downbeats(), dtype=np.float64))


def on_grid_share(pm, beats_s: np.ndarray, t0: float, t1: float) -> float:
    """Share of the note onsets in [t0, t1) within GRID_TOLERANCE_S of a 16th or triplet-8th of the beats."""
    on = np.sort(np.array([n.start for i in pm.instruments for n in i.notes if t0 <= n.start < t1]))
    b = beats_s
    if on.size < 8 or b.size < 2:
        return 0.0
    k = np.clip(np.searchsorted(b, on, side="right") - 1, 0, b.size - 2)
    period = b[k + 1] - b[k]
    frac = np.mod((on - b[k]) / period, 1.0)            # onsets past the last beat: its period continues
    grid = np.array([0, 1 / 4, 1 / 3, 1 / 2, 2 / 3, 3 / 4, 1])
    dist = np.min(np.abs(frac[:, None] - grid[None, :]), axis=1) * period
    # at most 3 % of a beat, so random onsets pass about as often at fast tempi as at 120 bpm
    return float(np.mean(dist <= np.minimum(GRID_TOLERANCE_S, 0.03 * period)))


def bar_grid(bars, *, min_padding_ql: float = 0.125) -> tuple[np.ndarray, np.ndarray]:
    """(beats, downbeats) in quarter lengths of a score's bars, in order.

    bars: iterable of (start_ql, length_ql, beat_unit_ql, bar_ql, padding_left_ql) per notated bar
    (a bar shorter than its time signature is a pickup when it opens the piece or is padded on the
    left, else the first part of a bar split by a bar line, continued by the next). Beats lie on
    the bar's own beat positions counted from where the full bar would start; a downbeat only where
    a full bar starts. Padding below ``min_padding_ql`` (tuplet rounding in an encoding) counts as
    none. An overfull bar (ornaments written with real durations) ends its bar.
    """
    eps = 1e-6
    beats: list[float] = []
    downs: list[float] = []
    carry = None                           # quarter lengths of the current bar already played
    for start, length, unit, bar, pad in bars:
        if carry is None:                  # the first bar: a pickup if short
            carry = bar - length if length < bar - eps else 0.0
        if pad >= min_padding_ql:
            carry = pad
        v = start - carry                  # where this bar's full bar starts
        if carry <= eps:
            downs.append(start)
        j = int(np.ceil((start - v) / unit - eps))
        while v + j * unit < start + length - eps:
            beats.append(v + j * unit)
            j += 1
        played = carry + length
        carry = played if played < bar - eps else 0.0
    return np.unique(np.round(beats, 6)), np.unique(np.round(downs, 6))


# ---------------------------------------------------------------- MMA chord charts

_MAJOR = [["I", "IV", "V7", "I"], ["I", "vi", "IV", "V7"], ["I", "vi", "ii", "V7"], ["I", "I", "IV", "V7"],
          ["ii7", "V7", "Imaj7", "Imaj7"], ["I", "V", "vi", "IV"], ["I", "IV", "I", "V7"], ["IV", "V7", "iii", "vi"]]
_MINOR = [["i", "iv", "V7", "i"], ["i", "VI", "III", "VII"], ["i", "i", "iv", "V7"], ["i", "VII", "VI", "V7"]]
_BLUES = ["I7", "IV7", "I7", "I7", "IV7", "IV7", "I7", "I7", "V7", "IV7", "I7", "V7"]
_NOTES = ["C", "Db", "D", "Eb", "E", "F", "F#", "G", "Ab", "A", "Bb", "B"]
_DEGREE = {"I": 0, "II": 2, "III": 4, "IV": 5, "V": 7, "VI": 9, "VII": 11}


def _chord(roman: str, key: int, minor: bool) -> str:
    m = re.match(r"(?i)(vii|vi|iv|v|iii|ii|i)(.*)", roman)
    assert m is not None
    deg, suffix = m.group(1), m.group(2)
    semis = _DEGREE[deg.upper()]
    if minor and deg.upper() in ("III", "VI", "VII"):
        semis -= 1                                   # natural minor's flat 3rd, 6th, 7th
    root = _NOTES[(key + semis) % 12]
    quality = "m" if deg.islower() else ""
    if suffix == "7" and quality == "m":
        return root + "m7"
    return root + quality + suffix


def mma_grooves(mma_home: str | Path) -> dict[str, int]:
    """Grooves MMA's libraries define (``DefGroove`` names) -> beats per bar (the ``Time`` in force),
    without intros, endings, fills and breaks, and without the grooves under an x/8 time signature
    (their ``Time`` counts eighths or dotted quarters depending on the file, so their beat level is
    not the notated one)."""
    table: dict[str, int] = {}
    for f in sorted(Path(mma_home, "lib").rglob("*.mma")):
        time_n, denominator = 4, 4
        for line in f.read_text(errors="replace").splitlines():
            parts = line.split()
            if len(parts) >= 2 and parts[0].lower() == "time" and parts[1].split("/")[0].isdigit():
                time_n = int(parts[1].split("/")[0])
            elif len(parts) >= 3 and parts[0].lower() == "timesig" and parts[2].isdigit():
                denominator = int(parts[2])
            elif len(parts) >= 2 and parts[0] == "DefGroove":
                if not re.search(r"(?i)(intro|end|fill|break)", parts[1]) and denominator != 8:
                    table[parts[1]] = time_n
    return dict(sorted(table.items()))


def _tempo_for(groove: str, rng: np.random.Generator) -> float:
    g = groove.lower()
    if re.search(r"ballad|lullaby|slow|hymn|largo|bolero", g):
        lo, hi = 55, 100
    elif re.search(r"fast|quick|hoedown|bluegrass|polka|punk|metal|reel|jig", g):
        lo, hi = 130, 230
    else:
        lo, hi = 70, 190
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _stem(groove: str) -> str:
    return re.sub(r"(\d+)?(sus|plus)*$", "", groove, flags=re.I).lower() or groove.lower()


def mma_chart(seed: int, grooves: dict[str, int], *, bars: int = 24) -> str:
    """An MMA chord chart: a groove and its variations (same stem, same beats per bar) by 8-bar
    sections, a key, a progression, a tempo; MMA's own random choices seeded too (``RndSeed``)."""
    rng = np.random.default_rng(seed)
    names = list(grooves)
    base = names[int(rng.integers(len(names)))]
    family = [g for g in names if _stem(g) == _stem(base) and grooves[g] == grooves[base]]
    tempo = _tempo_for(base, rng)
    key = int(rng.integers(12))
    minor = rng.random() < 0.3
    lines = [f"RndSeed {seed}", f"Tempo {tempo:.1f}", f"Groove {base}"]
    blues = not minor and rng.random() < 0.2
    bar = 1
    while bar <= bars:
        if bar > 1 and (bar - 1) % 8 == 0:
            if len(family) > 1 and rng.random() < 0.6:
                lines.append(f"Groove {family[int(rng.integers(len(family)))]}")
            if rng.random() < 0.15:
                tempo *= float(rng.choice([0.8, 0.9, 1.1, 1.25]))
                lines.append(f"Tempo {tempo:.1f}")
        phrase = _BLUES if blues else (_MINOR if minor else _MAJOR)[int(rng.integers(len(_MINOR if minor else _MAJOR)))]
        for roman in phrase:
            if bar > bars:
                break
            c = _chord(roman, key, minor)
            if rng.random() < 0.2:                  # two chords in the bar
                c2 = _chord(phrase[int(rng.integers(len(phrase)))], key, minor)
                lines.append(f"{bar} {c} {c2}")
            else:
                lines.append(f"{bar} {c}")
            bar += 1
    return "\n".join(lines) + "\n"


def mma_song(seed: int, *, mma: str | Path, grooves: dict[str, int], bars: int = 24) -> HumanMidi:
    """Run MMA (its ``usr/bin/mma`` script; MMA_HOME its ``usr/share/mma``) on :func:`mma_chart`.

    Beats are MMA's: one per MIDI quarter note from the start; downbeats every ``grooves[name]``
    (the groove's ``Time``) beats. Raises RuntimeError when MMA fails.
    """
    import pretty_midi

    mma = Path(mma)
    home = mma.parents[1] / "share" / "mma"
    chart = mma_chart(seed, grooves, bars=bars)
    with tempfile.TemporaryDirectory() as d:
        src, mid = os.path.join(d, "song.mma"), os.path.join(d, "song.mid")
        Path(src).write_text(chart)
        env = {**os.environ, "MMA_HOME": str(home)}
        r = subprocess.run([sys.executable, str(mma), src, "-f", mid], env=env, capture_output=True, text=True,
                           timeout=120)
        if r.returncode != 0 or not os.path.exists(mid):
            raise RuntimeError(f"MMA failed on seed {seed}: {r.stdout[-300:]} {r.stderr[-300:]}")
        pm = pretty_midi.PrettyMIDI(mid)
    first = re.search(r"^Groove (\S+)", chart, flags=re.M)
    if first is None or first.group(1) not in grooves:
        raise RuntimeError(f"MMA chart {seed} names no known groove")
    beats, downbeats = quarter_beats(pm, grooves[first.group(1)])
    return HumanMidi(name=f"mma_{seed}", pm=pm, beats_s=beats, downbeats_s=downbeats)


def quarter_beats(pm, beats_per_bar: int) -> tuple[np.ndarray, np.ndarray]:
    """(beats, downbeats) s: every MIDI quarter note from tick 0 to the end (through the tempo map),
    a downbeat every ``beats_per_bar``; the time signature is ignored (MMA's beat grid)."""
    end = pm.get_end_time()
    n_q = int(np.ceil(pm.time_to_tick(end) / pm.resolution)) + 1
    beats = np.array([pm.tick_to_time(k * pm.resolution) for k in range(n_q)])
    beats = beats[beats < end]
    return beats, beats[::beats_per_bar]


def sounding_beats(beats_s: np.ndarray, downbeats_s: np.ndarray, notes, t0: float, t1: float):
    """(beats, downbeats) of [t0, t1) relative to t0, only where notes sound: from half a beat (the
    median beat period) before the first onset in the span to the end of the last note starting in it.
    notes: objects with ``start`` and ``end`` (s), e.g. pretty_midi notes; at least one starts in the span."""
    first = min(n.start for n in notes if t0 <= n.start < t1)
    last = max((n.end for n in notes if n.start < t1), default=t0)
    period = float(np.median(np.diff(beats_s))) if beats_s.size > 1 else 0.5
    lo, hi = max(first - t0 - 0.5 * period, 0.0), min(t1 - t0, last - t0)
    b, d = beats_s - t0, downbeats_s - t0
    return b[(b >= lo) & (b < hi)], d[(d >= lo) & (d < hi)]


def render_windows(song: HumanMidi, *, seconds: float, n_windows: int, sample_rate_hz: int, seed: int,
                   max_song_s: float = 300.0):
    """Up to ``n_windows`` windows of ``seconds`` s (random starts) whose notes sit on the beat grid.

    Returns a list of (samples (N,) float32, beats_s, downbeats_s, start_s), times relative to the window
    that starts at start_s of the song,
    beats only where notes sound (from half a beat before the window's first onset to its last note end).
    """
    from robodance.audio.synth_midi import render

    pm = song.pm
    notes = [n for i in pm.instruments for n in i.notes]
    if not notes or song.beats_s.size < 4:
        return []
    end = min(pm.get_end_time(), max_song_s)
    if end < seconds * 0.5:
        return []
    rng = np.random.default_rng(seed)
    starts = [0.0] if end <= seconds else sorted(rng.uniform(0.0, end - seconds, size=n_windows))
    keep = [s for s in starts if on_grid_share(pm, song.beats_s, s, s + seconds) >= MIN_ON_GRID]
    if not keep:
        return []
    y = render(pm, sample_rate_hz=sample_rate_hz, duration_s=min(end, max(keep) + seconds))
    out = []
    for s in keep:
        a = int(s * sample_rate_hz)
        w = y[a:a + int(seconds * sample_rate_hz)]
        peak = float(np.max(np.abs(w))) if w.size else 0.0
        if w.size < sample_rate_hz * 5 or peak < 1e-4:
            continue
        b, d = sounding_beats(song.beats_s, song.downbeats_s, notes, s, s + seconds)
        out.append(((0.9 * w / peak).astype(np.float32), b, d, float(s)))
    return out


#: MMA charts for training use seeds MMA_SEED0 + k (a dev set of MMA songs would use other seeds).
MMA_SEED0 = 300_000


def training_windows(folder: str | Path, *, seconds: float, sample_rate_hz: int, n_mma: int,
                     windows_per_track: int = 4):
    """Yield (name, samples, beats_s, downbeats_s): Freedoom windows on the grid and ``n_mma`` MMA songs,
    interleaved, from an unpacked ``freedoom`` + ``mma`` folder (see the module docstring)."""
    folder = Path(folder)
    wads = sorted(folder.joinpath("usr/share/games/doom").glob("freedoom*.wad"))
    mma = folder / "usr/bin/mma"
    if not wads or not mma.is_file():
        raise FileNotFoundError(f"{folder} has no usr/share/games/doom/freedoom*.wad or usr/bin/mma "
                                "(apt-get download freedoom mma; dpkg-deb -x each .deb into it)")
    grooves = mma_grooves(folder / "usr/share/mma")
    tracks = freedoom_midis(wads)

    def freedoom():
        for t, (name, data) in enumerate(tracks):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")      # pretty_midi: tempo events on non-zero tracks
                song = load_midi(name, data)
            if any(ts.denominator == 4 and ts.numerator % 3 == 0 and ts.numerator > 3
                   for ts in song.pm.time_signature_changes):
                continue                             # pretty_midi puts 6/4's beats on dotted halves
            for w, (y, b, d, _) in enumerate(render_windows(song, seconds=seconds, n_windows=windows_per_track,
                                                         sample_rate_hz=sample_rate_hz, seed=t)):
                yield f"{name}_w{w}", y, b, d

    def mma_songs():
        from robodance.audio.synth_midi import render

        for k in range(n_mma):
            seed = MMA_SEED0 + k
            rng = np.random.default_rng(seed)
            try:
                s = mma_song(seed, mma=mma, grooves=grooves, bars=int(rng.integers(16, 41)))
            except (RuntimeError, subprocess.TimeoutExpired) as err:
                log.warning("skipped MMA chart %d: %s", seed, err)
                continue
            dur = min(seconds, s.pm.get_end_time())
            y = render(s.pm, sample_rate_hz=sample_rate_hz, duration_s=dur)
            yield s.name, y, s.beats_s[s.beats_s < dur], s.downbeats_s[s.downbeats_s < dur]

    a, b = freedoom(), mma_songs()
    while a is not None or b is not None:
        for it in (a, b):
            if it is None:
                continue
            try:
                yield next(it)
            except StopIteration:
                if it is a:
                    a = None
                else:
                    b = None
