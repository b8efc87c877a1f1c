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

    def sleep_until(self, t_s: float, *, precise: bool = True) -> None:
        """Sleep until ``now_s() >= t_s``: coarse sleep, then (``precise``) a short spin for the
        last 0.6 ms; ``precise=False`` only sleeps (may wake a little late, costs no CPU)."""
        if not precise:
            left = t_s - time.monotonic()
            if left > 0:
                time.sleep(left)
            return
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

    def sleep_until(self, t_s: float, *, precise: bool = True) -> None:
        if t_s > self._t:
            self._t = t_s

    def idle(self, dt_s: float) -> None:
        """A poll that found no data: let ``dt_s`` of virtual time pass."""
        self.advance(dt_s)


class realtime_priority:
    """Context manager: run the calling thread under SCHED_FIFO ``priority`` (Linux), best effort.

    A control loop that sleeps most of each period is woken late when the CPU is busy with
    other processes: the scheduler lets the running task finish its slice (several ms), which
    is what the loop's p99 period jitter is made of on a shared machine. A real-time policy
    makes the wake-up preempt ordinary tasks at once (what ros2_control's realtime_tools and
    ``chrt -f`` do). Needs root or an rtprio limit (``/etc/security/limits.conf``:
    ``@dialout - rtprio 50``); without it nothing changes and ``active`` stays False.
    The previous policy is restored on exit. Linux keeps 5 % of each second for ordinary tasks
    (sched_rt_runtime_us), so a runaway loop cannot lock the machine.
    """

    def __init__(self, priority: int = 50, *, enabled: bool = True) -> None:
        self.priority = int(priority)
        self.enabled = enabled
        self.active = False
        self.reason = ""
        self._old = None

    def __enter__(self) -> "realtime_priority":
        import os

        if not self.enabled:
            self.reason = "disabled"
            return self
        if not hasattr(os, "sched_setscheduler"):
            self.reason = "no SCHED_FIFO on this platform"
            return self
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
        except (OSError, AttributeError) as e:
            self.reason = f"no permission for real-time scheduling ({e.__class__.__name__}: {e})"
            return self
        self._old, self.active = old, True
        return self

    def __exit__(self, *exc) -> None:
        import os

        if self.active and self._old is not None:
            try:
                os.sched_setscheduler(0, self._old[0], self._old[1])
            except OSError:
                pass
            self.active = False
