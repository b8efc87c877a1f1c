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
    grooves = {"Swing": 4, "Swing1": 4, "SwingSus": 4, "Swing68": 2, "Waltz": 3, "Polka": 2}
    a = hm.mma_chart(5, grooves, bars=24)
    assert a == hm.mma_chart(5, grooves, bars=24)
    lines = a.splitlines()
    assert lines[0] == "RndSeed 5"                      # MMA's own random choices repeat too
    assert lines[1].startswith("Tempo ") and lines[2].split()[1] in grooves
    bars = [int(ln.split()[0]) for ln in lines if ln[:1].isdigit()]
    assert bars == list(range(1, 25))
    assert any(hm.mma_chart(s, grooves) != a for s in range(6, 10))
    # a section may switch to a variation of the groove, never to one with another bar length
    for seed in range(40):
        used = [ln.split()[1] for ln in hm.mma_chart(seed, grooves, bars=40).splitlines() if ln.startswith("Groove")]
        assert len({grooves[g] for g in used}) == 1, used


def test_mma_beats_are_quarter_notes_whatever_the_time_signature():
    # MMA writes a 6/8 groove as "Time 2": two beats per bar, one per MIDI quarter note;
    # pretty_midi's own rule would put the beats on dotted quarters here.
    pm = _song(np.arange(0, 6, 0.25), bpm=100.0, numerator=6, denominator=8)
    beats, downs = hm.quarter_beats(pm, 2)
    assert np.diff(beats) == pytest.approx(np.full(beats.size - 1, 0.6))
    assert downs == pytest.approx(beats[::2])
    assert np.median(np.diff(pm.get_beats())) == pytest.approx(0.9)


def test_groove_table_reads_beats_per_bar_and_leaves_out_compound_and_fill_grooves(tmp_path):
    lib = tmp_path / "lib" / "stdlib"
    lib.mkdir(parents=True)
    (lib / "waltz.mma").write_text("Time 3\nDefGroove Waltz   A waltz\nDefGroove   WaltzSus  with strings\n"
                                   "DefGroove WaltzFill a fill\nDefGroove WaltzEnd an ending\n")
    (lib / "march.mma").write_text("Time 2\nTimesig 6 8\nDefGroove 68March A march\n")
    (lib / "rock.mma").write_text("Time 4\nDefGroove Rock x\nTime 3\nDefGroove RockWaltz y\n")
    assert hm.mma_grooves(tmp_path) == {"Rock": 4, "RockWaltz": 3, "Waltz": 3, "WaltzSus": 3}


def test_render_windows_keep_the_beats_inside_each_window():
    pytest.importorskip("tinysoundfont")
    onsets = np.arange(0.0, 24.0, 0.25)
    song = hm.load_midi("grid", _midi_bytes(_song(onsets)))
    out = hm.render_windows(song, seconds=8.0, n_windows=2, sample_rate_hz=22050, seed=1)
    assert len(out) == 2
    for y, b, d, _ in out:
        assert y.dtype == np.float32 and y.size == 8 * 22050
        assert b.size >= 14 and b.min() >= 0 and b.max() < 8.0
        assert np.diff(b) == pytest.approx(np.full(b.size - 1, 0.5))
        assert set(np.round(d, 6)) <= set(np.round(b, 6))
    free = np.sort(np.random.default_rng(2).uniform(0, 24, 100))
    assert hm.render_windows(hm.load_midi("free", _midi_bytes(_song(free))), seconds=8.0, n_windows=2,
                             sample_rate_hz=22050, seed=1) == []


def test_bar_grid_counts_pickups_split_bars_and_metre_changes():
    # 4/4: an eighth-note pickup, two full bars; beats count back from the bar line
    b, d = hm.bar_grid([(0.0, 0.5, 1.0, 4.0, 0.0), (0.5, 4.0, 1.0, 4.0, 0.0), (4.5, 4.0, 1.0, 4.0, 0.0)])
    assert b.tolist() == pytest.approx([0.5 + k for k in range(8)])
    assert d.tolist() == pytest.approx([0.5, 4.5])
    # a quarter pickup: its one beat sits on the pickup's start
    b, d = hm.bar_grid([(0.0, 1.0, 1.0, 4.0, 0.0), (1.0, 4.0, 1.0, 4.0, 0.0)])
    assert b.tolist() == pytest.approx([0, 1, 2, 3, 4]) and d.tolist() == pytest.approx([1.0])
    # a 3/4 bar split by a bar line (2 + 1 beats): one downbeat, beats continue
    b, d = hm.bar_grid([(0.0, 3.0, 1.0, 3.0, 0.0), (3.0, 2.0, 1.0, 3.0, 0.0), (5.0, 1.0, 1.0, 3.0, 0.0),
                        (6.0, 3.0, 1.0, 3.0, 0.0)])
    assert b.tolist() == pytest.approx(list(range(9))) and d.tolist() == pytest.approx([0, 3, 6])
    # a 2.5-beat final bar keeps its third beat; 6/8 beats on dotted quarters; a change to 2/2
    b, _ = hm.bar_grid([(0.0, 4.0, 1.0, 4.0, 0.0), (4.0, 2.5, 1.0, 4.0, 0.0)])
    assert b.tolist() == pytest.approx([0, 1, 2, 3, 4, 5, 6])
    b, d = hm.bar_grid([(0.0, 3.0, 1.5, 3.0, 0.0), (3.0, 4.0, 2.0, 4.0, 0.0)])
    assert b.tolist() == pytest.approx([0, 1.5, 3, 5]) and d.tolist() == pytest.approx([0, 3])
    # tuplet-rounding padding is no pickup; real left padding is
    b, d = hm.bar_grid([(0.0, 4.0, 1.0, 4.0, 0.0), (4.0, 3.99, 1.0, 4.0, 0.01)])
    assert d.tolist() == pytest.approx([0, 4]) and 4.0 in b.tolist()
    b, d = hm.bar_grid([(0.0, 2.0, 1.0, 4.0, 2.0), (2.0, 4.0, 1.0, 4.0, 0.0)])
    assert b.tolist() == pytest.approx([0, 1, 2, 3, 4, 5]) and d.tolist() == pytest.approx([2.0])
    # an overfull bar (ornaments with real durations) ends its bar: the next starts a new one
    b, d = hm.bar_grid([(0.0, 4.25, 1.0, 4.0, 0.0), (4.25, 4.0, 1.0, 4.0, 0.0)])
    assert d.tolist() == pytest.approx([0, 4.25]) and b.tolist() == pytest.approx([0, 1, 2, 3, 4, 4.25, 5.25,
                                                                                   6.25, 7.25])


def test_render_windows_cut_the_audio_where_their_beats_say():
    pytest.importorskip("tinysoundfont")
    # notes every quarter beat except a silent gap at 10-12 s of the song: a window that starts
    # at s must be quiet over [10 - s, 12 - s) (after the last note's release) and its beats are
    # the song's beats moved by -s
    onsets = np.concatenate([np.arange(0.0, 10.0, 0.25), np.arange(12.0, 24.0, 0.25)])
    song = hm.load_midi("gap", _midi_bytes(_song(onsets)))
    out = hm.render_windows(song, seconds=8.0, n_windows=8, sample_rate_hz=22050, seed=3)
    checked = 0
    for y, b, _, s in out:
        assert b + s == pytest.approx(song.beats_s[(song.beats_s >= s) & (song.beats_s < s + 8.0)][:b.size])
        env = np.sqrt(np.convolve(y.astype(np.float64) ** 2, np.ones(441) / 441, mode="same"))
        t = np.arange(y.size) / 22050
        gap = (t >= 10.0 - s + 0.6) & (t < 12.0 - s - 0.05)
        sound = ((t > 0.1) & (t < 10.0 - s - 0.1)) | ((t >= 12.0 - s + 0.1) & (t < 7.9))
        if gap.sum() > 22050 // 2 and sound.sum() > 22050:
            checked += 1
            assert env[gap].mean() < 0.05 * env[sound].mean()
    assert checked >= 1
