"""The committee of beat trackers: agreement between beat sequences and the choice among trackers."""

from __future__ import annotations

import numpy as np
import pytest

from robodance.audio import beats as bt
from robodance.audio.analysis import analyze
from tests.conftest import click_song

SR = 22050


def test_agreement_is_the_f_measure_of_mir_eval():
    mir_eval = pytest.importorskip("mir_eval")
    rng = np.random.default_rng(3)
    for _ in range(40):
        a = np.sort(rng.uniform(0, 60, rng.integers(20, 120)))
        kept = a[rng.random(a.size) < 0.7]
        b = np.sort(np.concatenate([kept + rng.normal(0, 0.05, kept.size), rng.uniform(0, 60, rng.integers(0, 40))]))
        want = mir_eval.beat.f_measure(mir_eval.beat.trim_beats(a), mir_eval.beat.trim_beats(b))
        assert bt.beat_agreement(a, b) == pytest.approx(want, abs=1e-12)
        assert bt.beat_agreement(b, a) == pytest.approx(want, abs=1e-12)


def test_agreement_of_grids_on_and_off_the_beat_and_of_empty_results():
    grid = np.arange(0.0, 60.0, 0.5)
    assert bt.beat_agreement(grid, grid) == 1.0
    assert bt.beat_agreement(grid, grid + 0.25) == 0.0             # the off-beats
    assert bt.beat_agreement(grid, grid[::2]) == pytest.approx(2 * 55 / (110 + 55))  # half the tempo
    assert bt.beat_agreement(np.zeros(0), np.zeros(0)) == 1.0       # both hear no beat: they agree
    assert bt.beat_agreement(grid, np.zeros(0)) == 0.0
    assert bt.beat_agreement(np.array([1.0, 2.0]), grid) == 0.0


def test_the_committee_takes_the_member_the_others_back():
    grid = np.arange(0.0, 60.0, 0.5)
    off = grid + 0.25
    near = grid + 0.02
    pick, mean = bt.committee_choice([off, grid, near])
    assert pick == 1 and np.allclose(mean, [0.0, 0.5, 0.5])
    # all three disagree: the first member (the learned tracker in analyze) is kept
    assert bt.committee_choice([grid, grid + 0.2, grid + 0.35])[0] == 0
    # a tie between two that agree goes to the earlier one
    assert bt.committee_choice([off, grid, grid])[0] == 1
    with pytest.raises(ValueError):
        bt.committee_choice([grid])


def _needs_model():
    from robodance.audio import beatnet

    if beatnet.load_model() is None:
        pytest.skip("the committee needs the learned tracker's weights (models/beatnet.npz)")


def test_analyze_with_the_committee_finds_a_click_tracks_beats():
    import librosa

    _needs_model()
    y, beats = click_song(30.0, tempo_bpm=120.0, sample_rate_hz=SR)
    a = analyze(y[:, 0], sample_rate_hz=SR, tracker="committee")
    assert a.tempo_bpm == pytest.approx(120.0, rel=0.02)
    assert bt.beat_agreement(beats, a.beats_s) > 0.95
    # its beats are one member's, unchanged
    members = [analyze(y[:, 0], sample_rate_hz=SR, tracker=t).beats_s for t in ("learned", "dsp")]
    members.append(librosa.beat.beat_track(y=y[:, 0], sr=SR, units="time")[1])
    assert any(m.shape == a.beats_s.shape and np.allclose(m, a.beats_s, atol=1e-9) for m in members)


def test_a_short_clip_is_compared_too(monkeypatch):
    """Under 25 s the first 20 % is left out of the agreement instead of 5 s, so a 4 s clip is voted on."""
    from robodance.audio import analysis

    _needs_model()
    seen = []
    real = bt.committee_choice

    def spy(members, **kw):
        pick, mean = real(members, **kw)
        seen.append((kw["skip_s"], mean))
        return pick, mean

    monkeypatch.setattr(bt, "committee_choice", spy)
    y, _ = click_song(4.0, tempo_bpm=120.0, sample_rate_hz=SR)
    analysis.analyze(y[:, 0], sample_rate_hz=SR, tracker="committee")
    (skip, mean), = seen
    assert skip == pytest.approx(0.8, abs=0.01) and mean.max() > 0.5


def test_the_committee_needs_the_networks_weights(monkeypatch):
    from robodance.audio import beatnet
    from robodance.errors import AudioError

    monkeypatch.setattr(beatnet, "beat_activations", lambda mel_db, **kw: None)
    y, _ = click_song(10.0, tempo_bpm=120.0, sample_rate_hz=SR)
    with pytest.raises(AudioError, match="needs beatnet.npz"):
        analyze(y[:, 0], sample_rate_hz=SR, tracker="committee")


def test_analyze_with_the_committee_gives_no_beats_in_noise():
    _needs_model()
    y = (np.random.default_rng(0).standard_normal(SR * 20) * 0.1).astype(np.float32)
    a = analyze(y, sample_rate_hz=SR, tracker="committee")
    assert a.beats_s.size == 0 and a.downbeats_s.size == 0


def test_the_learned_fallback_asks_the_dsp_tracker_when_the_network_finds_no_beat(monkeypatch):
    """On timbres it never heard the network can miss a grid the DSP tracker finds: the fallback (the
    'auto' tracker set to learned, and the committee's learned member) takes the DSP beats then; the
    explicit learned tracker still gives none."""
    from robodance.audio import analysis, beatnet

    y, beats = click_song(20.0, tempo_bpm=120.0, sample_rate_hz=SR)
    dsp = analyze(y[:, 0], sample_rate_hz=SR, tracker="dsp").beats_s
    assert dsp.size > 20
    monkeypatch.setattr(beatnet, "beat_activations", lambda mel_db, **kw: np.zeros((2, mel_db.shape[1])))
    assert analyze(y[:, 0], sample_rate_hz=SR, tracker="learned").beats_s.size == 0
    monkeypatch.setattr(analysis, "AUTO_TRACKER", "learned")
    np.testing.assert_array_equal(analyze(y[:, 0], sample_rate_hz=SR, tracker="auto").beats_s, dsp)
    np.testing.assert_array_equal(analyze(y[:, 0], sample_rate_hz=SR, tracker="committee").beats_s, dsp)
