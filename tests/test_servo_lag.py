"""The servo lag measured from a run log (commanded vs present positions)."""

from __future__ import annotations

import numpy as np
import pytest

from robodance.hardware.servo_lag import servo_lag_s

RATE = 100.0


def _dance(n_t=1200, n=6, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n_t) / RATE
    f = rng.uniform(0.3, 2.0, (4, n))
    ph = rng.uniform(0, 2 * np.pi, (4, n))
    return t, (0.2 * np.sin(2 * np.pi * f[None] * t[:, None, None] + ph[None])).sum(axis=1)


@pytest.mark.parametrize("lag_s", [0.0, 0.023, 0.055, 0.09])
def test_a_known_lag_is_found_to_a_fraction_of_a_tick(lag_s):
    t, cmd = _dance()
    # present on tick k: the position just after command k-1, trailing the commands by lag_s
    delay = 1.0 / RATE + lag_s
    present = np.stack([np.interp(t - delay, t, cmd[:, j]) for j in range(cmd.shape[1])], axis=1)
    med, per = servo_lag_s(cmd, present, rate_hz=RATE)
    assert med == pytest.approx(lag_s, abs=0.003)
    assert len(per) == cmd.shape[1]


def test_still_or_short_runs_give_no_figure_and_bad_shapes_are_refused():
    t, cmd = _dance()
    still = np.zeros_like(cmd)
    assert servo_lag_s(still, still, rate_hz=RATE) == (None, {})
    assert servo_lag_s(cmd[:100], cmd[:100], rate_hz=RATE) == (None, {})
    noise = np.random.default_rng(3).normal(0, 0.1, cmd.shape)              # present unrelated to commands
    assert servo_lag_s(cmd, noise, rate_hz=RATE)[0] is None
    gaps = cmd.copy()
    gaps[::50] = np.nan                                                       # missed readings are skipped
    assert servo_lag_s(cmd, np.vstack([cmd[:1], gaps[:-1]]), rate_hz=RATE)[0] == pytest.approx(0.0, abs=0.003)
    with pytest.raises(ValueError):
        servo_lag_s(cmd, cmd[:, :3], rate_hz=RATE)
