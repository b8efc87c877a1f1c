"""Play a JointTrajectory on the robot's MuJoCo twin and judge it: PASS / WARN / FAIL.

``simulate(traj, profile, seed=..., settle_s=...)`` loads the profile's MJCF, puts the
robot on the floor in its stand pose, holds that pose for ``settle_s``, ramps to the
trajectory's first frame as the live stream does (robodance.robot.ramp) and plays the
trajectory. Every control tick (one per
trajectory row, at ``traj.rate_hz``) goes through the ONE safety function
:func:`robodance.robot.safety.safe_command` before it becomes the position actuators'
``ctrl``; the physics then steps a whole number of times per tick (the model's timestep,
or the largest smaller one that divides the control period). Divergence (MuJoCo's bad
qpos/qvel/qacc warnings, non-finite state) raises SimulationError.

Checks (robodance.types.Check), thresholds in :class:`SimThresholds`:

* ``fall``: torso up-vector z below 0.85 (about 31.8 deg tilt) or torso height below
  70 % of the stand height -> FAIL (the mujoco_playground OP3 termination rule,
  retargeting-and-safety.md section 4).
* ``tilt_max_deg``: largest torso tilt from vertical.
* ``self_collision``: time with contacts between two robot bodies that the model does
  not exclude (MuJoCo already filters parent-child pairs; the MJCF excludes
  mechanically adjacent ones).
* ``joint_limit``: smallest distance of any simulated joint angle to its range.
* ``torque_saturation``: largest fraction of ticks an actuator sits at its forcerange.
* ``tracking_rms_rad`` / ``tracking_max_rad``: simulated minus requested joint angles.
* ``foot_slip_m``: how far a foot moved from where it touched down while it stayed in floor
  contact (the largest over its stances).
* ``com_margin_m``: signed distance of the CoM's floor projection to the edge of the
  support polygon (convex hull of the foot-floor contact points), positive inside; the
  minimum over the run.
* ``safety_clamps``: fraction of playback ticks the safety function had to change (FAIL where it
  moves a command by more than the profile's ``max_clamp_change_deg``: the live stream stops there).

The checks cover the ramp and the playback (``fall``, ``tilt`` and ``self_collision``
also the settle phase); tracking covers the playback only.
"""

from __future__ import annotations

import copy
import functools
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robodance.errors import ProfileError, SimulationError
from robodance.robot.profile import RobotProfile
from robodance.robot.safety import JointLimits, safe_command
from robodance.robot.ramp import ramp_duration_s, ramp_goals, ramp_steps
from robodance.types import Check, JointTrajectory, LimitChange, worst_status

log = logging.getLogger(__name__)

PASS, WARN, FAIL = "PASS", "WARN", "FAIL"
_MAX_CONTACTS = 24


@dataclass(frozen=True)
class SimThresholds:
    """Limits of the simulation checks. Values at or beyond ``*_fail`` FAIL, beyond ``*_warn`` WARN."""

    fall_up_z: float = 0.85                 # torso z-axis world z component (cos tilt)
    fall_height_fraction: float = 0.70      # of the stand height
    tilt_warn_deg: float = 15.0
    tilt_fail_deg: float = math.degrees(math.acos(0.85))
    self_collision_warn_s: float = 0.02     # brief touches WARN, longer contact FAILs
    joint_margin_warn_rad: float = math.radians(2.0)
    joint_margin_fail_rad: float = -math.radians(0.5)   # pressed beyond the range
    saturation_level: float = 0.98          # |force| >= level * forcerange counts as saturated
    saturation_warn: float = 0.02           # fraction of ticks
    saturation_fail: float = 0.10
    tracking_rms_warn_rad: float = 0.10
    tracking_rms_fail_rad: float = 0.25
    tracking_max_warn_rad: float = 0.35
    tracking_max_fail_rad: float = 0.70
    foot_slip_warn_m: float = 0.02
    foot_slip_fail_m: float = 0.05
    com_margin_warn_m: float = 0.01
    com_margin_fail_m: float = 0.0


@dataclass(frozen=True, eq=False)
class SimResult:
    """Outcome of :func:`simulate`.

    Playback arrays (T = traj.n_frames, n = robot joints in profile order):
      times_s (T,) float64 song time of each control tick (traj.times_s);
      joint_positions_rad (T, n) float64 simulated joint angles at the END of each tick
      (time ``times_s + 1 / rate_hz``); commanded_rad (T, n) float64 what the safety
      function let through.
    Whole-run arrays (K = settle + ramp + playback ticks, one row per control tick):
      state_times_s (K,) float64 song time of each recorded state (pre-roll negative
      relative to traj.t0_s); qpos (K, nq) float64 MuJoCo qpos (free base first);
      torso_height_m (K,), torso_tilt_rad (K,) float64.
    """

    robot: str
    joint_names: tuple[str, ...]
    rate_hz: float
    timestep_s: float
    seed: int
    checks: tuple[Check, ...]
    times_s: np.ndarray
    joint_positions_rad: np.ndarray
    commanded_rad: np.ndarray
    state_times_s: np.ndarray
    qpos: np.ndarray
    torso_height_m: np.ndarray
    torso_tilt_rad: np.ndarray
    n_preroll: int                 # settle + ramp + lead ticks before the playback (song time t0)
    settle_s: float
    ramp_s: float
    stand_height_m: float
    safety_changes: tuple[LimitChange, ...]   # aggregated per (joint, kind) over the playback
    sim_time_s: float
    wall_time_s: float
    mjcf_path: str
    command_lead_s: float = 0.0    # the commands led the trajectory by this (whole ticks)
    torque_note: str = ""          # actuators limited to the servos' stall torque, or stall torques unknown

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second (whole run, including checks)."""
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf

    @property
    def verdict(self) -> str:
        """Worst status over the checks."""
        return worst_status(self.checks)

    @property
    def fell(self) -> bool:
        return self.check("fall").status == FAIL

    def check(self, name: str) -> Check:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no check {name!r}; checks: {', '.join(c.name for c in self.checks)}")


# --------------------------------------------------------------------------- model

@dataclass(frozen=True, eq=False)
class _Index:
    """Where the profile's joints live in the compiled model."""

    qadr: np.ndarray          # (n,) int qpos address per profile joint
    dofadr: np.ndarray        # (n,) int
    act: np.ndarray           # (n,) int actuator id per profile joint
    forcerange: np.ndarray    # (n,) float N*m, the upper force limit (inf if unlimited)
    forcerange_lo: np.ndarray  # (n,) float N*m, the lower one (-inf if unlimited)
    root_body: int
    root_qadr: int
    geom_robot: np.ndarray    # (ngeom,) bool
    geom_floor: np.ndarray    # (ngeom,) bool
    geom_foot: np.ndarray     # (ngeom,) int: 0 none, 1 left, 2 right
    foot_geoms: tuple[np.ndarray, np.ndarray]   # geom ids of the left, right feet
    collision_geoms: np.ndarray                  # robot geoms that can collide


#: How far a profile's joint range may exceed its model's (rad): rounding of degrees in the profile.
RANGE_TOLERANCE_RAD = 1e-3


@functools.lru_cache(maxsize=8)
def _compile(path: str, mtime_ns: int, timestep: float | None):
    import mujoco

    try:
        m = mujoco.MjModel.from_xml_path(path)
    except Exception as e:  # mujoco raises ValueError with the parser message
        # the model is the user's input (a profile's [robot] mjcf): bad input, exit 2
        raise ProfileError(f"could not load the robot model {path}: {str(e).strip()}") from None
    if timestep is not None:
        m.opt.timestep = timestep
    return m


def load_model(profile: RobotProfile, *, timestep: float | None = None):
    """Compile the profile's MJCF (cached), optionally with another physics timestep (s);
    raises SimulationError if missing or invalid."""
    path = Path(profile.mjcf_path())
    if not path.is_file():
        raise ProfileError(
            f"robot {profile.name!r}: model file {path} {'is not a file' if path.exists() else 'not found'}; "
            "set [robot] mjcf in the profile to a file next to the profile, in sim/, or an absolute path"
        )
    return _compile(str(path), path.stat().st_mtime_ns, timestep)


def check_model(profile: RobotProfile) -> None:
    """The profile against its MJCF, without simulating: the model loads, every profile joint is an
    actuated hinge of it, it actuates no joint the profile leaves out, it has a free base and named
    feet. ``check --port`` and ``calibrate`` run it too, so no command accepts a profile that
    ``play`` refuses. Raises ProfileError."""
    _index(load_model(profile), profile)


def _is_position_servo(model, a: int) -> bool:
    """Actuator ``a`` holds its control as the joint position: force = kp (ctrl - q) - kv qdot
    (gain fixed > 0, affine bias with -kp on the length), gear 1 on the joint, and no activation
    state other than a first-order filter of the control (an integrator makes it a speed)."""
    import mujoco as mj

    gear = model.actuator_gear[a]
    dyn = int(model.actuator_dyntype[a])
    return (int(model.actuator_gaintype[a]) == int(mj.mjtGain.mjGAIN_FIXED) and model.actuator_gainprm[a, 0] > 0
            and int(model.actuator_biastype[a]) == int(mj.mjtBias.mjBIAS_AFFINE)
            and abs(model.actuator_biasprm[a, 1] + model.actuator_gainprm[a, 0]) <= 1e-9 * model.actuator_gainprm[a, 0]
            and model.actuator_biasprm[a, 0] == 0.0          # else it holds ctrl + b0 / kp
            and abs(gear[0] - 1.0) <= 1e-12 and not np.any(gear[1:])
            and dyn in (int(mj.mjtDyn.mjDYN_NONE), int(mj.mjtDyn.mjDYN_FILTER), int(mj.mjtDyn.mjDYN_FILTEREXACT)))


def _index(model, profile: RobotProfile) -> _Index:
    import mujoco

    mj = mujoco
    n = profile.n_joints
    qadr = np.zeros(n, int)
    dofadr = np.zeros(n, int)
    act = np.full(n, -1, int)
    for i, name in enumerate(profile.joint_names):
        jid = mj.mj_name2id(model, mj.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ProfileError(
                f"robot {profile.name!r}: joint {name!r} of the profile is missing from {profile.mjcf_path()}; "
                "profile joint names must be the MJCF joint names"
            )
        if int(model.jnt_type[jid]) not in (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE)):
            raise ProfileError(f"robot {profile.name!r}: MJCF joint {name!r} is not a hinge joint")
        if model.jnt_limited[jid]:
            spec = profile.joints[i]
            lo, hi = model.jnt_range[jid]
            if spec.min_rad < lo - RANGE_TOLERANCE_RAD or spec.max_rad > hi + RANGE_TOLERANCE_RAD:
                # the model's stops are the robot's (or the model is wrong): a dance planned for the
                # profile's range would drive the joint into them. It was a log line, and check
                # passed and play streamed such a profile (QA, session 12)
                raise ProfileError(
                    f"robot {profile.name!r}: joint {name!r} may move {math.degrees(spec.min_rad):.1f}.."
                    f"{math.degrees(spec.max_rad):.1f} deg in the profile, but its model "
                    f"{profile.mjcf_path()} stops it at {math.degrees(lo):.1f}..{math.degrees(hi):.1f} deg; "
                    "narrow min_deg/max_deg to the model's range (or correct the model's joint range)")
        qadr[i] = model.jnt_qposadr[jid]
        dofadr[i] = model.jnt_dofadr[jid]
        on_joint = [a for a in range(model.nu)
                    if int(model.actuator_trntype[a]) == int(mj.mjtTrn.mjTRN_JOINT) and model.actuator_trnid[a, 0] == jid]
        if not on_joint:
            raise ProfileError(f"robot {profile.name!r}: no actuator drives joint {name!r} in {profile.mjcf_path()}")
        if len(on_joint) > 1:
            raise ProfileError(f"robot {profile.name!r}: joint {name!r} has {len(on_joint)} actuators in "
                               f"{profile.mjcf_path()}; its servo is one <position> actuator (model damping "
                               "as the joint's damping)")
        a = act[i] = on_joint[0]
        if not _is_position_servo(model, a):
            # a <motor>, <velocity> or <intvelocity> actuator reads the position goal as a torque or a
            # speed, and a gear other than 1 settles at goal / gear (review, session 12)
            raise ProfileError(f"robot {profile.name!r}: the actuator of joint {name!r} in {profile.mjcf_path()} "
                               "is not a position servo; use <position joint=... kp=...> with gear 1 (the "
                               "servos hold position goals)")
    driven = set(act.tolist())
    undriven = sorted({mj.mj_id2name(model, mj.mjtObj.mjOBJ_JOINT, int(model.actuator_trnid[a, 0])) or "?"
                       for a in range(model.nu) if int(model.actuator_trntype[a]) == int(mj.mjtTrn.mjTRN_JOINT)
                       and a not in driven})
    if undriven:
        # a servo the profile leaves out would never be commanded: on the robot it stays wherever it is
        raise ProfileError(f"robot {profile.name!r}: {profile.mjcf_path()} actuates joints the profile does not "
                           f"list: {undriven}; add a [[joints]] entry for each")
    limited = model.actuator_forcelimited[act].astype(bool)
    fr = np.where(limited, model.actuator_forcerange[act, 1], np.inf)
    fr_lo = np.where(limited, model.actuator_forcerange[act, 0], -np.inf)
    free = [j for j in range(model.njnt) if int(model.jnt_type[j]) == int(mj.mjtJoint.mjJNT_FREE)]
    if not free:
        raise ProfileError(f"{profile.mjcf_path()}: the robot needs a free-floating base (<freejoint/>)")
    root_body = int(model.jnt_bodyid[free[0]])
    root_qadr = int(model.jnt_qposadr[free[0]])
    body_root = model.body_rootid
    gb = model.geom_bodyid
    geom_robot = body_root[gb] == root_body
    geom_floor = gb == 0
    foot = np.zeros(model.ngeom, int)
    for g in range(model.ngeom):
        gname = mj.mj_id2name(model, mj.mjtObj.mjOBJ_GEOM, g) or ""
        if gname.startswith("l_foot"):
            foot[g] = 1
        elif gname.startswith("r_foot"):
            foot[g] = 2
    if not (foot == 1).any() or not (foot == 2).any():
        raise ProfileError(f"{profile.mjcf_path()}: name the sole geoms 'l_foot*' and 'r_foot*' so the "
                           "simulator can find the feet")
    collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    return _Index(
        qadr=qadr, dofadr=dofadr, act=act, forcerange=fr, forcerange_lo=fr_lo, root_body=root_body,
        root_qadr=root_qadr,
        geom_robot=geom_robot, geom_floor=geom_floor, geom_foot=foot,
        foot_geoms=(np.flatnonzero(foot == 1), np.flatnonzero(foot == 2)),
        collision_geoms=np.flatnonzero(geom_robot & collides),
    )


def _servo_strength(model, profile: RobotProfile, idx: _Index):
    """(the model with no actuator stronger than its servo's stall torque, a note for the report).

    The MJCF's forcerange is the model author's servo; a profile may put weaker servos on the same
    model (an AX-12A, 1.5 N*m, on the OP3's 4.1 N*m joints), and the torque and tracking checks would
    then pass a dance the real servos cannot hold. The shared compiled model is never changed: a copy
    is returned when a limit is lowered."""
    from robodance.hardware.tables import STALL_TORQUE_NM

    act, lo, hi = idx.act, idx.forcerange_lo, idx.forcerange     # the model's limits (+-inf: none)
    # the joint torque is gear x the actuator force: the stall torque in actuator units
    gear = np.abs(model.actuator_gear[act, 0])
    gear = np.where(gear > 0, gear, 1.0)
    lowered: dict[str, list[str]] = {}
    unknown: dict[str, list[str]] = {}
    new_lo, new_hi = lo.copy(), hi.copy()
    for i, j in enumerate(profile.joints):
        stall = STALL_TORQUE_NM.get(j.servo_model)
        if stall is None:
            unknown.setdefault(j.servo_model, []).append(j.name)
            continue
        f = stall / gear[i]
        if hi[i] > 1.01 * f or lo[i] < -1.01 * f:
            new_lo[i], new_hi[i] = max(lo[i], -f), min(hi[i], f)
            lowered.setdefault(j.servo_model, []).append(j.name)
    notes = []
    if lowered:
        model = copy.copy(model)
        model.actuator_forcelimited[act] = 1
        model.actuator_forcerange[act, 0] = new_lo
        model.actuator_forcerange[act, 1] = new_hi
        notes += [f"{_joints(names, profile)} limited to the {m} stall torque, {STALL_TORQUE_NM[m]:g} N*m "
                  "(the model allowed more)" for m, names in lowered.items()]
    notes += [f"the {m} stall torque is not in robodance's servo tables: {_joints(names, profile)} keep the "
              "model's torque limit" for m, names in unknown.items()]
    return model, "; ".join(notes), tuple(unknown)


def _at(k: int, state_times: np.ndarray, n_settle: int, n_ramp: int, n_pre: int) -> str:
    """"at t = ... s" (song clock) for recorded state ``k``, saying which part of the run it is when it
    comes before the dance: the settle, the ramp to the first pose, or the lead-in (the first poses
    commanded early). A bare negative time was unexplained."""
    part = ("the settle in the stand pose, before the song" if k < n_settle else
            "the ramp to the first pose, before the song" if k < n_settle + n_ramp else
            "the lead-in: the first poses, commanded ahead of the song" if k < n_pre else "")
    return f"at t = {state_times[k]:.2f} s" + (f" ({part})" if part else "")


def _joints(names: list[str], profile: RobotProfile) -> str:
    return f"all {len(names)} joints" if len(names) == profile.n_joints else ", ".join(names)


def _lowest_z(model, data, geoms: np.ndarray) -> float:
    """Lowest world z (m) of the given geoms at the current kinematics."""
    import mujoco

    low = math.inf
    for g in geoms:
        z = data.geom_xpos[g, 2]
        r = data.geom_xmat[g].reshape(3, 3)
        s = model.geom_size[g]
        t = int(model.geom_type[g])
        if t == int(mujoco.mjtGeom.mjGEOM_BOX):
            z -= float(np.abs(r[2]) @ s)
        elif t == int(mujoco.mjtGeom.mjGEOM_CAPSULE):
            z -= abs(r[2, 2]) * s[1] + s[0]
        elif t == int(mujoco.mjtGeom.mjGEOM_SPHERE):
            z -= s[0]
        elif t == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
            z -= abs(r[2, 2]) * s[1] + s[0] * math.sqrt(max(0.0, 1.0 - r[2, 2] ** 2))
        else:
            z -= model.geom_rbound[g]
        low = min(low, z)
    return low


# --------------------------------------------------------------------------- geometry

def support_margin(points_xy: np.ndarray, valid: np.ndarray, com_xy: np.ndarray) -> np.ndarray:
    """Signed distance (m) of ``com_xy`` to the convex hull of the valid support points.

    points_xy: (K, P, 2) float contact points; valid: (K, P) bool; com_xy: (K, 2).
    Returns (K,) float64: min over the hull edges of the distance to the edge's line,
    positive inside the hull, negative outside (then the largest half-plane violation);
    for fewer than 3 points (or collinear points) minus the distance to the point or
    segment; -inf when there is no support point.
    """
    k_total = points_xy.shape[0]
    out = np.full(k_total, -np.inf)
    p_n = points_xy.shape[1]
    if p_n == 0:
        return out
    pairs = [(i, j) for i in range(p_n) for j in range(i + 1, p_n)]
    ii, jj = (np.array(pairs, dtype=int).T if pairs else (np.zeros(0, int), np.zeros(0, int)))
    chunk = max(16, int(4e6 // max(1, len(ii) * p_n)))
    for lo in range(0, k_total, chunk):
        sl = slice(lo, min(k_total, lo + chunk))
        pts, ok, c = points_xy[sl], valid[sl], com_xy[sl]
        a, b = pts[:, ii], pts[:, jj]                              # (k, E, 2) unordered pairs
        e = b - a
        elen = np.hypot(e[..., 0], e[..., 1])
        # side of every point relative to each edge line (k, E, P)
        rel = pts[:, None, :, :] - a[:, :, None, :]
        cross = e[..., None, 0] * rel[..., 1] - e[..., None, 1] * rel[..., 0]
        tol = 1e-9 + 1e-6 * elen[..., None]
        okp = ok[:, None, :]
        all_left = ((cross >= -tol) | ~okp).all(axis=2)
        all_right = ((cross <= tol) | ~okp).all(axis=2)
        some_off = ((np.abs(cross) > tol) & okp).any(axis=2)     # not every point on the line
        base = ok[:, ii] & ok[:, jj] & (elen > 1e-6) & some_off
        edge_ok = base & (all_left | all_right)
        sign = np.where(all_left, 1.0, -1.0)
        cc = c[:, None, :] - a
        dist = sign * (e[..., 0] * cc[..., 1] - e[..., 1] * cc[..., 0]) / np.where(elen > 0, elen, 1.0)
        dist = np.where(edge_ok, dist, np.inf)
        has_hull = edge_ok.any(axis=1)
        res = np.where(has_hull, dist.min(axis=1) if dist.shape[1] else np.inf, -np.inf)
        # degenerate supports: a point or a segment (collinear points)
        for r in np.flatnonzero(~has_hull & ok.any(axis=1)):
            q = pts[r][ok[r]]
            res[r] = -_dist_to_points_hull_1d(q, c[r])
        out[sl] = res
    return out


def _dist_to_points_hull_1d(q: np.ndarray, c: np.ndarray) -> float:
    """Distance from c to the segment spanned by collinear points q (m, m)."""
    if len(q) == 1 or np.ptp(q, axis=0).max() < 1e-9:
        return float(np.hypot(*(c - q[0])))
    d = q[np.argmax(np.hypot(*(q - q[0]).T))] - q[0]
    s = np.clip(((q - q[0]) @ d) / (d @ d), 0, 1)
    p0, p1 = q[0] + s.min() * d, q[0] + s.max() * d
    t = np.clip((c - p0) @ (p1 - p0) / max((p1 - p0) @ (p1 - p0), 1e-18), 0, 1)
    return float(np.hypot(*(c - (p0 + t * (p1 - p0)))))


# --------------------------------------------------------------------------- main

def _check_rates(rate_hz: float, timestep: float) -> tuple[int, float]:
    """(physics steps per control tick, physics timestep s) for a control rate.

    The model's timestep is the largest allowed. When the control period is a whole
    multiple of it, it is used as is; otherwise the physics runs ``ceil(period / timestep)``
    equal steps per tick (a slightly smaller timestep), so every control rate works and
    the control period is always a whole number of physics steps (as dm_control requires).
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise SimulationError(f"trajectory rate_hz must be positive and finite, found {rate_hz}")
    if rate_hz > 2000.0:
        raise SimulationError(f"control rate {rate_hz:g} Hz is above the simulator's 2000 Hz")
    period = 1.0 / rate_hz
    # tolerate the rounding of a timestep written in the MJCF (e.g. 0.00333333 for 1/300 s)
    n_sub = max(1, math.ceil(period / timestep - 1e-4))
    return n_sub, period / n_sub


def _reorder(traj: JointTrajectory, profile: RobotProfile) -> np.ndarray:
    pos = np.asarray(traj.positions_rad, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != len(traj.joint_names):
        raise SimulationError(f"trajectory positions must be (T, {len(traj.joint_names)}), found {pos.shape}")
    if pos.shape[0] < 1:
        raise SimulationError("trajectory has no frames")
    if tuple(traj.joint_names) == profile.joint_names:
        return pos
    if sorted(traj.joint_names) != sorted(profile.joint_names):
        missing = sorted(set(profile.joint_names) - set(traj.joint_names))
        extra = sorted(set(traj.joint_names) - set(profile.joint_names))
        raise SimulationError(
            f"trajectory joints do not match robot {profile.name!r}: missing {missing}, unknown {extra}; "
            "retarget the dance to this robot"
        )
    order = [traj.joint_names.index(n) for n in profile.joint_names]
    return pos[:, order]


_KIND = {"position": "clamp_position", "velocity": "clamp_velocity", "acceleration": "clamp_acceleration",
         "nan": "nan"}


def simulate(
    traj: JointTrajectory,
    profile: RobotProfile,
    *,
    seed: int = 0,
    settle_s: float,
    ramp_s: float | None = None,
    thresholds: SimThresholds = SimThresholds(),
    lead_s: float | None = None,
) -> SimResult:
    """Play ``traj`` on ``profile``'s MuJoCo model and check it (module docstring).

    traj.positions_rad: (T, n) rad in the profile's joint convention (any joint order;
    names must match the profile). settle_s: seconds to hold the stand pose first (>= 0).
    ramp_s: seconds of the ramp from the stand pose to frame 0 (None: the live stream's,
    :func:`robodance.robot.ramp.ramp_duration_s`; the minimum-jerk curve either way). seed: perturbs the initial
    joint angles by N(0, 1 mrad); the same seed gives an identical result. lead_s: each
    pose is commanded this far ahead of its time (rounded to whole ticks; None: the
    profile's ``bus.command_lead_s``), as the live stream does; the tracking checks and
    the recorded joint angles still compare with the trajectory on its own times.
    Raises SimulationError on a model/trajectory mismatch, a non-positive or too high
    control rate, or a diverging simulation.
    """
    import mujoco

    previous_handler = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_mujoco_warning)     # to logging, not ./MUJOCO_LOG.TXT
    try:
        return _simulate(traj, profile, seed=seed, settle_s=settle_s, ramp_s=ramp_s, thresholds=thresholds,
                         lead_s=profile.bus.command_lead_s if lead_s is None else lead_s)
    finally:
        mujoco.set_mju_user_warning(previous_handler)


def _mujoco_warning(msg: str) -> None:
    log.warning("MuJoCo: %s", msg.strip())


def _simulate(traj: JointTrajectory, profile: RobotProfile, *, seed: int, settle_s: float,
              ramp_s: float | None, thresholds: SimThresholds, lead_s: float) -> SimResult:
    import mujoco

    wall0 = time.perf_counter()
    if not (math.isfinite(settle_s) and settle_s >= 0):
        raise SimulationError(f"settle_s must be a finite number >= 0, found {settle_s}")
    n_sub, timestep = _check_rates(float(traj.rate_hz), float(load_model(profile).opt.timestep))
    model = load_model(profile, timestep=timestep)
    idx = _index(model, profile)
    capped, torque_note, unknown_stall = _servo_strength(model, profile, idx)
    if capped is not model:                      # a copy with lowered limits: its own index
        model, idx = capped, _index(capped, profile)
    goals = _reorder(traj, profile)
    dt = 1.0 / float(traj.rate_hz)
    limits = JointLimits.from_profile(profile)
    n = profile.n_joints
    stand = np.array(profile.stand_pose_rad, dtype=np.float64)

    # ---- initial state: stand pose (+ seeded noise), feet on the floor
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    q0 = stand + rng.normal(0.0, 1e-3, n)
    data.qpos[idx.root_qadr:idx.root_qadr + 7] = (0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    data.qpos[idx.qadr] = q0
    mujoco.mj_kinematics(model, data)
    low = _lowest_z(model, data, idx.collision_geoms)
    data.qpos[idx.root_qadr + 2] = 1.0 - low + 2e-4
    data.ctrl[:] = 0.0
    data.ctrl[idx.act] = stand
    mujoco.mj_forward(model, data)
    stand_height = float(data.xpos[idx.root_body, 2])

    if not (math.isfinite(lead_s) and lead_s >= 0):
        raise SimulationError(f"lead_s must be a finite number >= 0, found {lead_s}")
    # ---- the schedule: settle, ramp, then the trajectory commanded n_lead ticks ahead of its
    # times (it starts n_lead ticks before song time t0, and its last pose is held as long)
    n_lead = int(round(lead_s / dt))
    n_settle = int(round(settle_s / dt))
    first = goals[0]
    if not np.all(np.isfinite(first)):
        raise SimulationError("the trajectory's first frame is not finite; cannot ramp to it")
    first_c = np.clip(first, limits.min_rad, limits.max_rad)
    if ramp_s is None:
        ramp_s = ramp_duration_s(stand, first_c, limits, profile.bus.ramp_speed_rad_s)
    if not (math.isfinite(ramp_s) and ramp_s >= 0):
        raise SimulationError(f"ramp_s must be a finite number >= 0, found {ramp_s}")
    n_ramp = ramp_steps(ramp_s, 1.0 / dt)
    n_play = goals.shape[0]
    n_pre = n_settle + n_ramp + n_lead          # the tick at song time t0
    k_total = n_pre + n_play

    # ---- the goal of every tick: hold, the ramp live makes (minimum jerk), then the trajectory
    sched = np.empty((k_total, n))
    sched[:n_settle] = stand
    if n_ramp:
        sched[n_settle:n_settle + n_ramp] = ramp_goals(stand, first_c, n_ramp)
    sched[n_settle + n_ramp:k_total - n_lead] = goals
    sched[k_total - n_lead:] = goals[-1]
    # ---- recorders (one row per control tick, the state at the end of the tick)
    nq = model.nq
    qpos_h = np.empty((k_total, nq))
    cmd_h = np.empty((k_total, n))
    force_h = np.empty((k_total, n))
    com_h = np.empty((k_total, 2))
    up_h = np.empty(k_total)
    height_h = np.empty(k_total)
    foot_xy = np.empty((k_total, 2, 2))
    ncon_h = np.zeros(k_total, np.int32)
    cgeom_h = np.zeros((k_total, _MAX_CONTACTS, 2), np.int32)
    cpos_h = np.zeros((k_total, _MAX_CONTACTS, 2))
    change_ticks: list[tuple[int, tuple]] = []
    root, act = idx.root_body, idx.act
    lf_g, rf_g = int(idx.foot_geoms[0][0]), int(idx.foot_geoms[1][0])
    t0 = float(traj.t0_s)
    # views into MjData (stable for the life of ``data``)
    qpos, ctrl, force = data.qpos, data.ctrl, data.actuator_force
    xmat, xpos, gxpos, scom = data.xmat, data.xpos, data.geom_xpos, data.subtree_com
    truncated = 0

    prev = stand.copy()
    prev_v = np.zeros(n)
    time_expected = data.time
    step = mujoco.mj_step
    act_identity = model.nu == n and bool(np.array_equal(act, np.arange(n)))
    for k in range(k_total):
        sc = safe_command(sched[k], previous_rad=prev, previous_velocity_rad_s=prev_v, dt_s=dt, limits=limits,
                          previous_goal_rad=sched[k - 1] if k else None)
        prev, prev_v = sc.command_rad, sc.velocity_rad_s
        if sc.changes:
            change_ticks.append((k, sc.changes))
        if act_identity:
            ctrl[:] = prev
        else:
            ctrl[act] = prev
        step(model, data, nstep=n_sub)
        time_expected += n_sub * model.opt.timestep
        # MuJoCo resets the data (time back to 0) when qpos/qvel/qacc go bad
        if data.time < time_expected - 1e-6:
            raise SimulationError(
                f"robot {profile.name!r}: the simulation diverged at t = {t0 + (k - n_pre + 1) * dt:.3f} s "
                "(MuJoCo reset the state after a non-finite or huge qpos/qvel/qacc); the commanded motion or "
                "the model is unstable"
            )
        qpos_h[k] = qpos
        cmd_h[k] = prev
        force_h[k] = force[act]
        com_h[k] = scom[root, :2]
        up_h[k] = xmat[root, 8]
        height_h[k] = xpos[root, 2]
        foot_xy[k, 0] = gxpos[lf_g, :2]
        foot_xy[k, 1] = gxpos[rf_g, :2]
        nc = data.ncon
        if nc:
            if nc > _MAX_CONTACTS:
                truncated += 1
                nc = _MAX_CONTACTS
            con = data.contact
            ncon_h[k] = nc
            cgeom_h[k, :nc] = con.geom[:nc]
            cpos_h[k, :nc] = con.pos[:nc, :2]
    if not np.isfinite(qpos_h).all() or any(data.warning[int(w)].number for w in (
            mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL, mujoco.mjtWarning.mjWARN_BADQACC)):
        raise SimulationError(f"robot {profile.name!r}: the simulation diverged (MuJoCo bad-state warning)")
    if truncated:
        log.warning("%d ticks had more than %d contacts; the extra contacts were not checked", truncated,
                    _MAX_CONTACTS)

    # ---- contacts -> feet on the floor, support points, self-contacts
    valid = np.arange(_MAX_CONTACTS)[None, :] < ncon_h[:, None]            # (K, C)
    g1, g2 = cgeom_h[..., 0], cgeom_h[..., 1]
    ff = idx.geom_foot[g1] * idx.geom_floor[g2] + idx.geom_foot[g2] * idx.geom_floor[g1]
    ff = np.where(valid, ff, 0)
    foot_on = np.stack([(ff == 1).any(axis=1), (ff == 2).any(axis=1)], axis=1)   # (K, 2)
    sup_ok = ff > 0
    self_c = valid & idx.geom_robot[g1] & idx.geom_robot[g2]
    self_hit = self_c.any(axis=1)
    self_pairs: dict[tuple[str, str], float] = {}
    for k, c in zip(*np.nonzero(self_c)):
        a, b = model.geom_bodyid[g1[k, c]], model.geom_bodyid[g2[k, c]]
        pair = tuple(sorted((model.body(a).name, model.body(b).name)))
        self_pairs.setdefault(pair, t0 + (k - n_pre + 1) * dt)
    changes: dict[tuple[str, str], list] = {}
    n_dance0 = n_settle + n_ramp                 # the first tick commanding the trajectory (lead included)
    for k, chs in change_ticks:
        if k < n_dance0:
            continue
        ts = t0 + (k - n_dance0) * dt            # the trajectory time of the pose commanded
        for ch in chs:
            key = (ch.joint, _KIND.get(ch.kind, ch.kind))
            amount = abs(ch.goal_rad - ch.command_rad) if math.isfinite(ch.goal_rad) else math.inf
            rec = changes.get(key)
            if rec is None:
                changes[key] = [ts, ts, amount, 1]
            else:
                rec[1] = ts
                rec[2] = max(rec[2], amount)
                rec[3] += 1

    sim_time = k_total * dt
    # ---- checks
    th = thresholds
    play = slice(n_pre, k_total)
    active = slice(n_settle, k_total)
    state_times = t0 + (np.arange(k_total) - n_pre + 1) * dt

    def when(k: int) -> str:
        return _at(k, state_times, n_settle, n_ramp, n_pre)
    joint_q = qpos_h[:, idx.qadr]
    checks: list[Check] = []

    up_min = float(up_h.min())
    h_min = float(height_h.min())
    fallen = (up_h < th.fall_up_z) | (height_h < th.fall_height_fraction * stand_height)
    if fallen.any():
        kf = int(np.argmax(fallen))
        # sank with the torso upright: the height fell below its limit, shown instead (review, session 12)
        val, lim = ((up_min, th.fall_up_z) if up_h[kf] < th.fall_up_z
                    else (h_min / stand_height, th.fall_height_fraction))
        checks.append(Check.measured("fall", FAIL, val, lim,
                            f"fell {when(kf)} (torso up-z {up_h[kf]:.2f}, height "
                            f"{height_h[kf]:.3f} m; limits up-z {th.fall_up_z}, height "
                            f"{th.fall_height_fraction * stand_height:.3f} m)", bound="min"))
    else:
        checks.append(Check.measured("fall", PASS, up_min, th.fall_up_z,
                            f"min torso up-z {up_min:.3f}, min height {h_min:.3f} m of {stand_height:.3f} m standing",
                            bound="min"))

    tilt = np.arccos(np.clip(up_h, -1.0, 1.0))
    tilt_max = float(np.degrees(tilt.max()))
    st = FAIL if tilt_max >= th.tilt_fail_deg else WARN if tilt_max > th.tilt_warn_deg else PASS
    checks.append(Check.measured("tilt_max_deg", st, tilt_max, th.tilt_warn_deg,
                                 f"{when(int(tilt.argmax()))}; FAIL at {th.tilt_fail_deg:.2f} deg", digits=2))

    t_self = float(self_hit.sum() * dt)
    st = PASS if t_self == 0 else WARN if t_self <= th.self_collision_warn_s + 1e-12 else FAIL
    detail = "; ".join(f"{a}-{b} from t = {t:.2f} s" for (a, b), t in sorted(self_pairs.items(), key=lambda x: x[1]))
    checks.append(Check.measured("self_collision", st, t_self, 0.0,
                        (detail or "no contact between robot bodies")
                        + (f"; FAIL beyond {th.self_collision_warn_s:g} s" if st != PASS else "")))

    lo = np.array([j.min_rad for j in profile.joints])
    hi = np.array([j.max_rad for j in profile.joints])
    marg = np.minimum(joint_q[active] - lo, hi - joint_q[active])
    kk, jj = np.unravel_index(int(np.argmin(marg)), marg.shape)
    mmin = float(marg[kk, jj])
    st = FAIL if mmin < th.joint_margin_fail_rad else WARN if mmin < th.joint_margin_warn_rad else PASS
    # the limit shown to 6 decimals: the status compares with the exact one (review, session 12: at 4
    # decimals a WARN margin of 0.034903 showed beside 0.0349)
    checks.append(Check.measured("joint_limit", st, mmin, round(th.joint_margin_warn_rad, 6),
                        f"closest: {profile.joint_names[jj]} {when(n_settle + kk)} "
                        f"(margin to its range, rad)", bound="min"))

    # at either end of the range (a lowered range may be asymmetric); an end at or past zero
    # (a one-sided actuator) is not a torque limit of a servo
    f = force_h[active]
    hi, lo = idx.forcerange, idx.forcerange_lo
    sat = ((hi > 0) & (f >= th.saturation_level * hi)) | ((lo < 0) & (f <= th.saturation_level * lo))
    frac = sat.mean(axis=0) if sat.shape[0] else np.zeros(n)
    js = int(np.argmax(frac))
    fmax = float(frac[js])
    st = FAIL if fmax > th.saturation_fail else WARN if fmax > th.saturation_warn else PASS
    unknown_note = ""
    if unknown_stall:
        # measured against the model's torque limit, not the servos': it cannot PASS (an SCS0009
        # micro servo on the model's 2.94 N*m joints passed; QA, session 12)
        st = WARN if st == PASS else st
        unknown_note = (f"; the {', '.join(unknown_stall)} stall torque is not in robodance's servo tables, so "
                        "this is against the model's torque limit, not the servos'")
    with np.errstate(divide="ignore", invalid="ignore"):
        load = np.where(f >= 0, f / np.where(hi > 0, hi, np.inf), f / np.where(lo < 0, lo, -np.inf))
    mean_load = np.abs(load).mean(axis=0) if sat.shape[0] else np.zeros(n)
    checks.append(Check.measured("torque_saturation", st, fmax, th.saturation_warn,
                        f"worst {profile.joint_names[js]}; highest mean |torque| "
                        f"{100 * float(mean_load.max()):.0f}% of stall ({profile.joint_names[int(mean_load.argmax())]})"
                        + unknown_note, passing=fmax <= th.saturation_warn))

    err = joint_q[play] - goals
    err = np.where(np.isfinite(err), err, 0.0)
    rms = float(np.sqrt(np.mean(err ** 2)))
    kk, jj = np.unravel_index(int(np.argmax(np.abs(err))), err.shape)
    emax = float(abs(err[kk, jj]))
    st = FAIL if rms > th.tracking_rms_fail_rad else WARN if rms > th.tracking_rms_warn_rad else PASS
    per_joint = np.sqrt(np.mean(err ** 2, axis=0))
    checks.append(Check.measured("tracking_rms_rad", st, rms, th.tracking_rms_warn_rad,
                        f"worst joint {profile.joint_names[int(per_joint.argmax())]} {per_joint.max():.3f} rad"))
    st = FAIL if emax > th.tracking_max_fail_rad else WARN if emax > th.tracking_max_warn_rad else PASS
    checks.append(Check.measured("tracking_max_rad", st, emax, th.tracking_max_warn_rad,
                        f"{profile.joint_names[jj]} at t = {t0 + kk * dt:.2f} s"))

    # the furthest a planted foot moved from where it touched down; the path summed over the
    # song was mostly contact jitter and grew with the song's length (0.8 cm per minute:
    # every dance of 8 minutes failed, its largest net move being 1.5 mm)
    slip = _stance_slip(foot_on[active], foot_xy[active], dt=dt)
    fs = int(np.argmax(slip))
    smax = float(slip[fs])
    st = FAIL if smax > th.foot_slip_fail_m else WARN if smax > th.foot_slip_warn_m else PASS
    checks.append(Check.measured("foot_slip_m", st, smax, th.foot_slip_warn_m,
                        f"{'left' if fs == 0 else 'right'} foot, furthest from where it touched down while in contact"))

    # compact the foot-floor contact points to the front of each row
    ok_a = sup_ok[active]
    p_max = max(1, int(ok_a.sum(axis=1).max()) if ok_a.size else 1)
    order = np.argsort(~ok_a, axis=1, kind="stable")[:, :p_max]
    pts_a = np.take_along_axis(cpos_h[active], order[..., None], axis=1)
    ok_c = np.take_along_axis(ok_a, order, axis=1)
    margin = support_margin(pts_a, ok_c, com_h[active])
    km = int(np.argmin(margin))
    mm = float(margin[km])
    st = FAIL if mm < th.com_margin_fail_m else WARN if mm < th.com_margin_warn_m else PASS
    no_support = int(np.isinf(margin).sum())
    checks.append(Check.measured("com_margin_m", st, mm if math.isfinite(mm) else "no foot contact",
                                 th.com_margin_warn_m,
                        f"{when(n_settle + km)}" + (f"; {no_support} ticks without foot contact"
                                                                       if no_support else ""), bound="min"))

    n_changed = sum(r[3] for r in changes.values())
    rejected = any(k[1] == "nan" for k in changes)
    # |command - goal| of every playback tick: a tick changed beyond 1e-9 rad (a non-finite goal counts as
    # changed); the live stream stops a dance whose command the clamp must move further than the profile's
    # bound (hardware.live, clamp_bound): the dry run fails it too, naming where (session 11's review:
    # a dance `check` only warned about could be stopped on the robot)
    diff = np.abs(cmd_h[n_dance0:] - sched[n_dance0:])
    finite = np.isfinite(diff)
    ticks_changed = int((~finite | (diff > 1e-9)).any(axis=1).sum())
    frac_c = ticks_changed / max(1, k_total - n_dance0)
    dev = np.where(finite, diff, 0.0)
    bound = profile.bus.max_clamp_change_rad
    over = ""
    if dev.size and float(dev.max()) > bound:
        kk = int(np.argmax(dev.max(axis=1) > bound))             # the first tick over: where live stops
        jj = int(np.argmax(dev[kk]))
        over = (f"; live play would stop {when(n_dance0 + kk)}: the clamp moves {profile.joint_names[jj]} by "
                f"{math.degrees(float(dev[kk, jj])):.1f} deg, above the profile's bound "
                f"(max_clamp_change_deg {math.degrees(bound):g}; at most {math.degrees(float(dev.max())):.1f} deg)")
    st = FAIL if rejected or over else WARN if ticks_changed else PASS
    checks.append(Check.measured("safety_clamps", st, frac_c, 0.0,
                        f"{n_changed} joint-tick changes by safe_command" + ("; non-finite goals held" if rejected else "")
                        + over))

    safety = tuple(LimitChange(joint=j, kind=kind, start_s=r[0], end_s=r[1], amount=r[2],
                               detail=f"{r[3]} ticks") for (j, kind), r in sorted(changes.items()))
    wall = time.perf_counter() - wall0
    res = SimResult(
        robot=profile.name, joint_names=profile.joint_names, rate_hz=float(traj.rate_hz),
        timestep_s=float(model.opt.timestep), seed=int(seed), checks=tuple(checks),
        times_s=t0 + np.arange(n_play) * dt, joint_positions_rad=joint_q[play].copy(),
        commanded_rad=cmd_h[play].copy(), state_times_s=state_times, qpos=qpos_h,
        torso_height_m=height_h, torso_tilt_rad=tilt, n_preroll=n_pre, settle_s=n_settle * dt,
        ramp_s=n_ramp * dt, stand_height_m=stand_height, safety_changes=safety, sim_time_s=sim_time,
        wall_time_s=wall, mjcf_path=str(profile.mjcf_path()), command_lead_s=n_lead * dt, torque_note=torque_note,
    )
    log.info("simulated %s: %.1f s in %.2f s (%.0fx real time), verdict %s", profile.name, sim_time, wall,
             res.realtime_factor, res.verdict)
    return res


#: Contact gaps up to this long (s) are chatter, not a step: the drift a foot made on the floor
#: before the gap carries on after it (its motion in the air does not count); longer gaps end the stance.
STANCE_BRIDGE_S = 0.15


def _stance_slip(on: np.ndarray, xy: np.ndarray, *, dt: float) -> np.ndarray:
    """Per foot (2,): the largest horizontal distance a foot moved while in floor contact since it
    touched down (max over its stances). on: (K, 2) bool, xy: (K, 2, 2) m, dt: s per row.

    Only motion between two rows that both have contact counts, so a step (lift, land elsewhere)
    adds nothing. Gaps of at most STANCE_BRIDGE_S keep the stance going: a foot dragged across the
    floor while its contact chatters adds up its drift (restarting at every chatter hid an 8 cm
    drag), and a quick tap (lifted 120 ms, landing 6 cm on) still adds nothing."""
    bridge = max(1, int(math.floor(STANCE_BRIDGE_S / dt + 1e-9)))
    net = np.zeros(2)
    for f in range(2):
        c = on[:, f]
        if not c.any():
            continue
        step = np.diff(xy[:, f], axis=0)                   # (K-1, 2) motion row to row
        step[~(c[1:] & c[:-1])] = 0.0                      # only on the floor
        cum = np.vstack([np.zeros((1, 2)), np.cumsum(step, axis=0)])   # floor drift up to each row
        idx = np.flatnonzero(c)
        new = np.concatenate([[True], np.diff(idx) - 1 > bridge])       # a real step: a new stance
        start = np.maximum.accumulate(np.where(new, np.arange(idx.size), 0))
        rel = cum[idx] - cum[idx[start]]
        net[f] = float(np.hypot(rel[:, 0], rel[:, 1]).max())
    return net
