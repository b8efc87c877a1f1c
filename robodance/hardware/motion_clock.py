"""The time a live dance is sampled at: one control period per tick, phase-locked to the song.

Sampling the trajectory at the raw song position of each tick passes the song clock's
unevenness straight into the commands: the song position is read a little early or late
on each tick (scheduling jitter, an audio callback's block), and a dance planned near its
joint limits then asks for more than the limits between two ticks (at 5 rad/s a 0.3 ms
unevenness is 1.5 mrad, most of what the acceleration limit allows in a 10 ms tick), so
the safety clamp slews and the robot falls behind. The motion clock instead advances by
exactly one period per tick, at a rate pulled gently onto the song clock: the error to
the song is low-passed and corrects the rate by at most ``max_rate_error`` (a
phase-locked loop). The commands are then the planned samples, stretched by at most
that fraction, which the planning headroom covers (``robodance.robot.limits``
``STREAM_HEADROOM``), and the motion still stays on the music over a whole song.

The song clock's failures are not slewed away over seconds. A song ahead by more than
``resync_s`` on ``resync_ticks`` ticks in a row (a skip; one late reading alone does not
count) is jumped to. A song that falls behind by more than ``resync_s`` has stopped (a
stalled sound device): the clock holds where it is until the song catches up, then goes
on with it; it never steps back. The safety clamp takes each jump (and stops the dance if it is too big).

The same idea as the "media clock recovery" of audio/video players (e.g. GStreamer's
clock slaving: skew estimation plus a bounded rate correction); written here for one
number per tick.
"""

from __future__ import annotations

import math


class MotionClock:
    """Motion time per control tick, locked to a song clock.

    period_s: control period (s). max_rate_error: the largest rate correction (fraction).
    time_constant_s: how fast an error is corrected (loop time constant, s). filter_s:
    low-pass of the measured error (s), so one uneven reading barely moves the rate.
    resync_s / resync_ticks: the song ahead by more than resync_s on resync_ticks ticks in
    a row is a jump (followed at once); behind by more than resync_s, a stop (held).
    start_s: None: until the song clock first moves (a sound device's output latency) the
    clock follows it (holds). A time: the clock runs freely from there, one period per
    tick, until the song moves, then locks on (a pre-roll: the robot starts moving before
    the music, since its poses are commanded ahead of it).
    """

    def __init__(self, period_s: float, *, max_rate_error: float = 0.01, time_constant_s: float = 0.5,
                 filter_s: float = 0.1, resync_s: float = 0.03, resync_ticks: int = 3,
                 start_s: float | None = None) -> None:
        if not (period_s > 0 and 0 <= max_rate_error < 0.5 and time_constant_s > 0 and filter_s > 0
                and resync_s > 0 and resync_ticks >= 1 and (start_s is None or math.isfinite(start_s))):
            raise ValueError("period_s, time_constant_s, filter_s and resync_s must be > 0, "
                             "max_rate_error in [0, 0.5), start_s finite")
        self.period_s = float(period_s)
        self.max_rate_error = float(max_rate_error)
        self.time_constant_s = float(time_constant_s)
        self.filter_s = float(filter_s)
        self.resync_s = float(resync_s)
        self.resync_ticks = int(resync_ticks)
        self._far = 0                        # ticks in a row with |error| > resync_s
        self.t: float | None = None          # motion time of the last tick
        self._start = start_s
        self._song0: float | None = None
        self._moving = False
        self._held = False                   # the clock holds for a stopped song
        self._err = 0.0                      # low-passed (song - motion), s
        self.resyncs = 0
        self.max_abs_error_s = 0.0           # largest |song - motion| after the song started (holds too; not jumps)

    def stats(self) -> dict:
        """For the run log: the largest |song - motion| (s) and the number of jumps onto the song."""
        return {"max_error_s": self.max_abs_error_s, "resyncs": self.resyncs}

    @property
    def rate(self) -> float:
        """The current rate (motion seconds per period / period)."""
        corr = self._err / self.time_constant_s
        return 1.0 + max(-self.max_rate_error, min(self.max_rate_error, corr))

    def step(self, song_s: float, periods: int = 1) -> float:
        """The motion time for this tick, given the song position read on it and the number of
        control periods since the last tick (more than 1 after missed deadlines)."""
        if not math.isfinite(song_s):
            raise ValueError(f"song position must be finite, got {song_s!r}")
        if self._song0 is None:
            self._song0 = song_s
        n = max(1, int(periods))
        if not self._moving:
            if self._start is None:
                # until the song clock first moves (a sound device's output latency), follow it
                self.t = song_s
                self._moving = song_s > self._song0
                return self.t
            # pre-roll: run freely until the song moves, then lock on from where the clock is
            if self.t is None:
                self.t = self._start
                return self.t
            if song_s <= self._song0:
                self.t += n * self.period_s
                return self.t
            self._moving = True
        if self._held:
            if song_s <= self.t:
                self.max_abs_error_s = max(self.max_abs_error_s, self.t - song_s)
                return self.t                    # the song stopped: hold until it catches up
            self.t, self._err, self._held = song_s, 0.0, False    # then go on with it
            self.resyncs += 1
            return self.t
        t_prev = self.t
        self.t += n * self.period_s * self.rate
        err = song_s - self.t
        if err < -self.resync_s:
            # the song fell behind (it stopped, or a sound device's output latency outlasted the
            # pre-roll): hold where the clock is, never stepping back, until the song catches up
            self.t, self._held = t_prev, True
            self.max_abs_error_s = max(self.max_abs_error_s, self.t - song_s)
            return self.t
        self._far = self._far + 1 if err > self.resync_s else 0
        if self._far >= self.resync_ticks:
            self.t, self._err, self._far = song_s, 0.0, 0        # the song jumped ahead: follow it
            self.resyncs += 1
            return self.t
        if not self._far:                    # a reading far off is either a glitch or a jump: not filtered
            self.max_abs_error_s = max(self.max_abs_error_s, abs(err))
            self._err += (err - self._err) * min(1.0, n * self.period_s / self.filter_s)
        return self.t
