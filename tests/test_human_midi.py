"""MIDI written by people for training the beat network (robodance.audio.human_midi): the WAD reader,
the beat-grid check that drops free-time passages, MMA chord charts and beat grids, window rendering."""

import io
import struct

import numpy as np
import pytest

pretty_midi = pytest.importorskip("pretty_midi")

from robodance.audio import human_midi as hm  # noqa: E402


def _song(onsets_s, *, bpm=120.0, numerator=4, denominator=4):
    pm = pretty_midi.PrettyMIDI(initial_tempo=bpm)
    pm.time_signature_changes.append(pretty_midi.TimeSignature(numerator, denominator, 0.0))
    inst = pretty_midi.Instrument(program=0)
    for t in onsets_s:
        inst.notes.append(pretty_midi.Note(velocity=90, pitch=60, start=float(t), end=float(t) + 0.1))
    pm.instruments.append(inst)
    return pm


def _midi_bytes(pm) -> bytes:
    buf = io.BytesIO()
    pm.write(buf)
    return buf.getvalue()


def _wad(lumps, ident=b"IWAD") -> bytes:
    body = b"".join(data for _, data in lumps)
    offs, pos = [], 12
    for _, data in lumps:
        offs.append(pos)
        pos += len(data)
    directory = b"".join(struct.pack("<ii8s", o, len(d), n.encode()) for o, (n, d) in zip(offs, lumps))
    return struct.pack("<4sii", ident, len(lumps), 12 + len(body)) + body + directory


def test_wad_reader_returns_the_midi_music_lumps_only(tmp_path):
    mid = _midi_bytes(_song(np.arange(0, 8, 0.5)))
    path = tmp_path / "music.wad"
    path.write_bytes(_wad([("MAP01", b"\x00" * 40), ("D_RUNNIN", mid), ("D_OLDMUS", b"MUS\x1a" + b"\x00" * 20),
                           ("DSPISTOL", b"\x03\x00" * 10)]))
    got = hm.freedoom_midis([path])
    assert [n for n, _ in got] == ["music_D_RUNNIN"]
    assert got[0][1] == mid
    song = hm.load_midi(*got[0])
    assert song.beats_s[:3] == pytest.approx([0.0, 0.5, 1.0])


def test_wad_reader_rejects_other_files(tmp_path):
    p = tmp_path / "x.wad"
    p.write_bytes(b"RIFF" + b"\x00" * 20)
    with pytest.raises(ValueError, match="not a WAD"):
        hm.freedoom_midis([p])


def test_grid_check_keeps_sequenced_music_and_drops_free_time_playing():
    beats = np.arange(0, 20, 0.5)                          # 120 bpm
    sixteenths = np.arange(0, 20, 0.125)
    triplets = np.arange(0, 20, 0.5 / 3)
    rng = np.random.default_rng(0)
    free = np.sort(rng.uniform(0, 20, 200))
    late = sixteenths + 0.06                               # a steady 60 ms offset: not this grid
    assert hm.on_grid_share(_song(sixteenths), beats, 0, 20) == 1.0
    assert hm.on_grid_share(_song(triplets), beats, 0, 20) == 1.0
    assert hm.on_grid_share(_song(free), beats, 0, 20) < 0.6
    assert hm.on_grid_share(_song(late), beats, 0, 20) < 0.1
    assert hm.on_grid_share(_song(free), beats, 0, 20) < hm.MIN_ON_GRID <= hm.on_grid_share(_song(sixteenths),
                                                                                             beats, 0, 20)
    assert hm.on_grid_share(_song([1.0, 2.0]), beats, 0, 20) == 0.0   # too few notes to judge


def test_chords_follow_the_key_and_mode():
    assert hm._chord("V7", 0, False) == "G7"
    assert hm._chord("ii7", 0, False) == "Dm7"
    assert hm._chord("IV", 7, False) == "C"
    assert hm._chord("VI", 9, True) == "F"                # A minor: flat sixth
    assert hm._chord("iv", 9, True) == "Dm"


def test_mma_chart_is_deterministic_and_numbers_every_bar():
    grooves = ["Swing", "Swing1", "SwingSus", "Waltz", "Polka"]
    a = hm.mma_chart(5, grooves, bars=24)
    assert a == hm.mma_chart(5, grooves, bars=24)
    lines = a.splitlines()
    assert lines[0].startswith("Tempo ") and lines[1].split()[1] in grooves
    bars = [int(ln.split()[0]) for ln in lines if ln[:1].isdigit()]
    assert bars == list(range(1, 25))
    assert any(hm.mma_chart(s, grooves) != a for s in range(6, 10))


def test_mma_beats_are_quarter_notes_whatever_the_time_signature():
    # MMA writes a 6/8 groove as "Time 2": two beats per bar, one per MIDI quarter note;
    # pretty_midi's own rule would put the beats on dotted quarters here.
    pm = _song(np.arange(0, 6, 0.25), bpm=100.0, numerator=6, denominator=8)
    beats, downs = hm.quarter_beats(pm, 2)
    assert np.diff(beats) == pytest.approx(np.full(beats.size - 1, 0.6))
    assert downs == pytest.approx(beats[::2])
    assert np.median(np.diff(pm.get_beats())) == pytest.approx(0.9)


def test_beats_per_bar_read_from_the_groove_library(tmp_path):
    lib = tmp_path / "lib" / "stdlib"
    lib.mkdir(parents=True)
    (lib / "march.mma").write_text("Time 2\nTimesig 6 8\nDefGroove 68March A march\nTime 4\nDefGroove Rock x\n")
    assert hm._beats_per_bar("Tempo 100\nGroove 68March\n1 C\n", tmp_path) == 2
    assert hm._beats_per_bar("Tempo 100\nGroove Rock\n1 C\n", tmp_path) == 4
    assert hm._beats_per_bar("Tempo 100\nGroove Unknown\n1 C\n", tmp_path) == 4
    assert hm.mma_grooves(tmp_path) == ["68March", "Rock"]


def test_render_windows_keep_the_beats_inside_each_window():
    pytest.importorskip("tinysoundfont")
    onsets = np.arange(0.0, 24.0, 0.25)
    song = hm.load_midi("grid", _midi_bytes(_song(onsets)))
    out = hm.render_windows(song, seconds=8.0, n_windows=2, sample_rate_hz=22050, seed=1)
    assert len(out) == 2
    for y, b, d in out:
        assert y.dtype == np.float32 and y.size == 8 * 22050
        assert b.size >= 14 and b.min() >= 0 and b.max() < 8.0
        assert np.diff(b) == pytest.approx(np.full(b.size - 1, 0.5))
        assert set(np.round(d, 6)) <= set(np.round(b, 6))
    free = np.sort(np.random.default_rng(2).uniform(0, 24, 100))
    assert hm.render_windows(hm.load_midi("free", _midi_bytes(_song(free))), seconds=8.0, n_windows=2,
                             sample_rate_hz=22050, seed=1) == []
