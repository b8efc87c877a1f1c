"""dev-g: a beat-tracking dev set of game music written by people as MIDI, rendered like OpenMSX.

The held-out OpenMSX set is game music (OpenTTD's) written as MIDI files by people and rendered
through TimGM6mb. The other dev sets are either composed by this project (dev, dev-x, dev-s: the
learned network's home ground) or classical scores (dev-r). This set is the same kind of music
as OpenMSX, made the same way, from two Debian packages that are neither OpenMSX nor training
data:

* **FreeDM** (``freedm`` 0.12, BSD-3-Clause; the deathmatch game of the Freedoom project): the
  music lumps of freedm.wad whose notes are not those of a Freedoom track (the network trains on
  freedoom1/2.wad's music, :mod:`robodance.audio.human_midi`, so the shared tracks are left out by
  content, not by name) nor of a FreeDM track already taken (the wad repeats some under two names).
* **Planet Blupi** (``planetblupi-music-midi`` 1.14, GPL-3+): the game's 10 MIDI songs (7 fail the grid
  check below: their notes were played in without a matching tempo map).

Each song's first ``seconds`` s (120 s, as OpenMSX), beats and downbeats from the MIDI file's
tempo map and time signatures (:func:`robodance.audio.human_midi.load_midi`) where notes sound; a
song is left out when its time signature is 6/4-like (pretty_midi would put its beats on dotted
halves) or fewer than 80 % of its note onsets in that span sit on the beat grid (as the Freedoom
training windows). Rendered songs are cached in /tmp.

Get the files: ``apt-get download freedm planetblupi-music-midi freedoom`` and ``dpkg-deb -x``
each into one FOLDER (freedoom's wads are needed to recognise the shared tracks), then
``bench_beats.py --sets devg --game-midi FOLDER``.
"""

from __future__ import annotations

import hashlib
import io
import warnings
from pathlib import Path

import numpy as np

CACHE = Path("/tmp/robodance_devg_cache")
#: Part of the cache key: bump it when the selection, the labels or the rendering changes.
CACHE_VERSION = 1
#: A FreeDM track is Freedoom's when at least this share of its (pitch, onset) pairs is in one Freedoom track.
SHARED_NOTES = 0.5


def _notes(pm) -> set[tuple[int, float]]:
    return {(n.pitch, round(n.start, 2)) for i in pm.instruments for n in i.notes}


def source_files(folder: str | Path) -> tuple[Path, list[Path], list[Path]]:
    """(freedm.wad, the Freedoom wads, the Planet Blupi MIDI files) in ``folder``; FileNotFoundError if any is missing."""
    folder = Path(folder)
    freedm = folder / "usr/share/games/doom/freedm.wad"
    freedoom = sorted(folder.joinpath("usr/share/games/doom").glob("freedoom*.wad"))
    blupi = sorted(folder.joinpath("usr/share/planetblupi/music").glob("*.mid"))
    if not freedm.is_file() or not freedoom or not blupi:
        raise FileNotFoundError(f"{folder} needs usr/share/games/doom/freedm.wad, freedoom1/2.wad and "
                                "usr/share/planetblupi/music/*.mid (apt-get download freedm freedoom "
                                "planetblupi-music-midi; dpkg-deb -x each .deb into it)")
    return freedm, freedoom, blupi


def game_midis(folder: str | Path) -> list[tuple[str, bytes]]:
    """(name, MIDI bytes) of the dev-g songs in an unpacked folder (see the module docstring)."""
    import pretty_midi

    from robodance.audio.human_midi import freedoom_midis

    freedm, freedoom, blupi = source_files(folder)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")           # pretty_midi: tempo events on non-zero tracks
        training = [_notes(pretty_midi.PrettyMIDI(io.BytesIO(d))) for _, d in freedoom_midis(freedoom)]
        out = []
        kept: list[set] = []
        for name, data in freedoom_midis([freedm]):          # names "freedm_D_..."
            notes = _notes(pretty_midi.PrettyMIDI(io.BytesIO(data)))
            # not a Freedoom track, nor a FreeDM track already taken (the wad repeats a few under two names)
            shared = max(len(notes & t) for t in training + kept) / max(1, len(notes))
            if shared < SHARED_NOTES:
                out.append((name, data))
                kept.append(notes)
    out += [(f"blupi_{p.stem}", p.read_bytes()) for p in blupi]
    return out


def devg_songs(folder: str | Path, seconds: float, sample_rate_hz: int):
    """Yield (name, samples, beats_s, downbeats_s) of the dev-g songs (first ``seconds`` s; beats where
    notes sound), rendering each through TimGM6mb once (cached by content and settings)."""
    from real_scores import cached_song

    from robodance.audio.human_midi import GRID_TOLERANCE_S, MIN_ON_GRID, load_midi, on_grid_share, sounding_beats
    from robodance.audio.synth_midi import render
    from robodance.fileio import atomic_write_npz

    CACHE.mkdir(parents=True, exist_ok=True)
    for name, data in game_midis(folder):
        settings = f"{hashlib.sha1(data).hexdigest()}|{seconds}|{sample_rate_hz}|{MIN_ON_GRID}|" \
                   f"{GRID_TOLERANCE_S}|{CACHE_VERSION}"
        f = CACHE / f"{name}_{hashlib.sha1(settings.encode()).hexdigest()[:12]}.npz"
        if f.exists():
            yield from cached_song(name, f)
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            song = load_midi(name, data)
        pm = song.pm
        notes = [n for i in pm.instruments for n in i.notes]
        six_four = any(ts.denominator == 4 and ts.numerator % 3 == 0 and ts.numerator > 3
                       for ts in pm.time_signature_changes)
        if six_four or not notes or on_grid_share(pm, song.beats_s, 0.0, seconds) < MIN_ON_GRID:
            atomic_write_npz(f, kept=np.array(False))
            continue
        dur = min(seconds, pm.get_end_time())
        y = render(pm, sample_rate_hz=sample_rate_hz, duration_s=dur)
        peak = float(np.max(np.abs(y))) if y.size else 0.0
        b, d = sounding_beats(song.beats_s, song.downbeats_s, notes, 0.0, dur)
        y = (0.9 * y / peak).astype(np.float32) if peak > 0 else y
        atomic_write_npz(f, kept=np.array(True), y=y, beats=b, downs=d)
        yield name, y, b, d
