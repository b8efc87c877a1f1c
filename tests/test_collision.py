"""Kinematic self-collision repair of the arms."""

from __future__ import annotations

import numpy as np
import pytest

from robodance.robot.collision import _Poser, avoid_self_collision
from robodance.robot.profile import builtin_profiles, load_profile
from robodance.types import JointTrajectory


def _traj(profile, q):
    return JointTrajectory(profile.joint_names, 50.0, np.asarray(q, dtype=np.float64))


def _crossing_arms(profile, T=100):
    """Both arms raised forward with the forearms folded in: the forearms meet (a clap gone too far)."""
    stand = np.array(profile.stand_pose_rad)
    target = stand.copy()
    ix = {n: i for i, n in enumerate(profile.joint_names)}
    for side, sgn in (("l", 1.0), ("r", -1.0)):
        target[ix[f"{side}_sho_pitch"]] = -1.2 * sgn
        target[ix[f"{side}_sho_roll"]] = 1.5 * sgn
        target[ix[f"{side}_el"]] = -1.2 * sgn
    s = np.sin(np.linspace(0, np.pi, T))[:, None]
    return stand + s * (target - stand)


@pytest.mark.parametrize("name", builtin_profiles())
def test_crossing_arms_are_pulled_apart(name):
    p = load_profile(name)
    q = _crossing_arms(p)
    poser = _Poser(p, 0.0)
    assert any(poser.arms_in_contact(row) for row in q), "fixture should collide"
    out, changes = avoid_self_collision(_traj(p, q), p)
    assert changes and all(c.kind == "collision_shrink" for c in changes)
    assert not any(poser.arms_in_contact(row) for row in out.positions_rad)
    # only arm joints change, and only toward the stand pose
    arms = [i for i, j in enumerate(p.joints) if j.group == "arms"]
    other = [i for i in range(p.n_joints) if i not in arms]
    np.testing.assert_array_equal(out.positions_rad[:, other], q[:, other])
    stand = np.array(p.stand_pose_rad)
    assert np.all(np.abs(out.positions_rad[:, arms] - stand[arms]) <= np.abs(q[:, arms] - stand[arms]) + 1e-12)


@pytest.mark.parametrize("name", builtin_profiles())
def test_clear_motion_is_untouched(name):
    p = load_profile(name)
    stand = np.array(p.stand_pose_rad)
    q = np.tile(stand, (50, 1))
    q[:, p.joint_names.index("head_pan")] += np.linspace(0, 0.5, 50)
    out, changes = avoid_self_collision(_traj(p, q), p)
    assert changes == ()
    np.testing.assert_array_equal(out.positions_rad, q)


def test_contact_frames_finds_the_touching_frames_only():
    from robodance.robot.collision import contact_frames

    p = load_profile("op3")
    q = _crossing_arms(p)
    hits = contact_frames(_traj(p, q), p, clearance_m=0.0, forearm_clearance_m=0.0)
    poser = _Poser(p, 0.0)
    expected = [t for t in range(len(q)) if poser.arms_in_contact(q[t])]
    assert hits.tolist() == expected and len(expected) > 0
    assert contact_frames(_traj(p, q), p, stride=3).tolist() == [t for t in range(0, len(q), 3)
                                                                  if _Poser(p, 0.004, 0.02).arms_in_contact(q[t])]
