"""The ramp to the first pose (and to the sit pose): one plan for the simulation and the robot.

A minimum-jerk curve from where the joints are to the target, slow enough that its peaks
(1.875 d / T in speed and 5.77 d / T^2 in acceleration for a joint moving d) stay inside
90 % of every joint's limits and that the joint moving furthest averages at most the
profile's ``ramp_speed_rad_s``. A ramp the safety clamp had to slew would lag, then
overshoot its target when the curve brakes (a 2 rad/s ramp overshot the OP3's knees by
19 deg, session 3). The simulation ramps from its stand pose with it, live from the
present pose it reads, so ``check`` validates the ramp the robot will make.
"""

from __future__ import annotations

import math

import numpy as np

from robodance.robot.safety import JointLimits

#: Shortest ramp, seconds.
MIN_RAMP_S = 0.5


def min_jerk(s: np.ndarray | float) -> np.ndarray:
    """The minimum-jerk blend 10 s^3 - 15 s^4 + 6 s^5 of s clipped to [0, 1]."""
    s = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def ramp_duration_s(start_rad: np.ndarray, target_rad: np.ndarray, limits: JointLimits,
                    mean_speed_rad_s: float) -> float:
    """Seconds of the ramp from ``start_rad`` to ``target_rad`` ((n,) rad)."""
    d = np.abs(np.asarray(target_rad, dtype=np.float64) - np.asarray(start_rad, dtype=np.float64))
    dist = float(np.max(d, initial=0.0))
    return max(MIN_RAMP_S, dist / mean_speed_rad_s,
               float(np.max(1.875 * d / (0.9 * limits.max_velocity_rad_s), initial=0.0)),
               float(np.max(np.sqrt(5.7735 * d / (0.9 * limits.max_acceleration_rad_s2)), initial=0.0)))


def ramp_goals(start_rad: np.ndarray, target_rad: np.ndarray, n_steps: int) -> np.ndarray:
    """(n_steps, n) goals of the ramp's control ticks 1..n_steps (the last is the target)."""
    start = np.asarray(start_rad, dtype=np.float64)
    target = np.asarray(target_rad, dtype=np.float64)
    s = min_jerk(np.arange(1, n_steps + 1) / max(n_steps, 1))
    return start + np.outer(s, target - start)


def ramp_steps(duration_s: float, rate_hz: float) -> int:
    """Control ticks of a ramp of ``duration_s`` at ``rate_hz``."""
    return int(math.ceil(duration_s * rate_hz - 1e-9))
