"""Tests of the "graph" choreography method (seed 002 §3.2.2, robodance.choreography.graph)."""

from __future__ import annotations

import logging
from itertools import pairwise

import numpy as np
import pytest

from robodance.choreography import ChoreographyOptions, choreograph
from robodance.choreography.graph import (
    GRID_PER_BEAT,
    SCALES,
    bhattacharyya,
    intensity_histogram,
    kinematic_beats,
    rhythm_curve,
    rhythm_match,
    window_distance,
)
from tests.test_choreography import (
    NEUTRAL,
    drifting_song,
    make_library,
    make_move,
    run,
    steady_song,
)

# ----------------------------------------------------------------------------- eq. 17


def test_bhattacharyya_identical_is_one_disjoint_is_zero():
    h = np.array([1.0, 3.0, 0.0, 6.0])
    assert bhattacharyya(h, h) == pytest.approx(1.0)
    assert bhattacharyya(h, 5.0 * h) == pytest.approx(1.0)     # normalised inside (eq. 17)
    assert bhattacharyya(np.array([1.0, 2.0, 0.0, 0.0]), np.array([0.0, 0.0, 4.0, 1.0])) == 0.0
    # hand-computed: p = (0.5, 0.5), q = (1, 0) -> sqrt(0.5)
    assert bhattacharyya(np.array([1.0, 1.0]), np.array([2.0, 0.0])) == pytest.approx(np.sqrt(0.5))
    assert bhattacharyya(np.zeros(3), np.ones(3)) == 0.0


def test_intensity_histogram_bins_and_clips():
    h = intensity_histogram(np.array([0.0, 0.1, 1.4, 9.0, -1.0]), n_bins=3, vmax=1.5)
    assert h.tolist() == [3.0, 0.0, 2.0]


# ----------------------------------------------------------------------------- eq. 16


def test_window_distance_zero_for_identical_windows_and_hand_computed():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(10, 19, 3))
    b = np.concatenate([a[-6:], rng.normal(size=(4, 19, 3))])   # b starts with a's last 6 frames
    assert window_distance(a, b, window=6) == pytest.approx(0.0)
    # shift every joint of the next window by 0.1 m: k frames * J joints * 0.1 m
    assert window_distance(a, b + np.array([0.0, 0.1, 0.0]), window=6) == pytest.approx(6 * 19 * 0.1)
    # only the last k frames of the previous and the first k of the next count
    c = b.copy()
    c[6:] += 5.0
    assert window_distance(a, c, window=6) == pytest.approx(0.0)


# ----------------------------------------------------------------------------- eq. 15


def test_rhythm_match_peaks_at_the_true_scale_and_shift():
    length = 4 * GRID_PER_BEAT
    music = rhythm_curve(np.arange(5) * GRID_PER_BEAT, x=np.arange(length))
    # motion rhythm points p with music beat b at p = 0.95 * b + 2, i.e. F^Mo(0.95 f + 2) hits every beat
    true_s, true_f0 = 0.95, 2.0
    pts = true_s * np.arange(5) * GRID_PER_BEAT + true_f0
    m = rhythm_match(music, pts)
    assert (m.scale, m.shift) == (true_s, true_f0)
    assert m.score == pytest.approx(1.0, abs=0.05)
    # off-beat motion scores clearly lower (scale and shift absorb part of the offset), none 0
    off = rhythm_match(music, np.arange(4) * GRID_PER_BEAT + GRID_PER_BEAT / 2)
    assert off.score < m.score - 0.2
    assert rhythm_match(music, np.zeros(0)).score == 0.0
    assert SCALES == (0.9, 0.95, 1.0, 1.05, 1.1)


def test_rhythm_match_hand_computed_binary_case():
    # binary signals: a term is 1*1/(1+1) = 1/2 where both have a rhythm point, else 0
    music = np.zeros(8)
    music[[0, 4]] = 1.0
    m = rhythm_match(music, np.array([0.0, 4.0]), scales=(1.0,), shifts=(0.0,), sigma=1e-3)
    assert m.score == pytest.approx(1.0)             # (1/2 + 1/2) / (sum(music) / 2)
    m = rhythm_match(music, np.array([0.0]), scales=(1.0,), shifts=(0.0,), sigma=1e-3)
    assert m.score == pytest.approx(0.5)


def test_kinematic_beats_are_speed_minima():
    fps, n = 60.0, 241
    t = np.arange(n) / fps
    pos = np.repeat(NEUTRAL[None].astype(np.float64), n, axis=0)
    pos[:, 7, 0] += 0.2 * np.sin(2 * np.pi * t)                 # 1 Hz: speed minima at t = 0.25 + k/2
    kb = kinematic_beats(pos, fps=fps) / fps
    np.testing.assert_allclose(kb, [0.25, 0.75, 1.25, 1.75, 2.25, 2.75, 3.25, 3.75], atol=1.5 / fps)
    assert kinematic_beats(np.repeat(NEUTRAL[None], 50, axis=0), fps=fps).size == 0


# ----------------------------------------------------------------------------- planner


def _graph(song, lib=None, seed=0, **kw):
    return run(song, lib, seed=seed, method="graph", **kw)


def test_graph_is_deterministic_and_seeds_differ():
    song = steady_song(40.0)
    lib = make_library(10)
    a, b, c = _graph(song, lib, 0), _graph(song, lib, 0), _graph(song, lib, 1)
    names = lambda ch: [s.move_name for s in ch.segments]
    assert names(a) == names(b)
    np.testing.assert_array_equal(a.poses.positions_m, b.poses.positions_m)
    assert names(a) != names(c)
    assert a.options.method == "graph"


def test_graph_plans_whole_phrases_on_bar_starts_without_repeats():
    song = steady_song(60.0)
    ch = _graph(song, make_library(10))
    down = set(np.flatnonzero(np.isin(ch.beats_s, ch.downbeats_s)).tolist()) | {ch.beats_s.size - 1}
    moves = [s for s in ch.segments if s.kind == "move"]
    assert len(moves) >= 10
    # a piece that splits a bar only costs the phrasing penalty (the seeded preferences may
    # outweigh it now and then): over 8 seeds, at most 5 % of the moves are off the bar grid
    off, total = 0, 0
    for seed in range(8):
        ms = [s for s in _graph(song, make_library(10), seed=seed).segments if s.kind == "move"]
        off += sum(not (s.start_beat in down and s.end_beat in down) for s in ms)
        total += len(ms)
    assert off <= 0.05 * total
    moves = [s for s in moves if s.start_beat in down and s.end_beat in down]
    last = ch.beats_s.size - 1
    assert all(4 <= s.end_beat - s.start_beat <= 8 for s in moves if s.end_beat != last)  # 1-2 bars of 4/4
    names = [s.move_name for s in ch.segments if s.kind == "move"]
    assert all(x != y for x, y in pairwise(names))
    # contiguous cover of the song, warps within the limit
    assert all(abs(x.end_s - y.start_s) < 1e-9 for x, y in zip(ch.segments, ch.segments[1:]))
    assert all(1 / 1.5 - 1e-9 <= s.time_warp <= 1.5 + 1e-9 for s in moves)


def test_graph_prefers_moves_whose_kinematic_beats_land_on_the_beats():
    # two otherwise equal moves at the song's tempo: one with its accents on the beats,
    # one with them shifted by half a beat; eq. 15 should pick the first far more often
    on = make_move("on_beat", seed=1, tempo_bpm=120.0)
    period_f = 30                                                  # frames per beat at 60 fps
    p = on.positions_m.copy()
    p[:, :, :] = np.roll(on.positions_m, period_f // 2, axis=0)
    p[: period_f // 2] = on.positions_m[0]
    off = type(on)(name="off_beat", energy=2, tempo_bpm=120.0, n_beats=4, fps=60.0, positions_m=p, tags=("arms",))
    other = make_move("filler", seed=7, tempo_bpm=120.0)
    counts = {"on_beat": 0, "off_beat": 0}
    for seed in range(4):
        ch = _graph(steady_song(40.0), [on, off, other], seed=seed)
        for s in ch.segments:
            if s.move_name in counts:
                counts[s.move_name] += 1
    assert counts["on_beat"] > counts["off_beat"]


def test_graph_follows_intensity():
    # quiet first half, loud second half: the loud half should get the faster (higher
    # keypoint speed) moves through eq. 17
    slow = [make_move(f"slow{i}", seed=10 + i, amp_m=0.05) for i in range(3)]
    fast = [make_move(f"fast{i}", seed=20 + i, amp_m=0.4) for i in range(3)]
    song = steady_song(64.0, loudness=lambda t: np.where(t < 32.0, 0.15, 1.0))
    ch = _graph(song, slow + fast)
    first = [s.move_name for s in ch.segments if s.kind == "move" and s.end_s <= 32.0]
    second = [s.move_name for s in ch.segments if s.kind == "move" and s.start_s >= 32.0]
    frac = lambda xs: np.mean([x.startswith("fast") for x in xs])
    assert frac(second) > frac(first)


def test_graph_handles_tempo_drift_and_three_four():
    ch = _graph(drifting_song(30.0), make_library(8))
    assert sum(s.kind == "move" for s in ch.segments) >= 5
    waltz = steady_song(30.0, beats_per_bar=3)
    ch = _graph(waltz, make_library(8))
    assert sum(s.kind == "move" for s in ch.segments) >= 5
    assert ch.poses.positions_m.shape[0] == int(np.ceil(30.0 * ch.poses.fps - 1e-9))


def test_graph_without_beat_align_falls_back_with_a_note(caplog):
    with caplog.at_level(logging.INFO, logger="robodance.choreography"):
        ch = _graph(steady_song(20.0), make_library(6), beat_align=False)
    assert any("beat_align=False" in n for n in ch.notes)
    assert sum(s.kind == "move" for s in ch.segments) >= 3


def test_graph_real_library_uses_many_moves():
    from robodance.motion.library import load_library

    ch = choreograph(steady_song(90.0, tempo_bpm=110.0), load_library(), seed=3, fps=30.0,
                     options=ChoreographyOptions(method="graph"))
    names = [s.move_name for s in ch.segments if s.kind == "move"]
    assert len(set(names)) >= 10
    assert all(x != y for x, y in pairwise(names))
    assert sum(s.kind == "hold" for s in ch.segments) <= 1


# ----------------------------------------------------------------------------- end to end


def test_graph_end_to_end_click_song_passes(tmp_path):
    import soundfile as sf

    from robodance.pipeline import make_dance, simulate_dance
    from robodance.report import build_report
    from tests.conftest import click_song

    y, _ = click_song(10.0, tempo_bpm=120.0, sample_rate_hz=22050)
    p = tmp_path / "click.wav"
    sf.write(p, y, 22050)
    dance = make_dance(p, options=ChoreographyOptions(method="graph"))
    assert dance.choreography.options.method == "graph"
    assert any(s.kind == "move" for s in dance.choreography.segments)
    report = build_report(dance, simulate_dance(dance))
    assert report.verdict in ("PASS", "WARN"), [c for c in report.checks if c.status == "FAIL"]
