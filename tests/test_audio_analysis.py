"""Beat tracking and features on signals with known answers (clicks, swing, 3/4, demo song, noise)."""

from __future__ import annotations

import numpy as np
import pytest

from robodance.audio import beats as bt
from robodance.audio.analysis import (
    ANALYSIS_HOP_LENGTH,
    ANALYSIS_SAMPLE_RATE_HZ,
    N_MELS,
    analyze,
    analyze_file,
    spectral_flux,
)
from robodance.audio.demo import (
    DEMO_BEATS_PER_BAR,
    DEMO_TEMPO_BPM,
    demo_beats_s,
    demo_downbeats_s,
    demo_duration_s,
    demo_song,
    write_demo_wav,
)
from robodance.errors import AudioError
from robodance.types import MusicAnalysis

SR = 22050
TOL_S = 0.05


def _click(*, freq: float, amp: float) -> np.ndarray:
    t = np.arange(int(0.03 * SR)) / SR
    return amp * np.sin(2 * np.pi * freq * t) * np.exp(-t / 0.008)


def render_clicks(times_s, *, total_s: float, amps=None, freqs=None) -> np.ndarray:
    """(N,) float32 click track: one decaying sine burst per time."""
    y = np.zeros(int(total_s * SR))
    n_t = len(times_s)
    amps = np.ones(n_t) if amps is None else amps
    freqs = np.full(n_t, 1500.0) if freqs is None else freqs
    for t, a, f in zip(times_s, amps, freqs):
        c = _click(freq=f, amp=a)
        k = round(t * SR)
        n = min(c.size, y.size - k)
        if n > 0:
            y[k:k + n] += c[:n]
    return (0.8 * y / np.max(np.abs(y))).astype(np.float32)


def assert_beats_match(est: np.ndarray, truth: np.ndarray, *, tol_s: float = TOL_S, min_recall: float = 0.95):
    """Every estimated beat is within tol of a true beat; most true beats are found."""
    assert est.size > 0, "no beats found"
    err = np.abs(est[:, None] - truth[None, :]).min(axis=1)
    assert np.all(err < tol_s), f"estimated beats off by up to {err.max() * 1000:.0f} ms"
    recall = np.mean(np.abs(truth[:, None] - est[None, :]).min(axis=1) < tol_s)
    assert recall >= min_recall, f"only {recall:.0%} of the true beats found"


@pytest.mark.parametrize("bpm", [90.0, 128.0, 150.0])
def test_click_track_fixed_tempo(bpm):
    truth = np.arange(0.3, 15.0, 60.0 / bpm)
    a = analyze(render_clicks(truth, total_s=15.5), sample_rate_hz=SR)
    assert_beats_match(a.beats_s, truth)
    assert a.tempo_bpm == pytest.approx(bpm, rel=0.02)


def test_the_tempo_ignores_a_silent_gap_between_two_passages():
    """8 s of 120 bpm, 10 s of silence, 8 s more: the beats are 0.5 s apart, so is the tempo (the
    mean over the whole span, gap included, said 74 bpm)."""
    truth = np.concatenate([np.arange(0.3, 8.0, 0.5), np.arange(18.3, 26.0, 0.5)])
    a = analyze(render_clicks(truth, total_s=26.5), sample_rate_hz=SR)
    assert not ((a.beats_s > 8.3) & (a.beats_s < 18.0)).any()          # none in the silence
    assert a.tempo_bpm == pytest.approx(120.0, rel=0.02)
    # a half-time section is no gap: 70 bpm then 140 bpm averages the intervals of both halves
    # (review: a cut at 1.5 x the global median dropped the slow half and said 137)
    from robodance.audio.analysis import grid_tempo_bpm

    slow_fast = np.concatenate([np.arange(0.0, 20.0, 60 / 70), 20.0 + np.arange(0.0, 20.0, 60 / 140)])
    assert grid_tempo_bpm(slow_fast) == pytest.approx(60.0 / np.diff(slow_fast).mean(), rel=1e-9)
    grid = np.concatenate([np.arange(0.0, 8.0, 0.5), 18.0 + np.arange(0.0, 8.0, 0.5)])
    assert grid_tempo_bpm(grid) == pytest.approx(120.0)
    stray = np.sort(np.append(grid, 13.03))                  # one beat in the silence (review: 75 bpm)
    assert grid_tempo_bpm(stray) == pytest.approx(120.0)
    missed = np.delete(np.arange(0.0, 20.0, 0.5), [10, 11])   # two beats missed in a row
    assert grid_tempo_bpm(missed) == pytest.approx(120.0)
    assert grid_tempo_bpm(np.array([0.0, 0.5])) == pytest.approx(120.0)
    assert grid_tempo_bpm(np.array([0.0, 0.5, 1.0])) == pytest.approx(120.0)


def test_click_track_changing_tempo():
    # Accelerando 100 -> 130 bpm over 20 s.
    t = [0.3]
    while t[-1] < 20.0:
        t.append(t[-1] + 60.0 / (100.0 + 30.0 * t[-1] / 20.0))
    truth = np.array(t[:-1])
    a = analyze(render_clicks(truth, total_s=20.5), sample_rate_hz=SR)
    assert_beats_match(a.beats_s, truth)


def test_swung_rhythm_beats_not_offbeats():
    # Beats (low, softer) at k*P; swung off-beat eighths (bright, LOUDER) at k*P + 2P/3.
    # A broadband DP locks onto the loud off-beats; the swing correction must move it back.
    p = 0.5
    beats = np.arange(0.3, 15.0, p)
    offs = beats + 2 * p / 3
    times = np.concatenate([beats, offs])
    amps = np.concatenate([np.full(beats.size, 0.7), np.full(offs.size, 1.0)])
    freqs = np.concatenate([np.full(beats.size, 300.0), np.full(offs.size, 3000.0)])
    a = analyze(render_clicks(times, total_s=15.5, amps=amps, freqs=freqs), sample_rate_hz=SR)
    assert a.tempo_bpm == pytest.approx(120.0, rel=0.02)
    assert_beats_match(a.beats_s, beats, min_recall=0.9)


def test_straight_offbeat_hats_do_not_steal_the_beat():
    # Kick-like low clicks on the beat, louder bright clicks exactly half-way between.
    p = 60.0 / 115.0
    beats = np.arange(0.3, 15.0, p)
    offs = beats + p / 2
    times = np.concatenate([beats, offs])
    amps = np.concatenate([np.full(beats.size, 0.6), np.full(offs.size, 1.0)])
    freqs = np.concatenate([np.full(beats.size, 80.0), np.full(offs.size, 4000.0)])
    # the DSP tracker's phase rule (the learned network follows the louder off-beat clicks)
    a = analyze(render_clicks(times, total_s=15.5, amps=amps, freqs=freqs), sample_rate_hz=SR, tracker="dsp")
    assert_beats_match(a.beats_s, beats, min_recall=0.9)


_COMMITTEE_4_4 = pytest.mark.xfail(strict=True, reason="the committee takes the network when all agree; its "
                                   "downbeats on these clicks are a beat late (why it is not the default)")


@pytest.mark.parametrize("beats_per_bar,bpm,tracker", [(3, 120.0, "auto"), (4, 110.0, "auto"), (3, 120.0, "committee"),
                                                       pytest.param(4, 110.0, "committee", marks=_COMMITTEE_4_4)])
def test_accented_downbeats_found(beats_per_bar, bpm, tracker):
    if tracker == "committee":
        from robodance.audio import beatnet

        if beatnet.load_model() is None:
            pytest.skip("the committee needs models/beatnet.npz")
    truth = np.arange(0.3, 15.0, 60.0 / bpm)
    one = np.arange(truth.size) % beats_per_bar == 0
    y = render_clicks(truth, total_s=15.5, amps=np.where(one, 1.0, 0.4), freqs=np.where(one, 200.0, 1500.0))
    a = analyze(y, sample_rate_hz=SR, tracker=tracker)
    assert_beats_match(a.beats_s, truth)
    assert a.beats_per_bar == beats_per_bar
    assert_beats_match(a.downbeats_s, truth[one], min_recall=0.9)


@pytest.mark.parametrize("source", ["learned", "combined"])
def test_the_dsp_tracker_can_take_the_networks_downbeats(source, monkeypatch):
    """analysis.DSP_DOWNBEATS (session 10's studies; the default is "combined"): the same DSP beats, the
    downbeats from the network's activation alone or added to the bass-chroma accent; 3/4 clicks still
    land on their accents."""
    import robodance.audio.analysis as A
    from robodance.audio import beatnet

    if beatnet.load_model() is None:
        pytest.skip("needs models/beatnet.npz")
    truth = np.arange(0.3, 15.0, 0.5)
    one = np.arange(truth.size) % 3 == 0
    y = render_clicks(truth, total_s=15.5, amps=np.where(one, 1.0, 0.4), freqs=np.where(one, 200.0, 1500.0))
    monkeypatch.setattr(A, "DSP_DOWNBEATS", "dsp")
    base = analyze(y, sample_rate_hz=SR)
    monkeypatch.setattr(A, "DSP_DOWNBEATS", source)
    net = analyze(y, sample_rate_hz=SR)
    np.testing.assert_array_equal(net.beats_s, base.beats_s)
    assert set(net.downbeats_s.tolist()) <= set(net.beats_s.tolist())
    assert_beats_match(net.downbeats_s, truth[one], min_recall=0.9)


def test_silence_raises():
    with pytest.raises(AudioError, match="silent"):
        analyze(np.zeros(SR * 5, dtype=np.float32), sample_rate_hz=SR)


def test_too_short_raises():
    with pytest.raises(AudioError, match="too short"):
        analyze(np.full(SR, 0.1, dtype=np.float32), sample_rate_hz=SR)


@pytest.mark.parametrize("seconds", [5.0, 15.0])
def test_noise_gives_few_beats_and_valid_features(seconds):
    rng = np.random.default_rng(7)
    y = (0.1 * rng.standard_normal(int(seconds * SR))).astype(np.float32)
    a = analyze(y, sample_rate_hz=SR)
    # "Few": fewer than one beat every two seconds (a forced 120 bpm grid would give 2/s).
    assert a.beats_s.size <= seconds / 2
    assert np.all(np.isfinite(a.onset_strength)) and np.isfinite(a.tempo_bpm)


def test_demo_song_beats_match_its_known_beats():
    y, sr = demo_song(sample_rate_hz=SR)
    assert y.dtype == np.float32 and y.size == round(demo_duration_s() * SR)
    a = analyze(y, sample_rate_hz=sr)
    assert a.tempo_bpm == pytest.approx(DEMO_TEMPO_BPM, rel=0.01)
    assert_beats_match(a.beats_s, demo_beats_s())
    assert a.beats_per_bar == DEMO_BEATS_PER_BAR
    assert_beats_match(a.downbeats_s, demo_downbeats_s(), min_recall=0.9)


def test_demo_song_is_deterministic_and_wav_round_trips(tmp_path):
    y1, _ = demo_song(sample_rate_hz=16000)
    y2, _ = demo_song(sample_rate_hz=16000)
    assert np.array_equal(y1, y2)
    assert np.max(np.abs(y1)) == pytest.approx(0.9, abs=1e-3)
    path = write_demo_wav(tmp_path / "demo.wav")
    a = analyze_file(path)
    assert a.duration_s == pytest.approx(demo_duration_s(), abs=0.01)
    assert_beats_match(a.beats_s, demo_beats_s())


def test_every_field_filled_on_one_frame_grid():
    y, sr = demo_song(sample_rate_hz=44100)     # non-analysis rate: resampled inside
    a = analyze(y, sample_rate_hz=sr)
    assert isinstance(a, MusicAnalysis)
    assert a.sample_rate_hz == ANALYSIS_SAMPLE_RATE_HZ
    assert a.frame_rate_hz == pytest.approx(ANALYSIS_SAMPLE_RATE_HZ / ANALYSIS_HOP_LENGTH)
    f = a.onset_strength.shape[0]
    assert f == 1 + round(a.duration_s * ANALYSIS_SAMPLE_RATE_HZ) // ANALYSIS_HOP_LENGTH
    assert a.spectral_flux.shape == (f,) and a.rms.shape == (f,)
    assert a.mfcc.shape == (13, f) and a.mel.shape == (N_MELS, f) and a.chroma.shape == (12, f)
    for arr in (a.onset_strength, a.spectral_flux, a.rms, a.mfcc, a.mel, a.chroma):
        assert arr.dtype == np.float32 and np.all(np.isfinite(arr))
    assert np.all(a.onset_strength >= 0) and np.all(a.spectral_flux >= 0) and np.all(a.rms >= 0)
    assert a.beats_s.dtype == np.float64 and np.all(np.diff(a.beats_s) > 0)
    assert np.all(np.isin(a.downbeats_s, a.beats_s))
    assert a.times_s[-1] <= a.duration_s + 1.0 / a.frame_rate_hz
    # Chroma follows the C - G - Am - F progression: C (pitch class 0) dominates bar 2.
    bar2 = (a.times_s > demo_downbeats_s()[1]) & (a.times_s < demo_downbeats_s()[2])
    assert int(np.argmax(a.chroma[:, bar2].mean(axis=1))) in (0, 4, 7)


def test_spectral_flux_eq_4_5_known_answer():
    mag = np.array([[1.0, 0.0, 2.0], [1.0, 2.0, 2.0], [0.0, 2.0, 0.0]])
    # Normalised columns E: [.5,.5,0], [0,.5,.5], [.5,.5,0].
    sf = spectral_flux(mag)
    assert sf.dtype == np.float32
    np.testing.assert_allclose(sf, [0.0, 0.25 + 0.0 + 0.25, 0.25 + 0.0 + 0.25], atol=1e-7)
    assert spectral_flux(np.zeros((4, 3)))[2] == 0.0


def test_ellis_dp_follows_impulses_with_jitter():
    rng = np.random.default_rng(0)
    truth = np.cumsum(20 + rng.integers(-1, 2, size=30))
    o = np.zeros(truth[-1] + 25)
    o[truth] = 1.0
    o += 0.05 * rng.random(o.size)
    frames = bt.dp_beats(bt.unit_std(o), period_frames=20.0)
    assert set(truth.tolist()) <= set(frames.tolist())


def test_tempo_prior_is_flat_in_dance_range_and_zero_outside_search():
    t = np.array([30.0, 80.0, 120.0, 160.0, 250.0])
    p = bt.tempo_prior(t, preferred=False)
    assert p[0] == 0.0 and p[-1] == 0.0 and np.all(p[1:4] == 1.0)
    q = bt.tempo_prior(t)
    assert q[2] == pytest.approx(1.0) and q[2] > q[3] > q[1] * 0.9 and q[0] == 0.0
