"""Every built-in move, retargeted and limited on every built-in robot: safe, on the beat,
feet flat, legs near the stand pose, arms moving."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robodance.robot.limits import enforce_limits, joint_groups_range
from robodance.robot.profile import builtin_profiles, load_profile
from robodance.robot.retarget import retarget
from robodance.types import PoseSequence

library = pytest.importorskip("robodance.motion.library")


@pytest.mark.parametrize("robot", builtin_profiles())
def test_library_moves_retarget_and_limit_safely(robot):
    prof = load_profile(robot)
    lo = np.array([j.min_rad for j in prof.joints]) + math.radians(5) - 1e-9
    hi = np.array([j.max_rad for j in prof.joints]) - math.radians(5) + 1e-9
    vmax = np.array([j.max_velocity_rad_s for j in prof.joints])
    amax = np.array([j.max_acceleration_rad_s2 for j in prof.joints])
    stand = np.array(prof.stand_pose_rad)
    legs = [i for i, j in enumerate(prof.joints) if j.group == "legs"]
    ix = prof.joint_names.index
    arm_sweep = []
    for move in library.load_library():
        raw = retarget(PoseSequence(move.positions_m, move.fps), prof)
        assert np.all(np.isfinite(raw.positions_rad)), move.name
        # legs stay within the stable band around the stand pose (no copied human legs)
        assert np.abs(raw.positions_rad[:, legs] - stand[legs]).max() < 0.45, move.name
        beats = np.arange(move.n_beats + 1) * move.beat_period_s
        out, rep = enforce_limits(raw, prof, beats_s=beats, rate_hz=100.0)
        q = out.positions_rad
        assert np.all(q >= lo) and np.all(q <= hi), move.name
        assert np.all(np.abs(np.diff(q, axis=0)) * 100.0 <= vmax * (1 + 1e-9)), move.name
        assert np.all(np.abs(np.diff(q, n=2, axis=0)) * 1e4 <= amax * (1 + 1e-9)), move.name
        assert rep.max_lag_s == 0.0, move.name
        for s in ("l", "r"):     # flat feet survive the limits exactly
            err = q[:, ix(f"{s}_ank_pitch")] - q[:, ix(f"{s}_hip_pitch")] - q[:, ix(f"{s}_knee")]
            assert np.abs(err).max() < 1e-9, move.name
            assert np.abs(q[:, ix(f"{s}_ank_roll")] - q[:, ix(f"{s}_hip_roll")]).max() < 1e-9, move.name
        arm_sweep.append(joint_groups_range(out, prof)["arms"])
    assert np.mean(arm_sweep) > 0.15
