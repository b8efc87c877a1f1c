"""Styled composed pieces (synth_midi.compose_styled): metres and beat levels, oom-pah and swing placement,
endings with a ritardando, pickups, and the rendered ground truth stopping at the final chord."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pretty_midi", reason="pretty_midi (dev extra) composes the styled pieces")


def _sm():
    from robodance.audio import synth_midi

    return synth_midi


def _first(style: str, pred, *, seconds: float = 40.0, seeds=range(100, 220)):
    sm = _sm()
    for seed in seeds:
        pm, spec = sm.compose_styled(seed, duration_s=seconds, style=style)
        if pred(pm, spec):
            return seed, pm, spec
    raise AssertionError(f"no {style} piece with the property in seeds {seeds}")


def _onsets(pm, program_pred) -> np.ndarray:
    return np.sort([n.start for i in pm.instruments if not i.is_drum and program_pred(i) for n in i.notes])


# Beats per bar the tempo map gives for each metre (pretty_midi's rule: 6/8 and 12/8 beat on the dotted
# quarter, 6/4 on the dotted half).
_BPB = {(2, 4): 2, (6, 8): 2, (4, 4): 4, (3, 4): 3, (12, 8): 4, (5, 4): 5, (6, 4): 2}


@pytest.mark.parametrize("style", ["march", "waltz", "ragtime", "swing", "blues", "boogie", "five_four", "six_four"])
def test_every_style_is_deterministic_and_beats_on_its_notated_level(style):
    sm = _sm()
    pm, spec = sm.compose_styled(7, duration_s=30.0, style=style)
    pm2, spec2 = sm.compose_styled(7, duration_s=30.0, style=style)
    assert spec == spec2 and spec.style == style
    assert [n.start for i in pm.instruments for n in i.notes] == [n.start for i in pm2.instruments for n in i.notes]
    beats, downs = np.asarray(pm.get_beats()), np.asarray(pm.get_downbeats())
    metre = (spec.numerator, spec.denominator)
    assert metre in _BPB
    first_bars = beats[(beats >= downs[1]) & (beats < downs[2])]
    assert first_bars.size == _BPB[metre]
    # The beat period is the notated beat: quarter bpm x quarters per beat.
    q_per_beat = {(6, 8): 1.5, (12, 8): 1.5, (6, 4): 3.0}.get(metre, 4.0 / spec.denominator)
    assert 60.0 / np.diff(beats[:3]).mean() == pytest.approx(spec.tempo_bpm / q_per_beat,
                                                            rel=max(0.02, 1.5 * spec.rubato))
    assert sum(len(i.notes) for i in pm.instruments) > 50


def test_march_oompah_bass_on_the_beats_and_chords_between():
    _, pm, spec = _first("march", lambda pm, s: s.numerator == 2 and not s.tempo_changes and s.rubato == 0)
    beats = np.asarray(pm.get_beats())
    period = float(np.median(np.diff(beats)))
    bass = pm.instruments[1 if spec.drums else 0]
    chords = pm.instruments[2 if spec.drums else 1]

    def phase(times):
        k = np.searchsorted(beats, times, side="right") - 1
        ok = (k >= 0) & (k < beats.size - 1)
        return (times[ok] - beats[k[ok]]) / period

    pb = phase(np.array([n.start for n in bass.notes]))
    pc = phase(np.array([n.start for n in chords.notes]))
    on_beat = lambda p: np.mean((p < 0.08) | (p > 0.92))         
    assert on_beat(pb) > 0.9                                       # "oom" on the beat
    assert np.mean(np.abs(pc - 0.5) < 0.08) > 0.9                  # "pah" on the off-beat


def test_swing_ride_offbeats_are_delayed_to_the_triplet():
    _, pm, spec = _first("swing", lambda pm, s: s.drums and s.swing > 0.16 and not s.tempo_changes
                            and s.rubato == 0)
    beats = np.asarray(pm.get_beats())
    period = float(np.median(np.diff(beats)))
    ride = np.array([n.start for i in pm.instruments if i.is_drum for n in i.notes if n.pitch == 51])
    k = np.searchsorted(beats, ride, side="right") - 1
    ok = (k >= 0) & (k < beats.size - 1)
    ph = (ride[ok] - beats[k[ok]]) / period
    off = ph[(ph > 0.2) & (ph < 0.85)]
    assert off.size > 10
    assert np.median(off) == pytest.approx(0.5 + spec.swing, abs=0.05)   # 2/3 of the beat, not 1/2


def test_ending_slows_down_and_holds_the_final_chord():
    _, pm, spec = _first("waltz", lambda pm, s: s.end_s > 0 and s.rubato == 0 and not s.tempo_changes)
    starts = np.array([n.start for i in pm.instruments for n in i.notes])
    assert starts.max() <= spec.end_s + 0.06                      # nothing after the final chord
    last = [n for i in pm.instruments for n in i.notes if abs(n.start - spec.end_s) < 0.06]
    assert len(last) >= 3 and max(n.end - n.start for n in last) >= 1.5     # a held chord
    beats = np.asarray(pm.get_beats())
    d = np.diff(beats[beats <= spec.end_s + 1e-6])
    assert d[-1] > 1.15 * np.median(d)                            # ritardando into the final chord


def test_pickup_starts_before_the_first_downbeat():
    _, pm, _ = _first("march", lambda pm, s: min(n.start for i in pm.instruments for n in i.notes)
                            < np.asarray(pm.get_downbeats())[1] - 0.05 and
                            min(n.start for i in pm.instruments for n in i.notes) > 0.2)
    downs = np.asarray(pm.get_downbeats())
    first_note = min(n.start for i in pm.instruments for n in i.notes)
    assert downs[0] < first_note < downs[1]
    # Only the melody plays in the pickup bar.
    early = [i for i in pm.instruments if any(n.start < downs[1] - 0.05 for n in i.notes)]
    assert len(early) == 1


def test_rendered_styled_ground_truth_stops_at_the_final_chord():
    pytest.importorskip("tinysoundfont", reason="tinysoundfont (dev extra) renders the pieces")
    sm = _sm()
    seed = next(s for s in range(300, 400) if sm.compose_styled(s, duration_s=20.0, style="blues")[1].end_s > 0)
    song = sm.make_song(seed, duration_s=20.0, sample_rate_hz=22050, style="blues")
    assert song.spec.end_s > 0
    assert song.beats_s.max() <= song.spec.end_s + 0.05
    assert song.beats_s.max() >= song.spec.end_s - 0.05          # the final chord is a beat
    assert song.samples.dtype == np.float32 and np.max(np.abs(song.samples)) <= 1.0
    assert np.isin(song.downbeats_s, song.beats_s).all()


def test_unknown_style_is_refused():
    with pytest.raises(ValueError, match="unknown style"):
        _sm().compose_styled(1, duration_s=10.0, style="polka")


def test_training_set_mixes_styled_random_and_beatless_items():
    pytest.importorskip("tinysoundfont", reason="tinysoundfont (dev extra) renders the pieces")
    from robodance.audio import train_beatnet as tb

    sm = _sm()
    data = tb.make_dataset(3, seconds=6.0, negative_every=3, styled_every=2)
    fr = 22050 / 512
    styled = sm.make_song(tb.STYLED_SEED0, duration_s=6.0, sample_rate_hz=22050, styled=True, synth_drums=True)
    plain = sm.make_song(tb.TRAIN_SEED0 + 1, duration_s=6.0, sample_rate_hz=22050)
    for (x, y, _), song in ((data[0], styled), (data[1], plain)):
        assert x.shape[1] == y.shape[1]
        want = np.unique(np.round(song.beats_s * fr).astype(int))
        np.testing.assert_array_equal(np.flatnonzero(y[0] == 1.0), want[want < y.shape[1]])
    assert not data[2][1].any()                                  # the beatless item has no beat
