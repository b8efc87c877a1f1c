"""Compiled (numba) fast path of :func:`robodance.robot.safety.safe_command`.

The streaming case of the clamp (every goal in range and reachable within the limits) is
decided once per control tick. After the loop's 10 ms sleep the caches are cold and the
numpy formulation of this test costs about 70-170 us (a dozen numpy calls); this one
compiled call does the same arithmetic in about 15 us (benchmarks/bench_stream.py).
safety.py uses it when numba loads and falls back to numpy otherwise; a hypothesis test
checks that both decide exactly as the full path (tests/test_safety.py).
"""

from __future__ import annotations

import math

from numba import njit


@njit("int64(float64[:], float64[:], float64[:], float64[:], float64[:], float64, float64[:], float64[:], "
      "float64[:], float64, float64[:])", cache=True, nogil=True)
def fast_pass(goal, prev, prev_v, lo, hi, inv_dt, vmax_tol, adt_tol, inv_2a, half_dt, v_out):
    """1 if every goal passes unchanged (v_out = the command velocity), 0 if the full path must
    decide, -1 if the previous command or velocity is not finite. The test per joint is the
    numpy fast path's: the goal in range, |v| <= vmax, |v - v_prev| <= amax dt, and room to brake before the
    edge it is heading to, v**2/(2 amax) + |v| dt/2 <= distance (NaN fails every comparison)."""
    n = goal.shape[0]
    for i in range(n):
        if not (math.isfinite(prev[i]) and math.isfinite(prev_v[i])):
            return -1
    for i in range(n):
        g = goal[i]
        v = (g - prev[i]) * inv_dt
        v_out[i] = v
        av = abs(v)
        room = hi[i] - g if v >= 0 else g - lo[i]
        if not (lo[i] <= g <= hi[i] and av <= vmax_tol[i] and abs(v - prev_v[i]) <= adt_tol[i]
                and av * (av * inv_2a[i] + half_dt) <= room):
            return 0
    return 1
