"""Clocks shared by the stream loop, the SDK port handlers and the emulator.

``MonotonicClock`` is the real thing. ``VirtualClock`` is for tests: time moves only
when someone waits (``sleep_until``/``advance``), so the SDKs' busy-wait timeouts
(about 34 ms per missing reply, servo-buses.md §5.3) cost no real time and every
run is deterministic.
"""

from __future__ import annotations

import time


class MonotonicClock:
    virtual = False

    def now_s(self) -> float:
        return time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        """Sleep until ``now_s() >= t_s``: coarse sleep, then a short spin for the last 0.6 ms."""
        while True:
            left = t_s - time.monotonic()
            if left <= 0:
                return
            if left > 0.0012:
                time.sleep(left - 0.0006)
            # else spin

    def idle(self, dt_s: float) -> None:
        """Called by a reader that found nothing to read (real time passes anyway)."""


class VirtualClock:
    """Deterministic clock: starts at ``start_s`` and moves only when told to."""

    virtual = True

    def __init__(self, start_s: float = 0.0) -> None:
        self._t = float(start_s)

    def now_s(self) -> float:
        return self._t

    def advance(self, dt_s: float) -> None:
        if dt_s > 0:
            self._t += dt_s

    def sleep_until(self, t_s: float) -> None:
        if t_s > self._t:
            self._t = t_s

    def idle(self, dt_s: float) -> None:
        """A poll that found no data: let ``dt_s`` of virtual time pass."""
        self.advance(dt_s)
