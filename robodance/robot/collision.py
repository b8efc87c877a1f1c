"""Kinematic self-collision repair: keep the arms off each other and off the body.

Retargeting copies a human's arm directions; on a robot with other proportions the
hands of a clap, or an elbow swept across the hip, can meet. Before the limits
stage, every frame is posed kinematically in the robot's MJCF (``mj_kinematics`` +
``mj_collision``, no dynamics) with every geom's collision margin inflated by
``clearance_m``. Where an arm touches another part of the robot, that arm's joints are
pulled toward the stand pose, ``q = stand + alpha * (q - stand)``, with the largest
``alpha`` in [0, 1] (bisection) that clears the contact. ``alpha`` over time is then
eroded (a running minimum over ``hold_s``) and smoothed, so the correction fades in and
out instead of snapping. The stand pose must itself be free of contacts (checked).

MuJoCo already skips parent-child pairs, and the MJCF's ``<exclude>`` pairs; the
remaining contacts between two robot bodies are what the simulator's
``self_collision`` check counts too.
"""

from __future__ import annotations

import functools
import logging
from pathlib import Path

import numpy as np

from robodance.errors import ProfileError, SimulationError
from robodance.robot.profile import RobotProfile
from robodance.types import JointTrajectory, LimitChange

log = logging.getLogger(__name__)

ARMS = ("l", "r")


@functools.lru_cache(maxsize=8)
def _model(path: str, mtime_ns: int, clearance_m: float, forearm_clearance_m: float):
    import mujoco

    try:
        m = mujoco.MjModel.from_xml_path(path)
    except Exception as e:
        # the model is the user's input (a profile's [robot] mjcf): bad input, exit 2
        raise ProfileError(f"could not load the robot model {path}: {str(e).strip()}") from None
    # MuJoCo takes the larger margin of a geom pair: the forearms (which swing widest and
    # lag most when tracked by the servos) keep a wider berth than the upper arms.
    fore = np.array([(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(b)) or "").endswith("_el_link")
                     for b in m.geom_bodyid])
    m.geom_margin[:] = m.geom_margin + np.where(fore, forearm_clearance_m, clearance_m)
    return m


class _Poser:
    """Poses the robot kinematically and lists which arms touch something."""

    def __init__(self, profile: RobotProfile, clearance_m: float, forearm_clearance_m: float | None = None) -> None:
        import mujoco

        self.mj = mujoco
        path = Path(profile.mjcf_path())
        fc = clearance_m if forearm_clearance_m is None else forearm_clearance_m
        self.m = _model(str(path), path.stat().st_mtime_ns, clearance_m, fc)
        self.d = mujoco.MjData(self.m)
        m = self.m
        self.qadr = np.array([m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)]
                              for n in profile.joint_names])
        free = [j for j in range(m.njnt) if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
        root = int(m.jnt_bodyid[free[0]]) if free else 1
        self.robot_geom = m.body_rootid[m.geom_bodyid] == root
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b) or "" for b in range(m.nbody)]
        # which arm (0 left, 1 right, -1 none) each body belongs to
        self.body_arm = np.array([0 if n.startswith(("l_sho", "l_el")) else 1 if n.startswith(("r_sho", "r_el"))
                                  else -1 for n in names])
        self.d.qpos[:] = m.qpos0
        if free:
            self.d.qpos[m.jnt_qposadr[free[0]] + 2] = 10.0  # lift far off the floor: only self-contacts

    def arms_in_contact(self, q: np.ndarray) -> set[int]:
        mj, m, d = self.mj, self.m, self.d
        d.qpos[self.qadr] = q
        mj.mj_kinematics(m, d)
        mj.mj_collision(m, d)
        if d.ncon == 0:
            return set()
        g = d.contact.geom[: d.ncon]
        robot = self.robot_geom[g[:, 0]] & self.robot_geom[g[:, 1]]
        arm = self.body_arm[m.geom_bodyid[g[robot]]]
        return set(int(a) for a in np.unique(arm) if a >= 0)


def contact_frames(traj: JointTrajectory, profile: RobotProfile, *, clearance_m: float = 0.004,
                   forearm_clearance_m: float = 0.02, stride: int = 1) -> np.ndarray:
    """Indices of the frames (every ``stride``-th) where an arm comes within the clearance
    of another part of the robot, posed kinematically."""
    poser = _Poser(profile, clearance_m, forearm_clearance_m)
    q = np.asarray(traj.positions_rad, dtype=np.float64)
    return np.array([t for t in range(0, q.shape[0], stride) if poser.arms_in_contact(q[t])], dtype=int)


def avoid_self_collision(
    traj: JointTrajectory, profile: RobotProfile, *, clearance_m: float = 0.004,
    forearm_clearance_m: float = 0.02, hold_s: float = 0.15, iterations: int = 7,
) -> tuple[JointTrajectory, tuple[LimitChange, ...]]:
    """Pull colliding arms toward the stand pose until they clear by ``clearance_m``
    (``forearm_clearance_m`` for the forearms).

    traj: (T, n) joint angles (rad) in ``profile`` order at ``traj.rate_hz``.
    Returns the repaired trajectory (same shape and rate) and one LimitChange
    (kind "collision_shrink", amount = smallest alpha) per arm and corrected interval.
    """
    poser = _Poser(profile, clearance_m, forearm_clearance_m)
    stand = np.array(profile.stand_pose_rad, dtype=np.float64)
    if poser.arms_in_contact(stand):
        raise SimulationError(f"robot {profile.name!r}: its stand pose has self-contacts within "
                              f"{forearm_clearance_m * 1000:.0f} mm; fix stand_deg in the profile or the MJCF")
    q = np.array(traj.positions_rad, dtype=np.float64)
    side_idx = []
    for s in ARMS:
        side_idx.append(np.array([i for i, j in enumerate(profile.joints)
                                  if j.group == "arms" and j.name.startswith(s + "_")], dtype=int))
    T = q.shape[0]
    alpha = np.ones((2, T))
    for t in range(T):
        hit = poser.arms_in_contact(q[t])
        if not hit:
            continue
        # bisection on alpha for the touching arm(s) together
        idx = np.concatenate([side_idx[a] for a in sorted(hit)])
        lo, hi = 0.0, 1.0
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            trial = q[t].copy()
            trial[idx] = stand[idx] + mid * (q[t, idx] - stand[idx])
            if poser.arms_in_contact(trial) & hit:
                hi = mid
            else:
                lo = mid
        for a in hit:
            alpha[a, t] = lo
    changes: list[LimitChange] = []
    if np.all(alpha == 1.0):
        return traj, ()
    # erode (running minimum) then smooth, so a correction fades in before the contact
    w = max(1, int(round(hold_s * traj.rate_hz)))
    from scipy.ndimage import minimum_filter1d, uniform_filter1d

    out = q.copy()
    times = traj.times_s
    for a in range(2):
        if np.all(alpha[a] == 1.0):
            continue
        sm = uniform_filter1d(minimum_filter1d(alpha[a], size=2 * w + 1, mode="nearest"), size=w, mode="nearest")
        sm = np.minimum(sm, alpha[a])  # smoothing must never loosen the bisected bound
        idx = side_idx[a]
        out[:, idx] = stand[idx] + sm[:, None] * (q[:, idx] - stand[idx])
        low = sm < 1.0 - 1e-9
        edges = np.flatnonzero(np.diff(np.concatenate([[0], low.astype(int), [0]])))
        for s0, s1 in zip(edges[::2], edges[1::2]):
            changes.append(LimitChange(joint=f"{ARMS[a]}_arm", kind="collision_shrink", start_s=float(times[s0]),
                                       end_s=float(times[s1 - 1]), amount=float(sm[s0:s1].min()),
                                       detail=f"arm pulled toward the stand pose to keep {clearance_m * 1000:.0f}-"
                                              f"{forearm_clearance_m * 1000:.0f} mm clear"))
    log.info("self-collision repair: %d corrected intervals", len(changes))
    return JointTrajectory(traj.joint_names, traj.rate_hz, out, traj.t0_s), tuple(changes)
