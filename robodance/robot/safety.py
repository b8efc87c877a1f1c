"""The safety contract: the ONE pure function that decides what may be sent to a servo.

Both the simulator (robodance.sim) and the live hardware stream (robodance.hardware)
pass every control tick through :func:`safe_command`. It

* rejects non-finite goals (the command holds the previous position),
* clamps to the joint position limits,
* limits velocity to ``max_velocity_rad_s`` and acceleration to
  ``max_acceleration_rad_s2`` (with braking, so a limited joint never overshoots
  the goal it is slewing to),
* reports every change it made, and the largest deviation from the goal, so the
  caller can stop the dance when the clamp would have to change a command by more
  than a bound (hardware safe stop).

The idea of a pass / slew / hold governor follows NVIDIA IsaacTeleop PR #727 and
huggingface/lerobot's ``max_relative_target``; the code is our own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robodance.robot.profile import RobotProfile


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Per-joint limits as arrays, (n,) float64, SI units."""

    joint_names: tuple[str, ...]
    min_rad: np.ndarray
    max_rad: np.ndarray
    max_velocity_rad_s: np.ndarray
    max_acceleration_rad_s2: np.ndarray

    @classmethod
    def from_profile(cls, profile: RobotProfile, *, margin_rad: float = 0.0) -> "JointLimits":
        """Limits of ``profile``, position range shrunk by ``margin_rad`` on each side."""
        lo = np.array([j.min_rad for j in profile.joints], dtype=np.float64) + margin_rad
        hi = np.array([j.max_rad for j in profile.joints], dtype=np.float64) - margin_rad
        if np.any(lo >= hi):
            raise ValueError(f"margin {margin_rad} rad leaves an empty range for some joint")
        return cls(
            joint_names=profile.joint_names,
            min_rad=lo,
            max_rad=hi,
            max_velocity_rad_s=np.array([j.max_velocity_rad_s for j in profile.joints], dtype=np.float64),
            max_acceleration_rad_s2=np.array([j.max_acceleration_rad_s2 for j in profile.joints], dtype=np.float64),
        )


@dataclass(frozen=True)
class CommandChange:
    """One joint whose command differs from its goal, and why."""

    joint: str
    kind: str            # "nan" | "position" | "velocity" | "acceleration"
    goal_rad: float
    command_rad: float


@dataclass(frozen=True, eq=False)
class SafeCommand:
    """Result of one tick of :func:`safe_command`.

    command_rad, velocity_rad_s: (n,) float64. ``max_change_rad`` is
    max |command - goal| over the finite goals (inf when a goal was rejected).
    """

    command_rad: np.ndarray
    velocity_rad_s: np.ndarray
    changes: tuple[CommandChange, ...]
    rejected: bool
    max_change_rad: float


def _pass_brake_speed(dist: np.ndarray, amax: np.ndarray, dt_s: float) -> np.ndarray:
    """The pass test's (and the fast path's) speed bound for a joint that ends this tick ``dist``
    from an edge: v**2/(2 amax) + v*dt_s/2 <= dist, solved for v. It over-counts the discrete
    stopping distance from there (by v dt_s - amax dt_s**2 f (1 - f) / 2 >= 0, v = (n + f) amax dt_s),
    so a goal it passes can always stop; on uneven steps too, since the room it leaves is at least
    (v - amax dt_s / 2)**2 / (2 amax) (see :func:`_brake_speed_uneven`; second review)."""
    return amax * (np.sqrt(0.25 * dt_s**2 + 2.0 * np.maximum(dist, 0.0) / amax) - 0.5 * dt_s)


def _brake_speed(dist: np.ndarray, amax: np.ndarray, dt_s: float) -> np.ndarray:
    """Largest speed v for this tick's step from which a joint slowing by amax*dt_s per tick
    covers at most ``dist`` in all, this step included: exactly, on the tick grid.

    With v = (n + f) amax dt_s (n whole, 0 <= f < 1) the steps are v, v - amax dt_s, ... down to
    f amax dt_s, so the distance is amax dt_s**2 ((n + 1) f + n (n + 1) / 2); inverted here. The
    continuous v**2/(2 amax) + v dt_s/2 undercounts it by up to amax dt_s**2 / 8, so a joint
    slewed by it stepped past its edge on the last tick and the range clip then broke the
    acceleration limit (session 11's review). Slowing by amax dt_s from the speed chosen here
    always stays within the next tick's bound, so braking never needs the range clip.
    """
    step = amax * dt_s * dt_s
    d = np.maximum(dist, 0.0) / step
    n = np.floor(0.5 * (np.sqrt(8.0 * d + 1.0) - 1.0))
    n = np.where(0.5 * n * (n + 1.0) > d, n - 1.0, n)              # rounding at a boundary
    f = np.clip((d - 0.5 * n * (n + 1.0)) / (n + 1.0), 0.0, 1.0)
    return amax * dt_s * (n + f)


def _brake_speed_uneven(dist: np.ndarray, amax: np.ndarray, dt_s: float) -> np.ndarray:
    """Largest speed for this tick's step (``dt_s``) from which a joint can still stop within ``dist``
    whatever the lengths of the later steps (a live stream after missed deadlines).

    The clamp lets the velocity change by amax (d_k + d_k+1) / 2 between steps of lengths d_k, d_k+1: the
    time between their middles. So braking at amax puts each step's velocity on one straight line
    through the steps' middles, and a step covers exactly the line's integral over it; the distance
    after this step is then at most (v - amax dt / 2)**2 / (2 amax), for any later steps. In all,
    (v + amax dt / 2)**2 / (2 amax) <= dist, solved for v; or a last step onto the edge slow enough to stop
    after any next step (v <= amax dt / 2). Within amax dt**2 / 8 of
    :func:`_brake_speed`, which is exact only when every later step is dt_s long: after a tick braked
    at that cap, a 10 ms step after a 50 ms one met the edge at 1.6 rad/s and the range clip broke the
    acceleration limit by up to 3x (session 11's review).
    """
    d_ = np.maximum(dist, 0.0)
    # the last step may land on the edge itself when it can stop there on any next step (v <= amax dt / 2):
    # without it a still goal on the edge stayed up to amax dt**2 / 8 short for ever (review)
    return np.maximum(np.sqrt(2.0 * amax * d_) - 0.5 * amax * dt_s, np.minimum(d_ / dt_s, 0.5 * amax * dt_s))


def _edge_brake(at: np.ndarray, v: np.ndarray, limits: JointLimits, amax: np.ndarray, dt_s: float) -> np.ndarray:
    """The pass test's speed cap for a joint arriving at ``at`` with velocity ``v``: room to stop
    before the edge of its range it is heading to."""
    to_edge = np.where(v >= 0, limits.max_rad - at, at - limits.min_rad)
    return _pass_brake_speed(to_edge, amax, dt_s)


_TICK_CONSTANTS: dict = {}
_JIT: list = []                  # [safety_jit module or None], loaded on first use


def _jit():
    """The compiled fast path (safety_jit), or None where numba cannot be loaded."""
    if not _JIT:
        try:
            from robodance.robot import safety_jit
        except Exception:                        # numba missing or broken: the numpy fast path
            safety_jit = None
        _JIT.append(safety_jit)
    return _JIT[0]


def warm_up() -> None:
    """Load (or compile) the compiled fast path now, e.g. before a real-time loop starts."""
    _jit()


def _tick_constants(limits: JointLimits, dt_s: float, accel_dt_s: float) -> tuple:
    """(1/dt, vmax + tol, amax accel_dt + tol, 1/(2 amax), dt/2) for the fast path, cached per
    limits and step."""
    key = (limits, dt_s, accel_dt_s)
    c = _TICK_CONSTANTS.get(key)
    if c is None:
        if len(_TICK_CONSTANTS) > 64:
            _TICK_CONSTANTS.clear()
        a = limits.max_acceleration_rad_s2
        c = _TICK_CONSTANTS[key] = (1.0 / dt_s, limits.max_velocity_rad_s + 1e-9, a * accel_dt_s + 1e-9,
                                    0.5 / a, 0.5 * dt_s)
    return c


def safe_command(
    goal_rad: np.ndarray,
    *,
    previous_rad: np.ndarray,
    previous_velocity_rad_s: np.ndarray,
    dt_s: float,
    limits: JointLimits,
    previous_goal_rad: np.ndarray | None = None,
    previous_dt_s: float | None = None,
    uneven_steps: bool = False,
) -> SafeCommand:
    """Decide the command for one control tick.

    goal_rad: (n,) desired joint positions, rad. previous_rad / previous_velocity_rad_s:
    (n,) the last command and its velocity (rad, rad/s). dt_s: control period, s (> 0).
    Returns the command, always inside [min_rad, max_rad] and finite, whose velocity
    (command - previous) / dt_s stays within the velocity limit and changes by at most
    max_acceleration * dt_s from the previous velocity, and that can always brake to a stop
    before the edge of the range it is heading to (except when the previous command lay
    outside the range, or already moved too fast to stop before its edge: then the range
    wins over the acceleration limit). A goal reachable within the
    limits this tick passes unchanged, so a feasible streamed trajectory goes through
    untouched; any other goal is slewed toward at the limits, braking into it, and every
    joint whose command differs from its goal is reported.

    previous_goal_rad: (n,) the goal of the last tick, when the caller streams a trajectory.
    A slewed joint then brakes into the goal *as it moves* (its velocity estimated as
    (goal - previous goal) / dt_s): it closes the gap and matches the goal's speed, so
    after a transient (a host stall, a jump in the song clock) the command locks back onto
    a feasible trajectory and passes it unchanged again. Without it the goal is taken as
    still, and a joint behind a moving goal keeps a steady lag of about v**2/(2 amax).
    Every limit above holds either way; only the target speed inside them changes.

    previous_dt_s: the time between the last two commands, when the ticks are not evenly
    spaced (a live stream after missed deadlines passes dt_s = the time since the last
    command). The velocity may then change by max_acceleration * (previous_dt_s + dt_s) / 2,
    the time between the middles of the two steps; None means previous_dt_s = dt_s.

    uneven_steps: the caller's steps may differ in length (a live stream after missed deadlines): a
    slewed joint is then braked for the edges in a way that holds whatever the later steps are. Off, the
    braking is exact for steps of dt_s.
    """
    if not dt_s > 0:
        raise ValueError(f"dt_s must be positive, got {dt_s}")
    if previous_dt_s is not None and not previous_dt_s > 0:
        raise ValueError(f"previous_dt_s must be positive, got {previous_dt_s}")
    accel_dt = dt_s if previous_dt_s is None or previous_dt_s == dt_s else 0.5 * (previous_dt_s + dt_s)
    goal = np.asarray(goal_rad, dtype=np.float64)
    prev = np.asarray(previous_rad, dtype=np.float64)
    prev_v = np.asarray(previous_velocity_rad_s, dtype=np.float64)
    n = len(limits.joint_names)
    if goal.shape != (n,) or prev.shape != (n,) or prev_v.shape != (n,):
        raise ValueError(f"expected ({n},) arrays, got goal {goal.shape}, previous {prev.shape}, velocity {prev_v.shape}")
    if previous_goal_rad is not None and np.shape(previous_goal_rad) != (n,):
        raise ValueError(f"expected a ({n},) previous goal, got {np.shape(previous_goal_rad)}")
    # fast path (the common streaming case, once per control tick): every goal in range (checked
    # itself: from a previous command outside the range, "room" alone passed a goal outside it) and
    # reachable within the speed and acceleration limits, with room to brake before the edge
    # it is heading to (v**2/(2 amax) + |v| dt/2 <= distance: the bound of _pass_brake_speed
    # without the square root), passes unchanged. Any NaN fails a comparison.
    # The full path below would pass the same goals; this is only fewer numpy calls (and,
    # where numba loads, one compiled call: safety_jit.fast_pass).
    inv_dt, vmax_tol, adt_tol, inv_2a, half_dt = _tick_constants(limits, dt_s, accel_dt)
    ok = None                                # 1 pass, 0 full path, -1 previous state not finite
    jit = _jit()
    if jit is not None:
        v_fast = np.empty(n)
        try:
            ok = jit.fast_pass(goal, prev, prev_v, limits.min_rad, limits.max_rad, inv_dt, vmax_tol, adt_tol,
                               inv_2a, half_dt, v_fast)
        except TypeError:                        # e.g. a read-only goal array: numpy decides
            ok = None
    if ok is None:
        if not np.isfinite(prev.sum() + prev_v.sum()):      # any NaN or inf makes the sum non-finite
            ok = -1
        else:
            v_fast = (goal - prev) * inv_dt
            av = np.abs(v_fast)
            room = np.where(v_fast >= 0, limits.max_rad - goal, goal - limits.min_rad)
            ok = int(((av <= vmax_tol) & (np.abs(v_fast - prev_v) <= adt_tol)
                      & (av * (av * inv_2a + half_dt) <= room)
                      & (goal >= limits.min_rad) & (goal <= limits.max_rad)).all())
    if ok < 0:
        raise ValueError("previous command or velocity is not finite")
    if ok:
        return SafeCommand(command_rad=goal.copy(), velocity_rad_s=v_fast, changes=(), rejected=False,
                           max_change_rad=0.0)
    return _full_path(goal, prev, prev_v, dt_s, limits, previous_goal_rad, accel_dt, uneven_steps)


def _full_path(goal: np.ndarray, prev: np.ndarray, prev_v: np.ndarray, dt_s: float,
               limits: JointLimits, previous_goal_rad: np.ndarray | None, accel_dt_s: float,
               uneven_steps: bool = False) -> SafeCommand:
    """safe_command for goals the fast path does not pass (see its docstring)."""
    changes: list[CommandChange] = []
    bad = ~np.isfinite(goal)
    rejected = bool(bad.any())
    target = np.where(bad, prev, goal)
    for i in np.flatnonzero(bad):
        changes.append(CommandChange(limits.joint_names[i], "nan", float(goal[i]), float(prev[i])))

    # 1. position range
    clipped = np.clip(target, limits.min_rad, limits.max_rad)
    # 2. pass: a goal reachable this tick within the speed and acceleration limits is
    #    sent as it is (a feasible streamed trajectory goes through untouched).
    vmax, amax = limits.max_velocity_rad_s, limits.max_acceleration_rad_s2
    dv_max = amax * accel_dt_s                   # velocity change allowed this tick
    dist = clipped - prev
    v_want = dist / dt_s
    tol = 1e-9
    v_edge = _edge_brake(clipped, v_want, limits, amax, dt_s)
    passes = ((np.abs(v_want) <= vmax + tol) & (np.abs(v_want - prev_v) <= dv_max + tol)
              & (np.abs(v_want) <= v_edge + tol))
    # 3. slew: otherwise move toward the goal at the limits, capping speed by the
    #    discrete-time braking bound (_brake_speed) so the joint decelerates into the goal
    #    instead of overshooting it.
    #    The edges are braked for from where the command is now, in each direction: a speed v
    #    toward an edge is allowed when the command can still stop before it. (Measured from the
    #    goal, as the pass test above does, a goal on an edge left no room at all and froze the
    #    joint where it was; and the cap guarded the goal's side only, while a moving goal's
    #    term can drive the joint the other way: session 11's review.)
    brake = _brake_speed_uneven if uneven_steps else _brake_speed
    up = np.minimum(vmax, brake(limits.max_rad - prev, amax, dt_s))
    down = np.minimum(vmax, brake(prev - limits.min_rad, amax, dt_s))
    if previous_goal_rad is None:
        v_brake = _brake_speed(np.abs(dist), amax, dt_s)
        v_speed = np.clip(v_want, -np.minimum(v_brake, down), np.minimum(v_brake, up))
    else:
        # a moving goal: brake the velocity *relative* to the goal's (u) over the gap that
        # remains once the goal has moved on this tick; u = 0 gives the lines above
        pg = np.clip(np.asarray(previous_goal_rad, dtype=np.float64), limits.min_rad, limits.max_rad)
        u = np.where(np.isfinite(pg) & ~bad, (clipped - pg) / dt_s, 0.0)
        u = np.clip(u, -vmax, vmax)
        gap = dist - u * dt_s
        w = np.sign(gap) * np.minimum(np.abs(gap) / dt_s, _brake_speed(np.abs(gap), amax, dt_s))
        v_speed = np.clip(u + w, -down, up)
    # From a brakeable state (the last command could stop before its edge) slowing by amax dt
    # stays within these caps, so the acceleration window below always meets them (on even ticks;
    # with uneven_steps, for any steps).
    v = np.clip(v_speed, prev_v - dv_max, prev_v + dv_max)
    v = np.clip(v, -vmax, vmax)
    # The acceleration limit wins over the goal: a joint arriving fast may pass its goal
    # by at most v**2 / (2 amax) before it turns back (always inside the range).
    slew = prev + v * dt_s
    cmd = np.where(passes, clipped, slew)
    # the range always wins (only binds when the previous command was outside it)
    cmd = np.clip(cmd, limits.min_rad, limits.max_rad)
    v = (cmd - prev) / dt_s

    eps = 1e-12
    for i in np.flatnonzero(~bad & (np.abs(cmd - target) > eps)):
        if abs(clipped[i] - target[i]) > eps and abs(cmd[i] - clipped[i]) <= eps:
            kind = "position"
        elif abs(v_want[i]) > vmax[i] + tol:
            kind = "velocity"
        else:
            kind = "acceleration"
        changes.append(CommandChange(limits.joint_names[i], kind, float(target[i]), float(cmd[i])))
    finite_dev = np.abs(cmd - goal)[~bad]
    max_change = float("inf") if rejected else (float(finite_dev.max()) if finite_dev.size else 0.0)
    return SafeCommand(command_rad=cmd, velocity_rad_s=v, changes=tuple(changes), rejected=rejected,
                       max_change_rad=max_change)
