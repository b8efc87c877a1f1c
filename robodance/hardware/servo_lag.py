"""How far the servos trail their commands, measured from a live run's log.

A position servo follows its goal late (its controller needs an error to push), and a
dance commanded on the beat then lands after it. The profile's ``[bus] command_lead_ms``
commands each pose that far ahead; its built-in values come from the simulation
(benchmarks/bench_servo_lag.py). On a real robot the lag is what this measures, after a
run with ``--log``, and what the profile should carry.

Method: per joint, the shift that best lines up the present-position velocity with the
commanded velocity (normalised cross-correlation over the dance ticks, refined to a
fraction of a tick by a parabola through the peak). The positions collected on tick k
answer the request sent right after command k-1 was written, so a servo that follows with
no lag at all peaks at a shift of one tick: that tick is taken off. The median over the
joints that moved is the robot's lag.
"""

from __future__ import annotations

import numpy as np

#: A joint counts as moving when its commanded speed has at least this RMS (rad/s).
MIN_RMS_SPEED_RAD_S = 0.05
#: Longest lag searched for (s).
MAX_LAG_S = 0.25


def servo_lag_s(commanded_rad: np.ndarray, present_rad: np.ndarray, *, rate_hz: float,
                max_lag_s: float = MAX_LAG_S) -> tuple[float | None, dict[int, float]]:
    """(median lag s or None, {joint index: lag s}) from (T, n) commanded and present angles
    logged per tick at ``rate_hz``. None when no joint moved enough or the log is too short
    (under 2 s of ticks); ticks with a missing present reading (NaN) are skipped."""
    cmd = np.asarray(commanded_rad, dtype=np.float64)
    pre = np.asarray(present_rad, dtype=np.float64)
    if cmd.shape != pre.shape or cmd.ndim != 2:
        raise ValueError(f"commanded and present must be the same (T, n) shape, got {cmd.shape} and {pre.shape}")
    n_max = int(round(max_lag_s * rate_hz)) + 1
    if cmd.shape[0] < max(int(2 * rate_hz), 3 * n_max):
        return None, {}
    vc = np.diff(cmd, axis=0) * rate_hz
    vp = np.diff(pre, axis=0) * rate_hz
    lags: dict[int, float] = {}
    for j in range(cmd.shape[1]):
        a, b = vc[:, j], vp[:, j]
        ok = np.isfinite(a) & np.isfinite(b)
        if ok.mean() < 0.9 or np.sqrt(np.mean(a[ok] ** 2)) < MIN_RMS_SPEED_RAD_S:
            continue
        a, b = np.where(ok, a, 0.0), np.where(ok, b, 0.0)
        m = a.size - n_max
        corr = np.array([np.dot(a[:m], b[s:s + m]) / (np.linalg.norm(a[:m]) * np.linalg.norm(b[s:s + m]) + 1e-12)
                         for s in range(n_max)])
        k = int(np.argmax(corr))
        if corr[k] < 0.5:                      # present does not follow commanded: no lag to speak of
            continue
        frac = 0.0
        if 0 < k < n_max - 1:
            y0, y1, y2 = corr[k - 1], corr[k], corr[k + 1]
            den = y0 - 2.0 * y1 + y2
            frac = 0.5 * (y0 - y2) / den if den < 0 else 0.0
        lags[j] = max(0.0, (k + frac - 1.0) / rate_hz)
    if not lags:
        return None, {}
    return float(np.median(list(lags.values()))), lags
