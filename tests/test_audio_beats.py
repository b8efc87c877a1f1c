"""Beat tracking with known answers: rendered MIDI songs with their tempo map, swing, metres,
silence, a beatless tone; the learned-activation decoder and its numpy inference."""

from __future__ import annotations

import numpy as np
import pytest

from robodance.audio import beatnet
from robodance.audio import beats as bt
from robodance.audio.analysis import analyze

SR = 22050
HAVE_MODEL = beatnet.load_model() is not None
TRACKERS = ["dsp"] + (["learned", "committee"] if HAVE_MODEL else [])


def _synth():
    pytest.importorskip("pretty_midi", reason="pretty_midi (dev extra) renders the MIDI fixtures")
    pytest.importorskip("tinysoundfont", reason="tinysoundfont (dev extra) renders the MIDI fixtures")
    from robodance.audio import synth_midi

    return synth_midi


def _f_measure(ref: np.ndarray, est: np.ndarray) -> float:
    mir_eval = pytest.importorskip("mir_eval")
    return float(mir_eval.beat.f_measure(ref, est))


def _song(*, seed: int, bpm: float, metre=(4, 4), swing=0.0, changes=(), ramp=False, style="rock",
          drums=True, seconds=24.0):
    sm = _synth()
    spec = sm.SongSpec(seed=seed, tempo_bpm=bpm, numerator=metre[0], denominator=metre[1], swing=swing,
                       drums=drums, tempo_changes=tuple(changes), ramp=ramp, style=style)
    return sm.make_song(seed, duration_s=seconds, sample_rate_hz=SR, spec=spec)


def test_rendered_song_ground_truth_follows_its_tempo_map():
    s = _song(seed=3, bpm=100.0, changes=[(5, 130.0)])
    d = np.diff(s.beats_s)
    assert d[0] == pytest.approx(0.6, abs=1e-3)            # 100 bpm before bar 5
    assert d[-1] == pytest.approx(60 / 130, abs=1e-3)      # 130 bpm after
    assert np.allclose(s.downbeats_s, s.beats_s[np.isin(s.beats_s, s.downbeats_s)])
    assert s.downbeats_s.size == pytest.approx(s.beats_s.size / 4, abs=1)
    assert s.samples.dtype == np.float32 and np.max(np.abs(s.samples)) <= 1.0


# The DSP tracker follows the local tempo within +-20 % of the global tempo; the learned one within +-35 %.
STEPS = [("dsp", 117.0)] + ([("learned", 130.0)] if HAVE_MODEL else [])


@pytest.mark.parametrize("tracker,new_bpm", STEPS)
def test_rendered_midi_with_tempo_step(tracker, new_bpm):
    s = _song(seed=11, bpm=100.0, changes=[(6, new_bpm)], style="rock")
    a = analyze(s.samples, sample_rate_hz=SR, tracker=tracker)
    assert _f_measure(s.beats_s, a.beats_s) >= 0.9


@pytest.mark.parametrize("tracker", TRACKERS)
def test_rendered_midi_swing_boogie(tracker):
    # Triplet-ish swing: the off-beat eighth at 2/3 of the beat; beats must stay on the beat.
    s = _song(seed=21, bpm=112.0, swing=1 / 6, style="boogie")
    a = analyze(s.samples, sample_rate_hz=SR, tracker=tracker)
    assert _f_measure(s.beats_s, a.beats_s) >= 0.9


# The DSP tracker's bass-harmony downbeats alone miss this 3/4 song's bars (a strict xfail until session 10);
# with the network's downbeat evidence added (analysis.DSP_DOWNBEATS = "combined") they find them. Without
# the weights it is the bass chroma alone again. (The first network put this 4/4 song's "one" on beat 3.)
_METRE_CASES = [pytest.param((3, 4), 3, "dsp", marks=[] if HAVE_MODEL else pytest.mark.xfail(
                    strict=True, reason="DSP 3/4 bars without the network's downbeat evidence")),
                ((4, 4), 4, "dsp")]
if HAVE_MODEL:
    _METRE_CASES += [((3, 4), 3, "learned"), ((4, 4), 4, "learned"), ((3, 4), 3, "committee"),
                     ((4, 4), 4, "committee")]


@pytest.mark.parametrize("metre,bpb,tracker", _METRE_CASES)
def test_rendered_midi_metre_and_downbeats(metre, bpb, tracker):
    s = _song(seed=31, bpm=120.0, metre=metre, style="rock", seconds=30.0)
    a = analyze(s.samples, sample_rate_hz=SR, tracker=tracker)
    assert _f_measure(s.beats_s, a.beats_s) >= 0.9
    assert a.beats_per_bar == bpb
    assert _f_measure(s.downbeats_s, a.downbeats_s) >= 0.8


@pytest.mark.parametrize("tracker", [pytest.param("dsp", marks=pytest.mark.xfail(
    strict=True, reason="the DSP tracker misses a third of this 6/8 song's beats"))] + TRACKERS[1:])
def test_rendered_midi_six_eight_beats_on_dotted_quarters(tracker):
    s = _song(seed=41, bpm=75.0 * 1.5, metre=(6, 8), style="ballad", seconds=30.0)
    assert np.median(np.diff(s.beats_s)) == pytest.approx(0.8, abs=1e-3)     # 75 dotted quarters/min
    a = analyze(s.samples, sample_rate_hz=SR, tracker=tracker)
    assert _f_measure(s.beats_s, a.beats_s) >= 0.85


@pytest.mark.parametrize("tracker", TRACKERS)
def test_no_beats_in_a_long_silence(tracker):
    # 10 s of drums+bass, 12 s of silence, 10 s of music again.
    s = _song(seed=51, bpm=120.0, style="four_floor", seconds=10.0)
    y = np.concatenate([s.samples, np.zeros(12 * SR, dtype=np.float32), s.samples])
    a = analyze(y, sample_rate_hz=SR, tracker=tracker)
    in_gap = (a.beats_s > 11.0) & (a.beats_s < 21.0)
    assert not np.any(in_gap), f"beats in silence at {a.beats_s[in_gap]}"
    assert np.sum(a.beats_s < 10.0) >= 15 and np.sum(a.beats_s > 22.0) >= 15


@pytest.mark.parametrize("tracker", TRACKERS)
def test_gliding_tone_without_rhythm_gets_few_beats(tracker):
    # A whale-like slow glide with a slow swell: no pulse, so no steady grid.
    t = np.arange(20 * SR) / SR
    f = 300 + 150 * np.sin(2 * np.pi * 0.07 * t)
    y = (0.5 * np.sin(2 * np.pi * np.cumsum(f) / SR) * (0.6 + 0.4 * np.sin(2 * np.pi * 0.11 * t))).astype(np.float32)
    a = analyze(y, sample_rate_hz=SR, tracker=tracker)
    assert a.beats_s.size <= 10


def test_refine_peaks_finds_subframe_vertex():
    x = np.arange(50, dtype=np.float64)
    true = np.array([10.3, 25.0, 39.7])
    act = sum(np.exp(-0.5 * ((x - c) / 1.2) ** 2) for c in true)
    got = bt.refine_peaks(np.array([10, 26, 40]), act)
    assert np.allclose(got, true, atol=0.08)


def test_drop_unheard_runs_keeps_short_gaps_and_drops_long_ones():
    act = np.zeros(400)
    frames = np.arange(10, 400, 20)
    heard = np.ones(frames.size, dtype=bool)
    heard[5:7] = False           # 2-beat rest inside the music: bridged
    heard[10:16] = False         # 6-beat silence: dropped
    heard[-2:] = False           # trailing unheard beats: dropped
    act[frames[heard]] = 0.9
    kept = bt.drop_unheard_runs(frames, act)
    assert set(frames[5:7]) <= set(kept)
    assert not set(frames[10:16]) & set(kept)
    assert not set(frames[-2:]) & set(kept)


@pytest.mark.parametrize("k,phase", [(2, 1), (3, 0), (3, 2)])
def test_slower_level_finds_the_notated_beat_among_half_believed_subdivisions(k, phase):
    frames = np.arange(20, 2000, 12)
    act = np.zeros(2100)
    act[frames] = 0.5
    act[frames[phase::k]] = 0.95                 # the notated beat: every k-th tracked beat, clearly stronger
    assert bt.slower_level(frames, act, ratio=1.3) == k
    even = np.zeros(2100)
    even[frames] = 0.8 + 0.05 * np.random.default_rng(k).standard_normal(frames.size)
    assert bt.slower_level(frames, even, ratio=1.3) == 1           # every beat alike: keep the level
    assert bt.slower_level(frames, act, ratio=0.0) == 1            # disabled
    weak = act * 0.3                                                # grid not believed: no slower level
    assert bt.slower_level(frames, weak, ratio=1.3) == 1


@pytest.mark.parametrize("bpb,phase", [(3, 1), (4, 2), (3, 0), (5, 3)])
def test_bar_pointer_finds_meter_and_phase(bpb, phase):
    rng = np.random.default_rng(bpb)
    frames = np.arange(5, 2000, 20)
    act = np.zeros(2010)
    is_one = (np.arange(frames.size) - phase) % bpb == 0
    act[frames] = np.where(is_one, rng.uniform(0.5, 0.9, frames.size), rng.uniform(0.0, 0.2, frames.size))
    idx, m = bt.downbeats_from_activation(frames, act)
    assert m == bpb
    assert np.array_equal(idx, np.flatnonzero(is_one))


def test_bar_pointer_follows_a_phase_change():
    frames = np.arange(5, 2005, 20)                   # 100 beats
    truth = np.concatenate([np.arange(0, 50, 4), np.arange(51, 100, 4)])   # one 5-beat bar at 48-50
    act = np.zeros(2010)
    act[frames] = 0.05
    act[frames[truth]] = 0.8
    idx, m = bt.downbeats_from_activation(frames, act)
    assert m == 4 and np.array_equal(idx, truth)


def test_numpy_inference_matches_torch(tmp_path):
    torch = pytest.importorskip("torch")
    from robodance.audio import train_beatnet as tb

    torch.manual_seed(0)
    model = tb.build_torch_model(2 * 16, channels=8, dilations=(1, 2, 4))
    model.eval()
    path = tmp_path / "bn.npz"
    tb.export(model, path, meta={"dilations": [1, 2, 4]})
    net = beatnet.load_npz(path)
    mel_db = np.random.default_rng(0).uniform(-80, 0, size=(16, 300))
    x = beatnet.net_input(mel_db)
    assert x.shape == (32, 300) and x.dtype == np.float32
    with torch.no_grad():
        ref = torch.sigmoid(model(torch.from_numpy(x[None]))).numpy()[0]
    np.testing.assert_allclose(net.activations(x), ref, atol=1e-5)


def test_learned_tracker_without_weights_raises_and_auto_falls_back(monkeypatch):
    from robodance.audio import analysis
    from robodance.errors import AudioError

    monkeypatch.setattr(beatnet, "load_model", lambda: None)
    monkeypatch.setattr(analysis, "AUTO_TRACKER", "learned")
    y = (0.1 * np.random.default_rng(1).standard_normal(3 * SR)).astype(np.float32)
    with pytest.raises(AudioError, match="beatnet.npz"):
        analyze(y, sample_rate_hz=SR, tracker="learned")
    assert analyze(y, sample_rate_hz=SR).duration_s == pytest.approx(3.0, abs=0.01)
    with pytest.raises(AudioError, match="unknown beat tracker"):
        analyze(y, sample_rate_hz=SR, tracker="madmom")


def test_ensemble_file_averages_its_members(tmp_path):
    torch = pytest.importorskip("torch")
    from robodance.audio import train_beatnet as tb

    paths = []
    for seed in (0, 1):
        torch.manual_seed(seed)
        model = tb.build_torch_model(2 * 16, channels=8, dilations=(1, 2))
        model.eval()
        paths.append(tmp_path / f"bn{seed}.npz")
        tb.export(model, paths[-1], meta={"dilations": [1, 2]})
    tb.export_ensemble(paths, tmp_path / "ens.npz", meta={"note": "test"})
    ens = beatnet.load_npz(tmp_path / "ens.npz")
    one, two = (beatnet.load_npz(p) for p in paths)
    x = beatnet.net_input(np.random.default_rng(2).uniform(-80, 0, size=(16, 200)))
    assert isinstance(ens, beatnet.BeatNetEnsemble) and len(ens.members) == 2
    np.testing.assert_allclose(ens.activations(x), (one.activations(x) + two.activations(x)) / 2, atol=1e-6)
    assert not np.allclose(one.activations(x), two.activations(x))


def test_extras_add_rubato_without_changing_the_song_drawn_without_them():
    sm = _synth()
    seed = next(k for k in range(200, 400) if sm.draw_extras(sm._draw_spec(np.random.default_rng(k), k)).rubato > 0)
    plain = sm.make_song(seed, duration_s=12.0, sample_rate_hz=SR)
    again = sm.make_song(seed, duration_s=12.0, sample_rate_hz=SR)
    extra = sm.make_song(seed, duration_s=12.0, sample_rate_hz=SR, extras=True)
    np.testing.assert_array_equal(plain.beats_s, again.beats_s)          # deterministic in the seed
    assert plain.spec.rubato == 0 and extra.spec.rubato > 0
    ratio = np.diff(extra.beats_s) / np.median(np.diff(extra.beats_s))
    assert ratio.max() - ratio.min() > 0.05                              # the tempo pushes and pulls
    assert extra.spec.tempo_bpm == plain.spec.tempo_bpm and extra.spec.style == plain.spec.style


def test_activation_confidence_is_the_median_beat_peak():
    act = np.zeros(300)
    frames = np.arange(10, 300, 20)
    act[frames] = np.linspace(0.1, 0.9, frames.size)
    act[frames[3] + 1] = 0.95                                  # within +-1 frame counts
    got = bt.activation_confidence(frames, act)
    v = act[frames].copy()
    v[3] = 0.95
    assert got == pytest.approx(float(np.median(v)))
    assert bt.activation_confidence(np.zeros(0, dtype=np.int64), act) == 0.0


def test_unbelieved_learned_grid_falls_back_to_dsp_in_auto_and_is_dropped_in_learned(monkeypatch):
    from robodance.audio import analysis

    # A click track the DSP tracker finds, and a fake network that marks its beats with p = 0.3 (every
    # fourth 0.6, so that the grid is tracked at all): the median beat is not believed.
    y = np.zeros(20 * SR, dtype=np.float32)
    for t in np.arange(0.5, 19.5, 0.5):
        k = int(t * SR)
        y[k:k + 200] = np.hanning(400)[200:] * 0.8
    fr = SR / analysis.ANALYSIS_HOP_LENGTH

    def weak(mel_db, model=None):
        a = np.zeros((2, mel_db.shape[1]), dtype=np.float32)
        idx = np.round(np.arange(0.5, 19.5, 0.5) * fr).astype(int)
        a[0, idx] = 0.3
        a[0, idx[::4]] = 0.6
        return a

    monkeypatch.setattr(beatnet, "beat_activations", weak)
    monkeypatch.setattr(analysis, "AUTO_TRACKER", "learned")
    dsp = analyze(y, sample_rate_hz=SR, tracker="dsp")
    assert dsp.beats_s.size >= 30
    auto = analyze(y, sample_rate_hz=SR, tracker="auto")
    np.testing.assert_array_equal(auto.beats_s, dsp.beats_s)
    assert analyze(y, sample_rate_hz=SR, tracker="learned").beats_s.size == 0


@pytest.mark.parametrize("tracker", TRACKERS)
def test_no_beats_in_the_ring_out_after_the_last_hit(tracker):
    # 14 s of music, then a final chord that rings for 4 s without any onset.
    s = _song(seed=61, bpm=126.0, style="rock", seconds=14.0)
    t = np.arange(4 * SR) / SR
    ring = sum(np.sin(2 * np.pi * f * t) for f in (220.0, 277.2, 329.6)) * np.exp(-t / 1.2) * 0.25
    y = np.concatenate([s.samples, ring.astype(np.float32)])
    a = analyze(y, sample_rate_hz=SR, tracker=tracker)
    last = s.beats_s[s.beats_s < 14.0].max()
    assert a.beats_s.size >= 20
    assert a.beats_s.max() <= last + 0.25, f"beats after the music at {a.beats_s[a.beats_s > last + 0.25]}"
