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
