"""The live motion clock: one period per tick, phase-locked to an uneven song clock."""

from __future__ import annotations

import numpy as np
import pytest

from robodance.hardware.motion_clock import MotionClock

DT = 0.01


def run(song, periods=None):
    mc = MotionClock(DT)
    periods = periods if periods is not None else [1] * len(song)
    return mc, np.array([mc.step(float(s), p) for s, p in zip(song, periods)])


def test_a_jittery_song_clock_gives_even_steps_that_stay_on_the_song():
    rng = np.random.default_rng(1)
    exact = np.arange(3000) * DT
    song = np.maximum.accumulate(exact + np.abs(rng.normal(0.0, 0.002, exact.size)))   # late readings
    mc, t = run(song)
    steps = np.diff(t[1:])
    assert np.all(np.abs(steps - DT) <= 0.01 * DT + 1e-12)           # rate within 1 %
    raw = np.diff(song)
    assert np.abs(raw - DT).max() > 0.3 * DT                           # the song clock itself is uneven
    assert np.abs(song - t)[100:].max() < 0.008                        # and the motion stays on it
    assert abs(np.mean((song - t)[500:])) < 2e-4                     # on the readings' mean, not lagging it
    assert mc.resyncs == 0


def test_a_drifting_song_clock_is_followed():
    song = np.arange(6000) * DT * 1.004                                 # a sound card 0.4 % fast
    mc, t = run(song)
    # a first-order loop: the steady error is the drift times the loop's time constant (2 ms)
    assert np.abs(song - t)[1500:].max() < 0.004 * mc.time_constant_s * 1.05


def test_a_song_jump_ahead_is_followed_after_three_ticks_and_one_late_reading_is_not():
    song = np.arange(400) * DT
    song[200:] += 0.05
    mc, t = run(song)
    assert t[201] < song[201] - 0.04 and t[202] == song[202]       # the third tick far ahead
    assert mc.resyncs == 1
    glitch = np.arange(400) * DT
    glitch[200] += 0.05
    mc, t = run(glitch)
    assert mc.resyncs == 0 and np.all(np.abs(np.diff(t[1:]) - DT) <= 0.01 * DT + 1e-12)


def test_a_stopped_song_is_held_without_sawtooth_and_restarted_on():
    song = np.arange(300) * DT
    song[100:150] = song[100]                                           # the sound device stalls 0.5 s
    song[150:] = song[100] + np.arange(150) * DT                        # and resumes
    mc, t = run(song)
    assert np.all(np.diff(t) >= 0)                                      # never steps back while stopped
    assert t[100:150].max() <= song[100] + mc.resync_s + 1e-12
    assert np.abs(t - song)[155:].max() < 1e-9                          # back on the song


def test_output_latency_missed_deadlines_and_bad_input():
    song = np.concatenate([np.zeros(5), np.arange(1, 100) * DT])       # the device starts late
    _, t = run(song)
    assert np.all(t[:5] == 0.0) and t[5] == song[5]
    _, t = run(np.array([0.0, 0.01, 0.04]), periods=[1, 1, 3])          # two deadlines skipped
    assert t[2] == pytest.approx(0.04, abs=1e-4)
    with pytest.raises(ValueError):
        MotionClock(DT).step(float("nan"))
    with pytest.raises(ValueError):
        MotionClock(0.0)


def test_a_pre_roll_runs_freely_until_the_song_moves_then_locks_on():
    mc = MotionClock(DT, start_s=-0.05)
    song = np.concatenate([np.zeros(8), np.arange(1, 600) * DT + 0.004])     # starts (late) at tick 8
    t = np.array([mc.step(float(s)) for s in song])
    assert np.allclose(t[:9], -0.05 + np.arange(9) * DT)                     # one period per tick
    assert np.all(np.abs(np.diff(t) - DT) <= 0.01 * DT + 1e-12)             # no step at the lock
    assert np.abs(t - song)[400:].max() < 1e-3 and mc.resyncs == 0


def test_a_sound_device_slower_than_the_pre_roll_is_waited_for_never_stepped_back_from():
    """The device's output latency (80 ms) outlasts the pre-roll (60 ms): the clock runs on,
    then holds until the song catches up, and goes on with it."""
    mc = MotionClock(DT, start_s=-0.06)
    song = np.concatenate([np.zeros(14), np.arange(1, 300) * DT])
    t = np.array([mc.step(float(s)) for s in song])
    assert np.all(np.diff(t) >= 0)
    assert np.abs(t - song)[40:].max() < 1e-9
