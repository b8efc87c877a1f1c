"""Every bar should move: placements that hold a pose for a whole music bar are avoided."""

from __future__ import annotations

import numpy as np

from robodance.choreography.rule import STILL_TRAVEL_M, _stillest_bar_travel
from robodance.motion.pose import neutral_pose
from robodance.types import Move


def _move_with_hold(hold_beats: tuple[int, int]) -> Move:
    fps, n_beats, tempo = 60.0, 4, 120.0
    T = int(round(n_beats * 60 / tempo * fps)) + 1
    p = np.repeat(neutral_pose()[None], T, axis=0).copy()
    fpb = (T - 1) / n_beats
    t = np.arange(T) / fpb
    wave = 0.2 * np.sin(2 * np.pi * t)
    wave[(t >= hold_beats[0]) & (t <= hold_beats[1])] = 0.0
    p[:, 7, 2] += wave.astype(np.float32)  # l_wrist up and down, except during the hold
    return Move("holdy", 1, tempo, n_beats, fps, p, ("arms",))


def test_a_two_beat_hold_is_a_still_bar_only_at_half_speed_in_four_four():
    mv = _move_with_hold((1, 3))
    assert _stillest_bar_travel(mv, beat_ratio=1.0, beats_per_bar=4) > STILL_TRAVEL_M
    # at half speed the two held move beats fill a whole 4/4 bar
    assert _stillest_bar_travel(mv, beat_ratio=2.0, beats_per_bar=4) < STILL_TRAVEL_M


def test_a_moving_move_is_never_still():
    mv = _move_with_hold((5, 5))  # no hold inside the move
    for c in (0.5, 1.0, 2.0):
        for bpb in (3, 4):
            assert _stillest_bar_travel(mv, beat_ratio=c, beats_per_bar=bpb) > STILL_TRAVEL_M


def test_random_method_is_seeded_and_differs_from_rule():
    from robodance.choreography import ChoreographyOptions, choreograph
    from robodance.motion.library import load_library
    from robodance.types import MusicAnalysis

    F = 43 * 40
    beats = np.arange(0.5, 39.5, 0.5)
    an = MusicAnalysis(duration_s=40.0, sample_rate_hz=22050, tempo_bpm=120.0, beats_s=beats,
                       downbeats_s=beats[::4], beats_per_bar=4, frame_rate_hz=43.0,
                       onset_strength=np.abs(np.sin(np.arange(F) / 7.0)).astype(np.float32),
                       spectral_flux=np.ones(F, np.float32), rms=np.ones(F, np.float32),
                       mfcc=np.zeros((13, F), np.float32), mel=np.zeros((128, F), np.float32),
                       chroma=np.zeros((12, F), np.float32))
    lib = load_library()
    rnd = ChoreographyOptions(method="random")
    a = choreograph(an, lib, seed=4, fps=50.0, options=rnd)
    b = choreograph(an, lib, seed=4, fps=50.0, options=rnd)
    r = choreograph(an, lib, seed=4, fps=50.0)
    np.testing.assert_array_equal(a.poses.positions_m, b.poses.positions_m)
    names = lambda c: [s.move_name for s in c.segments if s.kind == "move"]  # noqa: E731
    assert names(a) != names(r)
