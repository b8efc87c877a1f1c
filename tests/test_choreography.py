"""Tests of robodance.choreography on synthetic songs and synthetic moves with known answers."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest

from robodance.choreography import ChoreographyOptions, beat_grid, choreograph
from robodance.choreography.energy import energy_scale, frame_energy, span_energy
from robodance.choreography.seams import idle_sway
from robodance.choreography.warp import monotone_cubic, move_time_knots, sample_move
from robodance.errors import InputError, MotionError
from robodance.motion.skeleton import N_JOINTS, PARENTS, index
from robodance.types import Move, MusicAnalysis

FPS = 30.0
SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
FRAME_RATE_HZ = 50.0
MARK = index("l_wrist")      # carries the accent pulses
PULSE_SIGMA_S = 0.04


# ----------------------------------------------------------------------------- fixtures

def stick_neutral() -> np.ndarray:
    """(19, 3) float32 simple standing pose facing +X (independent of robodance.motion)."""
    p = {
        "pelvis": (0, 0, 0.9), "chest": (0, 0, 1.4), "neck": (0, 0, 1.5), "head": (0, 0, 1.62),
        "nose": (0.1, 0, 1.62), "l_shoulder": (0, 0.18, 1.4), "l_elbow": (0, 0.22, 1.12),
        "l_wrist": (0.05, 0.24, 0.88), "r_shoulder": (0, -0.18, 1.4), "r_elbow": (0, -0.22, 1.12),
        "r_wrist": (0.05, -0.24, 0.88), "l_hip": (0, 0.1, 0.9), "l_knee": (0.03, 0.1, 0.48),
        "l_ankle": (0, 0.1, 0.07), "l_toe": (0.14, 0.1, 0.0), "r_hip": (0, -0.1, 0.9),
        "r_knee": (0.03, -0.1, 0.48), "r_ankle": (0, -0.1, 0.07), "r_toe": (0.14, -0.1, 0.0),
    }
    from robodance.motion.skeleton import JOINT_NAMES
    return np.asarray([p[n] for n in JOINT_NAMES], dtype=np.float32)


NEUTRAL = stick_neutral()


def make_move(name: str, *, seed: int, tempo_bpm: float = 120.0, n_beats: int = 4, energy: int = 2,
              fps: float = 60.0, start_offset_m: float = 0.0, amp_m: float = 0.2) -> Move:
    """A synthetic move: smooth random arm/head excursions (zero at both ends), plus an
    accent pulse of the left wrist's x on every interior beat (known beat frames), plus
    optional start/end offsets (to make seams jump)."""
    rng = np.random.default_rng(seed)
    period = 60.0 / tempo_bpm
    n = round(n_beats * period * fps) + 1
    tau = np.arange(n) / fps
    total = n_beats * period
    env = np.sin(np.pi * tau / total)                       # 0 at both ends
    pos = np.repeat(NEUTRAL[None], n, axis=0).astype(np.float64)
    for j in (index("l_elbow"), index("r_elbow"), index("r_wrist"), index("head"), index("nose")):
        freq = rng.integers(1, 3)
        phase = rng.uniform(0, 2 * np.pi)
        dirn = rng.normal(size=3)
        dirn /= np.linalg.norm(dirn)
        pos[:, j] += amp_m * env[:, None] * np.sin(2 * np.pi * freq * tau / total + phase)[:, None] * dirn
    beat_t = np.arange(1, n_beats) * period
    d = np.min(np.abs(tau[:, None] - beat_t[None]), axis=1) if n_beats > 1 else np.full(n, 1e9)
    pos[:, MARK, 0] += 0.15 * np.exp(-0.5 * (d / PULSE_SIGMA_S) ** 2)
    if start_offset_m:
        off_a, off_b = rng.normal(size=3), rng.normal(size=3)
        ramp = (tau / total)[:, None]
        pos[:, :, :] += (start_offset_m * ((1 - ramp) * off_a + ramp * off_b))[:, None, :]
    return Move(name=name, energy=energy, tempo_bpm=tempo_bpm, n_beats=n_beats, fps=fps,
                positions_m=pos.astype(np.float32), tags=("arms",))


def make_library(n: int = 8, **kw) -> list[Move]:
    moves = []
    for i in range(n):
        moves.append(make_move(f"m{i}", seed=100 + i, energy=1 + i % 3, n_beats=(4, 8, 2, 4)[i % 4],
                               tempo_bpm=(120.0, 100.0, 128.0, 90.0)[i % 4], **kw))
    return moves


def make_analysis(beats_s: np.ndarray, *, duration_s: float, tempo_bpm: float = 120.0, beats_per_bar: int = 4,
                  downbeats_s: np.ndarray | None = None, loudness=None) -> MusicAnalysis:
    """MusicAnalysis with onset pulses on the beats (louder on bar starts) and RMS from
    ``loudness(t)`` (default constant)."""
    beats_s = np.asarray(beats_s, dtype=np.float64)
    if downbeats_s is None:
        downbeats_s = beats_s[::beats_per_bar]
    f = int(math.ceil(duration_s * FRAME_RATE_HZ))
    t = np.arange(f) / FRAME_RATE_HZ
    loud = np.ones(f) if loudness is None else np.asarray(loudness(t), dtype=np.float64)
    onset = np.full(f, 0.05)
    for b in beats_s:
        onset += np.exp(-0.5 * ((t - b) / 0.02) ** 2)
    for b in downbeats_s:
        onset += 0.5 * np.exp(-0.5 * ((t - b) / 0.02) ** 2)
    onset *= loud
    z = lambda *s: np.zeros(s, dtype=np.float32)  # noqa: E731
    return MusicAnalysis(duration_s=duration_s, sample_rate_hz=22050, tempo_bpm=tempo_bpm, beats_s=beats_s,
                         downbeats_s=np.asarray(downbeats_s, dtype=np.float64), beats_per_bar=beats_per_bar,
                         frame_rate_hz=FRAME_RATE_HZ, onset_strength=onset.astype(np.float32),
                         spectral_flux=z(f), rms=(0.1 * loud).astype(np.float32), mfcc=z(13, f), mel=z(64, f),
                         chroma=z(12, f))


def steady_song(duration_s: float = 30.0, tempo_bpm: float = 120.0, first_beat_s: float = 0.5, **kw) -> MusicAnalysis:
    beats = np.arange(first_beat_s, duration_s - 0.1, 60.0 / tempo_bpm)
    return make_analysis(beats, duration_s=duration_s, tempo_bpm=tempo_bpm, **kw)


def drifting_song(duration_s: float = 40.0, bpm0: float = 100.0, bpm1: float = 140.0) -> MusicAnalysis:
    """Tempo ramps linearly from bpm0 to bpm1; beats by integrating the tempo."""
    beats, t = [], 0.6
    while t < duration_s - 0.2:
        beats.append(t)
        bpm = bpm0 + (bpm1 - bpm0) * t / duration_s
        t += 60.0 / bpm
    return make_analysis(np.asarray(beats), duration_s=duration_s, tempo_bpm=0.5 * (bpm0 + bpm1))


def run(analysis, library=None, *, seed=0, fps=FPS, **opts):
    return choreograph(analysis, library if library is not None else make_library(), seed=seed, fps=fps,
                       options=ChoreographyOptions(**opts) if opts else None, neutral_pose_m=NEUTRAL)


def max_jump_m(pos: np.ndarray) -> float:
    """Largest per-joint displacement between consecutive frames, metres."""
    return float(np.linalg.norm(np.diff(pos, axis=0), axis=-1).max())


def bone_lengths(pos: np.ndarray) -> np.ndarray:
    par = np.asarray(PARENTS)
    child = np.nonzero(par >= 0)[0]
    return np.linalg.norm(pos[:, child] - pos[:, par[child]], axis=-1)


# ----------------------------------------------------------------------------- core behaviour

def test_same_seed_same_dance():
    song = drifting_song()
    a, b = run(song, seed=7), run(song, seed=7)
    assert np.array_equal(a.poses.positions_m, b.poses.positions_m)
    assert a.segments == b.segments


def test_different_seeds_give_visibly_different_dances():
    song = steady_song(40.0)
    a, b = run(song, seed=1), run(song, seed=2)
    names_a = [s.move_name for s in a.segments if s.kind == "move"]
    names_b = [s.move_name for s in b.segments if s.kind == "move"]
    assert names_a != names_b
    dist = np.linalg.norm(a.poses.positions_m - b.poses.positions_m, axis=-1).mean()
    # moves swing the arms/head by up to 0.2 m; the same dance would give 0
    assert dist > 0.02, dist


def test_one_seed_draws_differently_on_different_songs():
    """The random choices are seeded by the seed and the song: the 'random' control does not
    make the same picks on every song (which made its dances across songs near copies)."""
    from robodance.choreography.core import song_fingerprint

    a, b = steady_song(40.0), steady_song(48.0)          # the same beat grid, one 8 s longer
    assert song_fingerprint(a) == song_fingerprint(steady_song(40.0)) != song_fingerprint(b)
    picks = [[s.move_name for s in run(x, seed=3, method="random").segments if s.kind == "move"][:6]
             for x in (a, b)]
    assert picks[0] != picks[1]                          # seeded by the seed alone, these were equal
    assert run(a, seed=3, method="random").segments == run(a, seed=3, method="random").segments


@pytest.mark.parametrize("fps", [30.0, 50.0, 24.0])
def test_output_covers_the_song_at_fps(fps):
    song = steady_song(12.3)
    ch = run(song, fps=fps)
    pos = ch.poses.positions_m
    assert pos.dtype == np.float32 and pos.shape == (math.ceil(12.3 * fps), N_JOINTS, 3)
    assert ch.poses.fps == fps
    assert abs(ch.poses.duration_s - song.duration_s) < 1.0 / fps
    assert np.isfinite(pos).all()
    # segments tile the timeline, in order
    assert ch.segments[0].start_s == 0.0
    for s0, s1 in zip(ch.segments[:-1], ch.segments[1:]):
        assert s1.start_s == pytest.approx(s0.end_s)
    assert ch.segments[-1].end_s >= (ch.poses.n_frames - 1) / fps
    assert ch.segments[0].kind == "intro" and ch.segments[-1].kind == "outro"


def test_starts_and_ends_in_neutral_pose():
    for first_beat in (0.0, 0.5):
        ch = run(steady_song(10.0, first_beat_s=first_beat))
        pos = ch.poses.positions_m
        assert np.allclose(pos[0], NEUTRAL, atol=1e-5)
        assert np.allclose(pos[-1], NEUTRAL, atol=1e-5)


def test_no_back_to_back_repeats_and_variety():
    ch = run(steady_song(60.0), seed=3)
    names = [s.move_name for s in ch.segments if s.kind == "move"]
    assert len(names) > 10
    assert all(a != b for a, b in zip(names[:-1], names[1:]))
    assert len(set(names)) >= 5


def assert_accents_on_beats(ch) -> int:
    """Every interior beat of every move (the wrist pulse) peaks within 1 frame of its music beat.
    Returns the number of beats checked."""
    beats = ch.beats_s
    x = ch.poses.positions_m[:, MARK, 0] - NEUTRAL[MARK, 0]
    t = ch.poses.times_s
    checked = 0
    for s in ch.segments:
        if s.kind != "move":
            continue
        assert s.start_s == beats[s.start_beat] and s.end_s == beats[s.end_beat]
        n_move_beats = round((s.end_beat - s.start_beat) / s.beat_ratio)
        for j in range(1, n_move_beats):
            pos = s.start_beat + j * s.beat_ratio
            k = int(math.floor(pos))
            tb = beats[k] + (pos - k) * (beats[k + 1] - beats[k]) if k + 1 < beats.size else beats[k]
            win = np.nonzero(np.abs(t - tb) < 0.12)[0]
            peak = win[np.argmax(x[win])]
            assert abs(t[peak] - tb) <= 1.0 / ch.poses.fps + 1e-9, (s, j, t[peak], tb)
            checked += 1
    return checked


def test_accents_land_on_music_beats_under_tempo_drift():
    song = drifting_song(40.0, 95.0, 150.0)
    ch = run(song, seed=5, seam="none")
    assert assert_accents_on_beats(ch) > 20


def test_accents_on_real_tempo_maps():
    """The exact beat/bar annotations of real songs (tempo changes, 3/4, 5/4, 6/4)."""
    folder = SHARED_DATA / "music" / "openmsx"
    if not folder.is_dir():
        pytest.skip(f"shared data not found at {folder} (it is absent on a fresh clone)")
    files = sorted(folder.glob("*.beats.txt"))[::4]
    assert files
    lib = make_library()
    for f in files:
        beats = np.loadtxt(f, ndmin=1)
        down = np.loadtxt(str(f).replace(".beats.txt", ".downbeats.txt"), ndmin=1)
        bpb = int(np.median(np.diff(np.searchsorted(beats, down)))) if down.size > 1 else 4
        song = make_analysis(beats, duration_s=float(beats[-1]) + 1.0, downbeats_s=down, beats_per_bar=bpb,
                             tempo_bpm=60.0 / float(np.median(np.diff(beats))))
        ch = run(song, lib, seed=0, seam="none")
        assert np.isfinite(ch.poses.positions_m).all(), f.name
        moves = [s for s in ch.segments if s.kind == "move"]
        assert sum(s.end_s - s.start_s for s in moves) > 0.8 * (beats[-1] - beats[0]), f.name
        assert assert_accents_on_beats(ch) > 10, f.name


def test_warp_factor_near_one_and_half_time_mapping():
    """Moves authored at 120 bpm on a 60 bpm song play double-time (ratio 0.5), not at half speed."""
    lib = [make_move(f"m{i}", seed=i, tempo_bpm=120.0, n_beats=4) for i in range(4)]
    song = steady_song(30.0, tempo_bpm=60.0)
    ch = run(song, lib)
    moves = [s for s in ch.segments if s.kind == "move"]
    assert moves and all(s.beat_ratio == 0.5 for s in moves)
    assert all(s.time_warp == pytest.approx(1.0, rel=1e-6) for s in moves)
    # and at 240 bpm they play half-time (but the last bar, too short for 8 beats, may not)
    ch2 = run(steady_song(30.0, tempo_bpm=240.0), lib)
    moves2 = [s for s in ch2.segments if s.kind == "move"]
    assert len(moves2) > 5 and all(s.beat_ratio == 2.0 for s in moves2[:-1])


def test_beat_align_false_plays_at_authored_tempo():
    lib = make_library()
    song = steady_song(30.0, tempo_bpm=111.0)
    ch = run(song, lib, beat_align=False)
    by_name = {m.name: m for m in lib}
    moves = [s for s in ch.segments if s.kind == "move"]
    assert moves[0].start_s == pytest.approx(song.beats_s[0])
    for s in moves:
        m = by_name[s.move_name]
        assert s.time_warp == 1.0
        assert s.end_s - s.start_s == pytest.approx(m.n_beats * 60.0 / m.tempo_bpm)
    # the aligned dance puts segment ends on beats; the unaligned one mostly does not
    off = [min(abs(song.beats_s - s.end_s)) for s in moves]
    assert max(off) > 0.05
    aligned = run(song, lib)
    assert all(min(abs(song.beats_s - s.end_s)) < 1e-9 for s in aligned.segments if s.kind == "move")


def test_blend_removes_seam_jumps():
    lib = make_library(start_offset_m=0.06)   # moves start/end 6 cm (per axis sd) away from neutral
    song = steady_song(30.0)
    blend = run(song, lib, seed=4, seam="blend")
    none = run(song, lib, seed=4, seam="none")
    assert [s.move_name for s in blend.segments] == [s.move_name for s in none.segments]
    j_blend, j_none = max_jump_m(blend.poses.positions_m), max_jump_m(none.poses.positions_m)
    assert j_none > 0.05
    assert j_blend < 0.5 * j_none, (j_blend, j_none)
    # with blending, no seam jumps more than the moves themselves do inside a segment
    t = none.poses.times_s
    seam_t = np.asarray([s.start_s for s in none.segments[1:]])
    step = np.linalg.norm(np.diff(none.poses.positions_m, axis=0), axis=-1).max(axis=1)
    crosses = np.searchsorted(seam_t, t[:-1], side="right") != np.searchsorted(seam_t, t[1:], side="right")
    inside = step[~crosses].max()
    assert j_none > 1.5 * inside
    assert j_blend <= 1.1 * inside, (j_blend, inside)


def test_srm_seam_repairs_abnormal_frames():
    """seam="srm" (seed 000 AFOA): seams whose pose jump is abnormal by eq. 3 are regenerated
    by the SRM, everything else is left as the plain concatenation."""
    from robodance.choreography import srm

    lib = make_library(start_offset_m=0.06)
    song = steady_song(30.0)
    none = run(song, lib, seed=4, seam="none")
    fixed = run(song, lib, seed=4, seam="srm")
    assert [s.move_name for s in fixed.segments] == [s.move_name for s in none.segments]
    pn, pf = none.poses.positions_m, fixed.poses.positions_m
    fps = none.poses.fps
    ab = srm.abnormal_frames(pn, fps=fps)
    assert ab.size >= 5                      # the 6 cm offsets make the seams abnormal
    assert srm.abnormal_frames(pf[1:-1], fps=fps).size == 0
    assert max_jump_m(pf) < 0.5 * max_jump_m(pn)
    # frames far from every abnormal frame and from the ends are the untreated ones
    far = np.ones(pn.shape[0], bool)
    m = int(round(srm.HALF_WINDOW_S * fps))
    for n in ab:
        far[max(0, n - 3 * m):n + 3 * m] = False
    far[: int(0.3 * fps)] = far[-int(0.3 * fps):] = False
    assert far.sum() > 0.3 * far.size
    assert np.array_equal(pf[far], pn[far])
    # the regenerated frames are AFOA's on the plain concatenation, on the keyframes' bone lengths
    res = srm.afoa(pn, fps=fps)
    assert res.regions and np.array_equal(res.abnormal, ab)
    # and the choreography says what the SRM did (a user saw --seam srm equal --seam none, unexplained)
    assert fixed.srm_regions == len(res.regions) and none.srm_regions is None
    assert any(n.startswith(f"seam srm: {ab.size} abnormal frame(s)") for n in fixed.notes)
    plain = run(song, make_library(), seed=4, seam="srm")
    assert plain.srm_regions == 0 and any("the dance is the plain concatenation" in n for n in plain.notes)
    for k1, k2 in res.regions:
        if k1 < 0.3 * fps or k2 > pn.shape[0] - 0.3 * fps:
            continue
        np.testing.assert_allclose(pf[k1 + 1:k2], res.positions_m[k1 + 1:k2], atol=1e-6)
        ref = 0.5 * (bone_lengths(pn[k1:k1 + 1]) + bone_lengths(pn[k2:k2 + 1]))
        # (exact at 50 fps; resampling the model's frames to 30 fps shortens bones by < 1 mm)
        assert np.abs(bone_lengths(pf[k1 + 1:k2]) - ref).max() < 1e-3


def test_srm_all_seams_treats_every_seam():
    lib = make_library()
    song = steady_song(20.0)
    paper = run(song, lib, seed=1, seam="srm")
    every = run(song, lib, seed=1, seam="srm", srm_all_seams=True)
    none = run(song, lib, seed=1, seam="none")
    # the library's seams are continuous, so AFOA (detection) leaves the middle untouched ...
    mid = slice(int(0.3 * FPS), -int(0.3 * FPS))
    assert np.array_equal(paper.poses.positions_m[mid], none.poses.positions_m[mid])
    # ... while srm_all_seams regenerates a window around every seam
    assert not np.array_equal(every.poses.positions_m[mid], none.poses.positions_m[mid])


def test_energy_follows_the_music():
    """Quiet first half, loud second half: calmer moves first, vigorous moves later."""
    lib = [make_move(f"calm{i}", seed=i, energy=1) for i in range(3)] + \
          [make_move(f"wild{i}", seed=10 + i, energy=3) for i in range(3)]
    song = steady_song(40.0, loudness=lambda t: np.where(t < 20.0, 0.3, 1.0))
    ch = run(song, lib, seed=0)
    first = [s.move_energy for s in ch.segments if s.kind == "move" and s.end_s <= 20.0]
    second = [s.move_energy for s in ch.segments if s.kind == "move" and s.start_s >= 20.0]
    assert np.mean(first) < 1.6 and np.mean(second) > 2.4, (first, second)
    assert {s.energy for s in ch.segments if s.kind == "move"} >= {1, 3}


def test_segments_start_on_bars_after_a_pickup():
    """Two pickup beats before the first downbeat: phrases after it start on bar starts."""
    beats = np.arange(0.5, 30.0, 0.5)
    song = make_analysis(beats, duration_s=30.2, downbeats_s=beats[2::4])
    ch = run(song, seed=0, temperature=0.05)
    down = set(int(i) for i in np.searchsorted(ch.beats_s, ch.downbeats_s))
    assert min(down) == 2
    starts = [s.start_beat for s in ch.segments if s.kind in ("move", "hold") and s.start_beat >= 2]
    assert starts and all(b in down for b in starts)


@pytest.mark.parametrize("beats_per_bar,pickup", [(4, 3), (4, 1), (3, 2)])
def test_no_phrase_runs_across_a_bar_line_at_the_default_temperature(beats_per_bar, pickup):
    """Whatever the seed, a segment that starts off the bar ends by the next bar start or on a later
    one, so phrases fall back onto the bars at once. (A penalty for crossing lost to the many crossing
    moves in the softmax: after a 3-beat pickup the phrases started a beat early for half a minute.)"""
    beats = np.arange(0.5, 40.0, 0.5)
    song = make_analysis(beats, duration_s=40.2, beats_per_bar=beats_per_bar, downbeats_s=beats[pickup::beats_per_bar])
    for seed in range(6):
        ch = run(song, seed=seed)
        down = set(int(i) for i in np.searchsorted(ch.beats_s, ch.downbeats_s))
        segs = [s for s in ch.segments if s.kind in ("move", "hold")]
        crossing = [(s.start_beat, s.end_beat) for s in segs if s.kind == "move" and s.start_beat not in down
                    and s.end_beat not in down | {ch.beats_s.size - 1} and any(s.start_beat < d < s.end_beat for d in down)]
        assert not crossing, (seed, crossing)
        on_bar = np.mean([s.start_beat in down for s in segs if s.kind == "move"])
        assert on_bar >= (0.4 if beats_per_bar == 3 else 0.8), (seed, on_bar)   # 3/4: 4-beat moves alternate


@pytest.mark.parametrize("beats_per_bar,bpm", [(5, 70.0), (5, 95.0), (5, 120.0), (5, 150.0), (5, 170.0), (7, 120.0)])
def test_odd_bars_are_filled_by_the_first_beats_of_a_move_not_held(beats_per_bar, bpm):
    """Moves are 2, 4 and 8 beats, so a 5/4 or 7/4 bar has no whole-move fill: the planner held
    (idle sway) about one beat of each bar (14 % of a 120-bpm song). Off the bar, the first beats of a
    move now fill up to the bar start; on the beats as a whole move's are."""
    from robodance.motion.library import load_library

    lib = list(load_library())
    beats = np.arange(0.5, 60.0, 60.0 / bpm)      # (at 95 bpm the 2-beat move at double time fits too)
    song = make_analysis(beats, duration_s=60.2, tempo_bpm=bpm, beats_per_bar=beats_per_bar)
    held_share = []
    for seed in range(4):
        ch = choreograph(song, lib, seed=seed, fps=FPS, options=ChoreographyOptions(seam="none"))
        down = set(int(i) for i in np.searchsorted(ch.beats_s, ch.downbeats_s))
        segs = [s for s in ch.segments if s.kind in ("move", "hold")]
        held_share.append(sum(s.end_beat - s.start_beat for s in segs if s.kind == "hold") / (beats.size - 1))
        n_beats = {mv.name: mv.n_beats for mv in lib}
        cut = [s for s in segs if s.kind == "move" and s.move_beats < n_beats[s.move_name]]
        assert cut, seed
        for s in cut:
            assert s.start_beat not in down and s.end_beat in down | {beats.size - 1}, (seed, s)
            assert s.end_beat - s.start_beat == s.move_beats * s.beat_ratio
            # the first move_beats of the move, on the music's beats (a steady grid: a linear time map)
            mv = next(m for m in lib if m.name == s.move_name)
            f = np.arange(int(np.ceil(s.start_s * FPS)), int(np.floor(s.end_s * FPS)))
            tau = (f / FPS - s.start_s) * s.time_warp
            np.testing.assert_allclose(ch.poses.positions_m[f], sample_move(mv, tau), atol=2e-4)
    assert np.mean(held_share) < 0.03 and max(held_share) < 0.05, held_share   # a beat a bar: 0.14-0.2


def test_a_four_four_dance_plays_whole_moves():
    """The fill from the first beats of a move is offered only where no whole move ends on the bar."""
    lib = make_library()
    for seed in range(4):
        ch = run(steady_song(40.0), lib, seed=seed)
        n_beats = {mv.name: mv.n_beats for mv in lib}
        assert all(s.move_beats == n_beats[s.move_name] for s in ch.segments if s.kind == "move"), seed


def test_after_the_last_beat_the_robot_sways_while_the_music_plays_then_stands():
    """Beats end at 20 s, the music plays on to 26 s, then silence to 30 s: the outro sways (not a
    statue for 6 s of music, QA sweep) and is still in the silence."""
    beats = np.arange(0.5, 20.01, 0.5)
    loud = lambda t: np.where(t < 26.0, 1.0, 1e-4)      # noqa: E731
    ch = run(make_analysis(beats, duration_s=30.0, loudness=loud))
    pos = ch.poses.positions_m
    t = np.arange(pos.shape[0]) / FPS
    dev = np.linalg.norm(pos - NEUTRAL, axis=-1).max(axis=1)
    assert dev[(t > 21.0) & (t < 25.0)].max() > 0.01           # swaying while the music plays
    assert dev[t > 26.6].max() < 1e-4                          # standing in the silence
    assert [s.kind for s in ch.segments][-1] == "outro"


# ----------------------------------------------------------------------------- fallbacks and edge cases

def _untracked(song: MusicAnalysis) -> MusicAnalysis:
    """The same sound with no tracked beats (the trackers found none)."""
    from dataclasses import replace

    return replace(song, beats_s=np.zeros(0), downbeats_s=np.zeros(0))


def test_no_beats_with_tempo_uses_steady_grid(caplog):
    song = _untracked(make_analysis(np.arange(0.25, 20.0, 0.5), duration_s=20.0, tempo_bpm=120.0))
    with caplog.at_level(logging.WARNING, logger="robodance.choreography"):
        ch = run(song, no_beat="tempo")
    assert ch.beat_source == "tempo"
    assert np.allclose(np.diff(ch.beats_s), 0.5)
    assert np.allclose(ch.beats_s % 0.5, 0.25, atol=0.04)          # phased on the onsets
    assert ch.notes and any("steady grid" in n for n in ch.notes)
    assert any("steady grid" in r.getMessage() for r in caplog.records)
    assert sum(s.kind == "move" for s in ch.segments) > 3


def test_no_beats_and_a_tempo_the_music_does_not_keep_sways(caplog):
    """A tempo estimate but onsets that do not follow it (free time, a whale song): no routine on a
    made-up grid (session 11: Hungarian Dance No. 5, whose grid fit 1.16x chance, got a full dance)."""
    rng = np.random.default_rng(0)
    song = _untracked(make_analysis(np.sort(rng.uniform(0.2, 59.8, 500)), duration_s=60.0, tempo_bpm=120.0))
    with caplog.at_level(logging.WARNING, logger="robodance.choreography"):
        ch = run(song, no_beat="tempo")
    assert ch.beat_source == "none" and ch.beats_s.size == 0
    assert [s.kind for s in ch.segments] == ["hold"]
    assert any("no steady beat" in n and "better than chance" in n for n in ch.notes)


def test_a_song_without_beats_sways_by_default():
    """analyze says there is no beat, so play makes none up: the default is the idle sway, even where
    a steady grid would fit (session 11)."""
    song = _untracked(make_analysis(np.arange(0.25, 20.0, 0.5), duration_s=20.0, tempo_bpm=120.0))
    ch = run(song)
    assert ch.beat_source == "none" and [s.kind for s in ch.segments] == ["hold"]


def test_the_steady_grid_keeps_its_bars_across_a_quiet_gap():
    """9 beats (not whole bars) dropped in a quiet passage: the bars after it still start on the
    accented beats (they were counted after the drop and shifted by a beat: review)."""
    beats = np.arange(0.25, 40.0, 0.5)
    quiet = lambda t: np.where((t > 10.1) & (t < 14.4), 1e-4, 1.0)      # noqa: E731
    song = _untracked(make_analysis(beats, duration_s=40.0, tempo_bpm=120.0, downbeats_s=beats[::4], loudness=quiet))
    ch = run(song, no_beat="tempo")
    assert ch.beat_source == "tempo" and not np.any((ch.beats_s > 10.6) & (ch.beats_s < 14.0))
    on_accent = np.abs((ch.downbeats_s - 0.25) / 2.0 - np.round((ch.downbeats_s - 0.25) / 2.0)) < 0.02
    assert on_accent.all(), ch.downbeats_s[~on_accent]


def test_the_steady_grid_has_no_beats_in_silence():
    """The steady-grid fallback drops its beats where the song is silent, as the trackers do."""
    quiet = lambda t: np.where((t > 8.0) & (t < 13.0), 1e-4, 1.0)      # noqa: E731 - 80 dB down
    song = _untracked(make_analysis(np.arange(0.25, 30.0, 0.5), duration_s=30.0, tempo_bpm=120.0, loudness=quiet))
    ch = run(song, no_beat="tempo")
    assert ch.beat_source == "tempo"
    assert not np.any((ch.beats_s > 8.6) & (ch.beats_s < 12.4))
    assert np.sum(ch.beats_s < 8.0) >= 14 and np.sum(ch.beats_s > 13.0) >= 30


def test_no_beats_no_tempo_sways_gently(caplog):
    song = make_analysis(np.zeros(0), duration_s=8.0, tempo_bpm=float("nan"), downbeats_s=np.zeros(0))
    with caplog.at_level(logging.WARNING, logger="robodance.choreography"):
        ch = run(song)
    assert ch.beat_source == "none" and ch.beats_s.size == 0
    assert [s.kind for s in ch.segments] == ["hold"]
    assert any("sway" in r.getMessage() for r in caplog.records)
    pos = ch.poses.positions_m
    dev = np.linalg.norm(pos - NEUTRAL, axis=-1)
    assert 0.01 < dev.max() < 0.1                      # moves, but only gently
    assert np.allclose(pos[:, index("l_ankle")], NEUTRAL[index("l_ankle")])   # feet stay planted
    assert np.allclose(bone_lengths(pos), bone_lengths(NEUTRAL[None]), atol=1e-4)  # end fades blend linearly


@pytest.mark.parametrize("duration_s,beats", [(0.8, [0.2, 0.7]), (0.3, []), (1.5, [0.1, 0.6, 1.1]), (0.05, [])])
def test_very_short_song(duration_s, beats):
    song = make_analysis(np.asarray(beats, dtype=float), duration_s=duration_s, tempo_bpm=120.0)
    ch = run(song)
    pos = ch.poses.positions_m
    assert pos.shape == (max(1, math.ceil(duration_s * FPS)), N_JOINTS, 3)
    assert np.isfinite(pos).all()
    assert np.allclose(pos[0], NEUTRAL, atol=1e-5) and np.allclose(pos[-1], NEUTRAL, atol=1e-5)


def test_garbage_beats_are_cleaned():
    beats = np.array([3.0, 1.0, np.nan, 2.0, 2.0, 4.0, 50.0, 5.0, 6.0])
    song = make_analysis(beats, duration_s=8.0, downbeats_s=np.array([1.0, 5.0]))
    ch = run(song)
    assert np.array_equal(ch.beats_s, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert any("dropped" in n for n in ch.notes)


def test_bad_inputs_raise_clear_errors():
    song = steady_song(5.0)
    with pytest.raises(InputError, match="fps"):
        run(song, fps=0.0)
    with pytest.raises(InputError, match="seed"):
        run(song, seed=-1)
    assert run(song, seed=np.int64(3), fps=np.int64(30)).poses.fps == 30.0
    with pytest.raises(InputError, match="empty"):
        run(song, [])
    bad = make_move("bad", seed=0)
    bad = Move(name="bad", energy=2, tempo_bpm=120.0, n_beats=4, fps=60.0, positions_m=bad.positions_m[:50])
    with pytest.raises(MotionError, match="frames"):
        run(song, [bad])
    with pytest.raises(InputError, match="planned"):
        ChoreographyOptions(method="alignment")
    with pytest.raises(InputError, match="seam"):
        ChoreographyOptions(seam="afoa")
    with pytest.raises(InputError, match="duration"):
        run(make_analysis(np.zeros(0), duration_s=0.0))


def test_default_neutral_pose_is_a_pose():
    from robodance.choreography import default_neutral_pose
    lib = make_library()
    pose = default_neutral_pose(lib)
    assert pose.shape == (N_JOINTS, 3) and pose.dtype == np.float32 and np.isfinite(pose).all()
    ch = choreograph(steady_song(5.0), lib, seed=0, fps=FPS)
    assert np.allclose(ch.poses.positions_m[0], pose, atol=1e-5)


# ----------------------------------------------------------------------------- building blocks

def test_beat_grid_downbeats_snap_and_fill():
    beats = np.arange(0.0, 20.0, 0.5)            # 40 beats
    # downbeats slightly off, one missing in the middle (beat 12), given only up to beat 20
    down = np.array([0.01, 2.0, 3.98, 8.0, 10.02])
    g = beat_grid(make_analysis(beats, duration_s=20.0, downbeats_s=down))
    assert list(g.downbeat_index) == [0, 4, 8, 12, 16, 20, 24, 28, 32, 36]
    # no downbeats: the phase with the strongest onsets (accent on beats 1, 5, 9, ...)
    song = make_analysis(beats, duration_s=20.0, downbeats_s=beats[1::4])
    song = MusicAnalysis(**{**song.__dict__, "downbeats_s": np.zeros(0)})
    g2 = beat_grid(song)
    assert list(g2.downbeat_index[:3]) == [1, 5, 9]


def test_energy_levels_per_song():
    song = steady_song(20.0, loudness=lambda t: 0.2 + 0.8 * (t / 20.0))
    fe = frame_energy(song)
    e = span_energy(fe, frame_rate_hz=song.frame_rate_hz, starts_s=song.beats_s[:-1], ends_s=song.beats_s[1:])
    scale = energy_scale(e)
    lv = scale.levels(e)
    thirds = [part.mean() for part in np.array_split(lv, 3)]
    assert lv[0] == 1 and lv[-1] == 3 and thirds[0] < thirds[1] < thirds[2]
    assert set(lv) == {1, 2, 3}
    flat = energy_scale(np.full(30, 0.7))
    assert flat.flat and set(flat.levels(np.linspace(0, 2, 5))) == {2}


def test_monotone_cubic_matches_pchip_and_hits_knots():
    from scipy.interpolate import PchipInterpolator
    rng = np.random.default_rng(0)
    xk = np.cumsum(rng.uniform(0.2, 1.0, 12))
    yk = np.cumsum(rng.uniform(0.0, 1.0, 12))
    x = np.linspace(xk[0], xk[-1], 500)
    ours = monotone_cubic(x, xk, yk)
    assert np.allclose(ours, PchipInterpolator(xk, yk)(x), atol=1e-9)
    assert np.allclose(monotone_cubic(xk, xk, yk), yk)
    assert np.all(np.diff(ours) >= -1e-12)


def test_move_time_knots_map_move_beats_to_music_beats():
    beats = np.array([0.0, 0.5, 1.1, 1.6, 2.3, 2.9, 3.4, 4.0, 4.7])
    t, tau = move_time_knots(beats, start_beat=1, beat_ratio=2.0, n_move_beats=3, move_beat_period_s=0.4)
    assert np.allclose(t, beats[1:8]) and np.allclose(tau, np.arange(7) * 0.2)
    t, tau = move_time_knots(beats, start_beat=0, beat_ratio=0.5, n_move_beats=4, move_beat_period_s=0.25)
    assert np.allclose(t, [0.0, 0.25, 0.5, 0.8, 1.1]) and np.allclose(tau, np.arange(5) * 0.25)


def test_sample_move_hits_frames_and_interpolates():
    m = make_move("a", seed=0)
    idx = np.array([0, 7, 30, m.positions_m.shape[0] - 1])
    assert np.allclose(sample_move(m, idx / m.fps), m.positions_m[idx])
    mid = sample_move(m, np.array([7.5 / m.fps]))[0]
    assert np.allclose(mid, 0.5 * (m.positions_m[7] + m.positions_m[8]), atol=1e-6)


def test_idle_sway_is_rigid_and_upright_on_beats():
    grid = np.arange(0.0, 5.0, 0.5)
    t = np.linspace(0, 4.5, 200)
    pos = idle_sway(NEUTRAL, t, grid_s=grid, amplitude_rad=0.1)
    assert np.allclose(bone_lengths(pos), bone_lengths(NEUTRAL[None]), atol=1e-6)
    on_beats = idle_sway(NEUTRAL, grid, grid_s=grid, amplitude_rad=0.1)
    assert np.allclose(on_beats, NEUTRAL, atol=1e-5)


# ----------------------------------------------------------------------------- integration

def test_with_the_builtin_library_if_available():
    library = pytest.importorskip("robodance.motion.library", reason="motion library not written yet")
    lib = library.load_library()
    song = drifting_song(30.0)
    a = choreograph(song, lib, seed=0, fps=FPS)
    b = choreograph(song, lib, seed=1, fps=FPS)
    assert np.isfinite(a.poses.positions_m).all()
    assert sum(s.kind == "move" for s in a.segments) > 5
    assert np.linalg.norm(a.poses.positions_m - b.poses.positions_m, axis=-1).mean() > 0.005


def test_no_beat_sway_option_skips_the_tempo_grid():
    song = make_analysis(np.zeros(0), duration_s=6.0, tempo_bpm=120.0, downbeats_s=np.zeros(0))
    ch = run(song, no_beat="sway")
    assert ch.beat_source == "none" and [s.kind for s in ch.segments] == ["hold"]
    with pytest.raises(InputError, match="no_beat"):
        ChoreographyOptions(no_beat="dance")


# ----------------------------------------------------------------------------- properties

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_LIB = make_library()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(duration_s=st.floats(0.05, 12.0), bpm=st.floats(40.0, 220.0), jitter=st.floats(0.0, 0.3),
       first_s=st.floats(0.0, 2.0), fps=st.sampled_from([24.0, 30.0, 50.0, 60.0]), seed=st.integers(0, 2**31),
       bpb=st.sampled_from([2, 3, 4, 5, 6]), align=st.booleans(), seam=st.sampled_from(["blend", "none", "srm"]))
def test_invariants_on_random_beat_grids(duration_s, bpm, jitter, first_s, fps, seed, bpb, align, seam):
    rng = np.random.default_rng(seed)
    period = 60.0 / bpm
    steps = period * (1.0 + jitter * rng.uniform(-1, 1, size=int(duration_s / period * 2) + 2))
    beats = first_s + np.concatenate(([0.0], np.cumsum(steps)))
    beats = beats[beats < duration_s]
    song = make_analysis(beats, duration_s=duration_s, tempo_bpm=bpm, beats_per_bar=bpb)
    ch = run(song, _LIB, seed=seed, fps=fps, beat_align=align, seam=seam)
    pos = ch.poses.positions_m
    assert pos.shape == (max(1, math.ceil(duration_s * fps - 1e-9)), N_JOINTS, 3) and np.isfinite(pos).all()
    assert ch.segments[0].start_s == 0.0
    assert all(b.start_s == pytest.approx(a.end_s) for a, b in zip(ch.segments[:-1], ch.segments[1:]))
    assert ch.segments[-1].end_s >= (pos.shape[0] - 1) / fps - 1e-9
    names = [s.move_name for s in ch.segments if s.kind == "move"]
    assert all(a != b for a, b in zip(names[:-1], names[1:])) or len(_LIB) == 1
    if align:
        for s in ch.segments:
            if s.kind == "move":
                assert s.start_s == ch.beats_s[s.start_beat] and s.end_s == ch.beats_s[s.end_beat]
                assert 1 / 1.5 - 1e-9 <= s.time_warp <= 1.5 + 1e-9
    if seam in ("blend", "srm") or ch.segments[0].kind in ("intro", "hold"):
        assert np.allclose(pos[0], NEUTRAL, atol=2e-2 if seam == "none" else 1e-5)


def test_segments_are_plain_json_data():
    import dataclasses
    import json
    ch = run(drifting_song(12.0))
    text = json.dumps([dataclasses.asdict(s) for s in ch.segments])
    assert "move_name" in text


def test_redraws_say_each_warning_once(caplog):
    """make_dance draws the choreography again for a narrow dance: the song's warnings (no beats:
    a steady grid) were printed once per draw, 4-5 times."""
    import logging

    from robodance.pipeline import _each_warning_once

    grid_log = logging.getLogger("robodance.choreography.grid")
    with caplog.at_level(logging.WARNING), _each_warning_once("robodance.choreography.grid"):
        for _ in range(3):
            grid_log.warning("the song has fewer than 2 beats")
        grid_log.warning("another")
    grid_log.warning("the song has fewer than 2 beats")          # after: not filtered any more
    said = [r.getMessage() for r in caplog.records if r.name == "robodance.choreography.grid"]
    assert said == ["the song has fewer than 2 beats", "another", "the song has fewer than 2 beats"]
