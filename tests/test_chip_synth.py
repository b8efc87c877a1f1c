"""The sound-chip renderer (robodance.audio.chip_synth), a training "font" for the beat network."""

from __future__ import annotations

import numpy as np
import pytest

pretty_midi = pytest.importorskip("pretty_midi")
pytest.importorskip("tinysoundfont")

from robodance.audio import chip_synth as cs  # noqa: E402
from robodance.audio import synth_midi as sm  # noqa: E402

SR = 22050


def _pm(notes, *, program=80, drum=False):
    pm = pretty_midi.PrettyMIDI(initial_tempo=120)
    inst = pretty_midi.Instrument(program=program, is_drum=drum)
    for start, end, pitch in notes:
        inst.notes.append(pretty_midi.Note(velocity=100, pitch=pitch, start=start, end=end))
    pm.instruments.append(inst)
    return pm


def test_the_divider_detunes_high_notes_only():
    hz = np.array([110.0, 440.0, 4186.0])
    got = cs._psg_pitch(hz)
    cents = 1200 * np.abs(np.log2(got / hz))
    assert cents[0] < 1 and cents[1] < 2          # dividers of 1017 and 254: in tune
    assert cents[2] > 5                            # divider 27: audibly out of tune
    # each is exactly the clock over 16 x a whole divider
    div = cs.PSG_CLOCK_HZ / (16 * got)
    assert np.allclose(div, np.round(div))


def test_waves_have_the_period_of_their_phase():
    phase = np.arange(1280) / 128.0                # 10 cycles of 128 samples (exact in binary)
    for kind in ({"wave": "pulse", "duty": 0.25}, {"wave": "triangle"},
                 {"wave": "table", "table": np.sin(2 * np.pi * np.arange(32) / 32)},
                 {"wave": "fm", "index": 2.0, "ratio": 2.0, "mod_phase": 0.3}):
        w = cs._wave(kind, phase)
        assert np.allclose(w[:-128], w[128:], atol=1e-9), kind["wave"]
        assert np.max(np.abs(w)) <= 1.0 + 1e-9
    pulse = cs._wave({"wave": "pulse", "duty": 0.25}, phase)
    assert np.mean(pulse > 0) == pytest.approx(0.25, abs=0.01)
    tri = cs._wave({"wave": "triangle"}, phase)
    assert len(np.unique(tri)) == 16 and tri.min() == -1.0 and tri.max() == 1.0


def test_a_note_sounds_from_its_frame_on_and_is_silent_before():
    pm = _pm([(1.0, 1.5, 69)])
    y = cs.render_chip(pm, sample_rate_hz=SR, duration_s=3.0)
    assert y.dtype == np.float32 and y.shape == (3 * SR,)
    assert np.max(np.abs(y)) == pytest.approx(0.9, abs=1e-6)
    assert np.max(np.abs(y[: int(0.97 * SR)])) < 1e-6          # frames of 20 or 16.7 ms: not before 0.98 s
    assert np.sqrt(np.mean(y[int(1.02 * SR):int(1.3 * SR)] ** 2)) > 0.01


def test_the_same_notes_render_the_same_and_other_notes_differently():
    a = cs.render_chip(_pm([(0.5, 1.0, 60), (1.0, 1.5, 64)]), sample_rate_hz=SR, duration_s=2.0)
    b = cs.render_chip(_pm([(0.5, 1.0, 60), (1.0, 1.5, 64)]), sample_rate_hz=SR, duration_s=2.0)
    c = cs.render_chip(_pm([(0.5, 1.0, 60), (1.0, 1.5, 65)]), sample_rate_hz=SR, duration_s=2.0)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize("frame_hz,arp_frames", [(50, 2), (60, 1), (60, 3)])
def test_a_chord_on_one_channel_is_an_arpeggio_of_its_notes_on_time(frame_hz, arp_frames):
    """The chord's notes in turn, low to high, one per step, and still on the music's time a minute in
    (at 60 Hz a step is not a whole number of samples)."""
    v = {"wave": "pulse", "duty": 0.5, "sustain": 1.0, "decay_s": 1.0, "steps": False, "psg_pitch": False,
         "octave": 0, "arp_frames": arp_frames}
    step_s = arp_frames / frame_hz
    t0 = round(60.0 / step_s) * step_s                 # a chord that starts on a step, a minute in
    notes = [pretty_midi.Note(velocity=127, pitch=p, start=t0, end=t0 + 1.0) for p in (64, 57, 60)]
    n = int((t0 + 1.2) * SR)
    y = cs._render_arpeggio(v, notes, SR, n, 1.0 / frame_hz)
    first = int(np.flatnonzero(np.abs(y) > 0)[0])
    assert abs(first / SR - t0) < 1.5 / SR             # it starts where it should, to the sample
    order = [57, 60, 64]
    j0 = round(t0 / step_s)                            # the step index decides which note sounds
    for j in range(j0, j0 + 6):
        seg = y[int(j * step_s * SR) + 20:int((j + 1) * step_s * SR) - 20]
        spec = np.abs(np.fft.rfft(seg * np.hanning(seg.size), 1 << 16))
        f0 = np.argmax(spec) * SR / (1 << 16)
        hz = 440 * 2 ** ((order[j % 3] - 69) / 12)
        assert abs(f0 - hz) < 8, (j, f0, hz)


def test_drum_hits_sound_on_the_frame_grid_of_their_times():
    times = [0.5, 1.0, 1.5, 2.0]
    pm = _pm([(t, t + 0.1, key) for t, key in zip(times, (36, 38, 42, 36))], drum=True)
    y = cs.render_chip(pm, sample_rate_hz=SR, duration_s=2.5)
    hop = 64
    env = np.sqrt(np.convolve(y.astype(np.float64) ** 2, np.ones(hop) / hop, mode="same"))
    for t in times:
        before = env[int((t - 0.03) * SR)]
        after = np.max(env[int(t * SR):int((t + 0.04) * SR)])
        assert after > 5 * before + 1e-4, t


def test_use_soundfont_chip_sends_render_to_the_chip_renderer():
    pm = _pm([(0.2, 0.8, 72), (0.4, 1.0, 76)], program=0)
    with sm.use_soundfont(sm.CHIP):
        assert sm.soundfont_path() == sm.CHIP
        y = sm.render(pm, sample_rate_hz=SR, duration_s=1.5)
    assert np.array_equal(y, cs.render_chip(pm, sample_rate_hz=SR, duration_s=1.5))
    assert not np.allclose(sm.render(pm, sample_rate_hz=SR, duration_s=1.5), y)   # TimGM6mb outside


def test_a_beat_is_trackable_through_the_chip_renderer():
    """A composed song rendered through the chip: the DSP tracker finds its beats (the timing is the MIDI's)."""
    import mir_eval

    from robodance.audio.analysis import analyze

    with sm.use_soundfont(sm.CHIP):
        s = sm.make_song(100_003, duration_s=30.0, sample_rate_hz=SR)
    got = analyze(s.samples, sample_rate_hz=SR, tracker="dsp").beats_s
    f = mir_eval.beat.f_measure(mir_eval.beat.trim_beats(s.beats_s), mir_eval.beat.trim_beats(np.asarray(got)))
    assert f > 0.8, f


def test_train_beatnet_takes_chip_as_a_font(tmp_path, capsys):
    from robodance.audio import train_beatnet as tb

    with pytest.raises(SystemExit) as e:                      # a real file is still required for other names
        tb.main(["--out", str(tmp_path / "x.npz"), "--extra-soundfont", "chip", str(tmp_path / "none.sf2")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "none.sf2: no such file" in err and "chip:" not in err
