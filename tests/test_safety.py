"""Property tests of the one safety function every command passes through."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robodance.robot.profile import load_profile
from robodance.robot.safety import JointLimits, safe_command

PROFILE = load_profile("op3")
LIM = JointLimits.from_profile(PROFILE)
N = PROFILE.n_joints

finite = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)
goal_st = st.lists(st.one_of(finite, st.just(float("nan")), st.just(float("inf"))), min_size=N, max_size=N)
dt_st = st.sampled_from([0.002, 0.004, 0.01, 0.02])


def _inside(x):
    return np.clip(x, LIM.min_rad, LIM.max_rad)


prev_goal_st = st.one_of(st.none(), goal_st)       # the streaming callers pass the last goal
prev_dt_st = st.one_of(st.none(), st.floats(0.002, 0.05))   # uneven ticks (a live stream's missed deadlines)


@settings(max_examples=300, deadline=None)
@given(goal=goal_st, prev=st.lists(finite, min_size=N, max_size=N),
       vel=st.lists(st.floats(-3.0, 3.0), min_size=N, max_size=N), dt=dt_st, pg=prev_goal_st)
def test_command_always_finite_inside_range_and_under_speed(goal, prev, vel, dt, pg):
    prev = _inside(np.array(prev))
    vel = np.array(vel)
    r = safe_command(np.array(goal), previous_rad=prev, previous_velocity_rad_s=vel, dt_s=dt, limits=LIM,
                     previous_goal_rad=None if pg is None else np.array(pg))
    assert np.all(np.isfinite(r.command_rad))
    assert np.all(r.command_rad >= LIM.min_rad - 1e-12) and np.all(r.command_rad <= LIM.max_rad + 1e-12)
    assert np.all(np.abs(r.command_rad - prev) <= LIM.max_velocity_rad_s * dt + 1e-9)
    assert r.rejected == (not np.all(np.isfinite(goal)))
    # every joint whose command differs from its goal is reported
    changed = {c.joint for c in r.changes}
    g = np.array(goal)
    for i, name in enumerate(LIM.joint_names):
        if not np.isfinite(g[i]) or abs(r.command_rad[i] - g[i]) > 1e-9:
            assert name in changed


def test_nan_goal_holds_previous_and_is_rejected():
    prev = np.array(PROFILE.stand_pose_rad)
    g = prev.copy()
    g[3] = np.nan
    r = safe_command(g, previous_rad=prev, previous_velocity_rad_s=np.zeros(N), dt_s=0.01, limits=LIM)
    assert r.rejected and r.max_change_rad == float("inf")
    assert r.command_rad[3] == prev[3]
    assert [c.kind for c in r.changes] == ["nan"]


def test_feasible_goal_passes_unchanged():
    prev = np.array(PROFILE.stand_pose_rad)
    g = prev + 0.001
    r = safe_command(g, previous_rad=prev, previous_velocity_rad_s=np.full(N, 0.1), dt_s=0.01, limits=LIM)
    np.testing.assert_allclose(r.command_rad, g)
    assert r.changes == () and r.max_change_rad < 1e-12


@pytest.mark.parametrize("feedforward", [False, True], ids=["still", "last-goal"])
@pytest.mark.parametrize("dt", [0.002, 0.01, 0.02])
def test_step_goal_is_reached_without_overshoot_under_limits(dt, feedforward):
    prev = np.zeros(N)
    v = np.zeros(N)
    goal = np.zeros(N)
    goal[2] = 1.2
    peak = 0.0
    accs = []
    pg = np.zeros(N)                               # the goal stepped from 0 (as a song-clock jump)
    for _ in range(int(3.0 / dt)):
        r = safe_command(goal, previous_rad=prev, previous_velocity_rad_s=v, dt_s=dt, limits=LIM,
                         previous_goal_rad=pg if feedforward else None)
        pg = goal
        accs.append(abs(r.velocity_rad_s[2] - v[2]) / dt)
        prev, v = r.command_rad, r.velocity_rad_s
        peak = max(peak, prev[2])
        assert abs(v[2]) <= LIM.max_velocity_rad_s[2] + 1e-9
    assert prev[2] == pytest.approx(1.2)
    # braking keeps the overshoot small (bounded by v**2 / 2a at the arrival speed)
    assert peak <= 1.2 + 0.05
    # the acceleration limit holds on every tick
    assert np.array(accs).max() <= LIM.max_acceleration_rad_s2[2] * (1 + 1e-6)


@settings(max_examples=300, deadline=None)
@given(goal=st.lists(finite, min_size=N, max_size=N), prev=st.lists(finite, min_size=N, max_size=N),
       vel=st.lists(st.floats(-3.3, 3.3), min_size=N, max_size=N), dt=dt_st, pg=prev_goal_st, pdt=prev_dt_st)
def test_acceleration_limit_holds_inside_the_range(goal, prev, vel, dt, pg, pdt):
    """|v - v_prev| <= amax over the time between the middles of the two steps."""
    prev = _inside(np.array(prev))
    v0 = np.array(vel)
    r = safe_command(np.array(goal), previous_rad=prev, previous_velocity_rad_s=v0, dt_s=dt, limits=LIM,
                     previous_goal_rad=None if pg is None else np.array(pg), previous_dt_s=pdt)
    acc = np.abs(r.velocity_rad_s - v0) / (dt if pdt is None else 0.5 * (dt + pdt))
    # the range may override the acceleration limit only where the command sits on a range edge
    on_edge = (np.abs(r.command_rad - LIM.min_rad) < 1e-12) | (np.abs(r.command_rad - LIM.max_rad) < 1e-12)
    ok = (acc <= LIM.max_acceleration_rad_s2 * (1 + 1e-6) + 1e-6) | on_edge
    # or the goal was feasible this tick and passed unchanged
    passed = np.abs(r.command_rad - np.clip(goal, LIM.min_rad, LIM.max_rad)) < 1e-12
    assert np.all(ok | passed)


def test_moving_goal_behind_a_fast_command_respects_acceleration():
    # reported by the limits engineer: previous -1.0103 at +3 rad/s, goal just ahead
    prev = np.zeros(N)
    v0 = np.zeros(N)
    prev[2], v0[2] = -1.01031688, 3.0
    g = prev.copy()
    g[2] = -1.00858835
    r = safe_command(g, previous_rad=prev, previous_velocity_rad_s=v0, dt_s=0.01, limits=LIM)
    assert abs(r.velocity_rad_s[2] - 3.0) / 0.01 <= LIM.max_acceleration_rad_s2[2] * (1 + 1e-6)
    assert [c.kind for c in r.changes] == ["acceleration"]


@pytest.mark.parametrize("speed", [0.5, 2.0, 3.2])
def test_feasible_streamed_trajectory_passes_untouched(speed):
    t = np.arange(0, 4, 0.01)
    q = np.zeros((len(t), N))
    q[:, 2] = 0.6 * np.sin(2 * np.pi * t * speed / (2 * np.pi * 0.6))  # peak speed = `speed`
    q[:, 2] = np.clip(q[:, 2], -1, 1)
    acc = np.abs(np.diff(q[:, 2], 2)).max() / 0.01**2
    assert acc < LIM.max_acceleration_rad_s2[2]
    prev, v = q[0], np.zeros(N)
    v[2] = (q[1, 2] - q[0, 2]) / 0.01
    for k in range(1, len(t)):
        r = safe_command(q[k], previous_rad=prev, previous_velocity_rad_s=v, dt_s=0.01, limits=LIM)
        assert r.changes == (), (k, r.changes)
        prev, v = r.command_rad, r.velocity_rad_s


def test_out_of_range_goal_is_clamped_and_reported():
    prev = np.array(PROFILE.stand_pose_rad)
    g = prev.copy()
    g[0] = 10.0  # head_pan far beyond its range
    r = safe_command(g, previous_rad=prev, previous_velocity_rad_s=np.zeros(N), dt_s=0.01, limits=LIM)
    assert r.command_rad[0] <= LIM.max_rad[0]
    assert r.max_change_rad > 8.0
    assert r.changes[0].joint == "head_pan"


@pytest.mark.parametrize("feedforward", [False, True], ids=["still", "last-goal"])
@pytest.mark.parametrize("beyond", [0.0, 9.0], ids=["on-the-limit", "far-beyond"])
def test_a_goal_on_or_beyond_a_limit_is_reached(beyond, feedforward):
    """The command slews all the way to the limit (session 11's review: the edge brake was measured
    from the goal, so a goal on the edge left no room and the joint froze where it was)."""
    i = PROFILE.joint_names.index("head_pan")
    prev, v = np.array(PROFILE.stand_pose_rad), np.zeros(N)
    prev[i] = LIM.max_rad[i] - 0.3
    g = prev.copy()
    g[i] = LIM.max_rad[i] + beyond
    for _ in range(300):                          # 3 s at 100 Hz; the slew needs well under 1 s
        r = safe_command(g, previous_rad=prev, previous_velocity_rad_s=v, dt_s=0.01, limits=LIM,
                         previous_goal_rad=g if feedforward else None)
        assert np.all(np.abs(r.velocity_rad_s - v) <= LIM.max_acceleration_rad_s2 * 0.01 * (1 + 1e-6) + 1e-9)
        prev, v = r.command_rad, r.velocity_rad_s
    assert prev[i] == pytest.approx(LIM.max_rad[i], abs=1e-6)
    assert abs(v[i]) < 1e-6


@settings(max_examples=200, deadline=None)
@given(goals=st.lists(st.lists(st.floats(-3.0, 3.0), min_size=N, max_size=N), min_size=2, max_size=12),
       hold=st.integers(1, 30), dt=dt_st, feedforward=st.booleans())
def test_from_rest_inside_the_range_no_tick_breaks_the_acceleration_limit(goals, hold, dt, feedforward):
    """Streamed from rest inside the range, goals anywhere (edges and beyond included) never make
    the clamp break the acceleration limit, not even at an edge (session 11's review: with the
    last goal passed, the edge brake guarded the wrong side and a joint hit its limit at speed)."""
    prev, v, last = _inside(np.zeros(N)), np.zeros(N), None
    for goal in goals:
        g = np.array(goal)
        for _ in range(hold):
            r = safe_command(g, previous_rad=prev, previous_velocity_rad_s=v, dt_s=dt, limits=LIM,
                             previous_goal_rad=last if feedforward else None)
            assert np.all(np.abs(r.velocity_rad_s - v) <= LIM.max_acceleration_rad_s2 * dt * (1 + 1e-6) + 1e-9)
            assert np.all((r.command_rad >= LIM.min_rad) & (r.command_rad <= LIM.max_rad))
            prev, v, last = r.command_rad, r.velocity_rad_s, g


@settings(max_examples=150, deadline=None)
@given(goals=st.lists(st.lists(st.floats(-3.0, 3.0), min_size=N, max_size=N), min_size=2, max_size=8),
       periods=st.lists(st.sampled_from([1, 1, 1, 1, 2, 3, 5]), min_size=20, max_size=120))
def test_uneven_ticks_up_to_max_step_never_break_the_acceleration_limit(goals, periods):
    """The live stream's steps after missed deadlines (1-5 periods, previous_dt_s passed): with
    uneven_steps the clamp brakes for the edges whatever the later steps are. Braked
    exactly for even ticks, a 50 ms step and then a 10 ms one met the edge at 1.6 rad/s and the
    range clip broke the acceleration limit by up to 3x (session 11's review)."""
    prev, v, last, pdt = _inside(np.zeros(N)), np.zeros(N), None, None
    for k, per in enumerate(periods):
        g = np.array(goals[k * len(goals) // len(periods)])
        dt = 0.01 * per
        r = safe_command(g, previous_rad=prev, previous_velocity_rad_s=v, dt_s=dt, limits=LIM,
                         previous_goal_rad=last, previous_dt_s=pdt, uneven_steps=True)
        adt = dt if pdt is None else 0.5 * (dt + pdt)
        assert np.all(np.abs(r.velocity_rad_s - v) <= LIM.max_acceleration_rad_s2 * adt * (1 + 1e-6) + 1e-9)
        prev, v, last, pdt = r.command_rad, r.velocity_rad_s, g, dt


def test_a_long_step_then_a_short_one_at_the_edge():
    """The review's case: r_el 4.9 deg from its lower edge at -0.76 rad/s, goal beyond the edge, a 50 ms
    step then a 10 ms one. With uneven_steps the second step stays within the acceleration limit."""
    j = PROFILE.joint_names.index("r_el")
    prev, v = _inside(np.zeros(N)), np.zeros(N)
    prev[j], v[j] = -1.48594, -0.7565
    g = prev.copy()
    g[j] = -1.7014
    pdt = 0.01
    for dt in (0.05, 0.01, 0.01):
        r = safe_command(g, previous_rad=prev, previous_velocity_rad_s=v, dt_s=dt, limits=LIM, previous_goal_rad=g,
                         previous_dt_s=pdt, uneven_steps=True)
        assert abs(r.velocity_rad_s[j] - v[j]) <= LIM.max_acceleration_rad_s2[j] * 0.5 * (dt + pdt) * (1 + 1e-9)
        prev, v, pdt = r.command_rad, r.velocity_rad_s, dt


def test_a_moving_goal_behind_does_not_drive_the_joint_into_its_edge():
    """head_tilt 4 mm below its upper edge at +0.153 rad/s (it can stop in 1.2 mm); the goal is behind
    it but moved up fast (previous goal -0.49). The moving-goal term pushed the joint on, the edge
    brake guarded the goal's side: it reached the edge at 0.42 rad/s and stopped in one tick,
    42 rad/s**2 against 30 (session 11's review)."""
    j = PROFILE.joint_names.index("head_tilt")
    prev, v = np.array(PROFILE.stand_pose_rad), np.zeros(N)
    prev[j], v[j] = 0.6939, 0.153
    g, pg = prev.copy(), prev.copy()
    g[j], pg[j] = 0.6175, -0.4904
    for _ in range(4):
        r = safe_command(g, previous_rad=prev, previous_velocity_rad_s=v, dt_s=0.01, limits=LIM, previous_goal_rad=pg)
        assert abs(r.velocity_rad_s[j] - v[j]) <= LIM.max_acceleration_rad_s2[j] * 0.01 * (1 + 1e-9)
        assert r.command_rad[j] <= LIM.max_rad[j]
        prev, v, pg = r.command_rad, r.velocity_rad_s, g.copy()


def test_a_goal_outside_the_range_never_passes_from_a_command_outside_it():
    """A previous command below the range and a goal between it and the range: the fast paths took
    "room to brake" from the far edge and passed the goal, outside the range (session 11's review)."""
    import robodance.robot.safety as safety

    i = PROFILE.joint_names.index("head_pan")
    prev = _inside(np.zeros(N))
    prev[i] = LIM.min_rad[i] - 0.02
    g = prev.copy()
    g[i] = LIM.min_rad[i] - 0.019                 # 0.1 rad/s from rest: within every limit but the range
    kw = dict(previous_rad=prev, previous_velocity_rad_s=np.zeros(N), dt_s=0.01, limits=LIM)
    results = [safe_command(g, **kw)]
    with pytest.MonkeyPatch.context() as m:
        m.setattr(safety, "_JIT", [None])         # the numpy fast path
        results.append(safe_command(g, **kw))
    for r in results:
        assert r.command_rad[i] >= LIM.min_rad[i]
        assert r.changes and r.changes[0].joint == "head_pan"


@settings(max_examples=300, deadline=None)
@given(prev=st.lists(st.floats(-1.0, 1.0), min_size=N, max_size=N),
       vel=st.lists(st.floats(-3.0, 3.0), min_size=N, max_size=N),
       step=st.lists(st.floats(-0.05, 0.05), min_size=N, max_size=N), dt=dt_st, pdt=prev_dt_st)
def test_fast_path_decides_as_the_full_path(prev, vel, step, dt, pdt):
    """Goals near the previous command (mostly feasible): the fast path gives exactly what the
    full path gives with the fast path switched off."""
    import robodance.robot.safety as safety

    prev = _inside(np.array(prev))
    vel = np.array(vel)
    goal = prev + np.array(step)
    assert safety._jit() is not None              # the compiled fast path loads (numba comes with librosa)
    kw = dict(previous_rad=prev, previous_velocity_rad_s=vel, dt_s=dt, limits=LIM, previous_dt_s=pdt)
    compiled = safe_command(goal, **kw)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(safety, "_JIT", [None])         # the numpy fast path
        fast = safe_command(goal, **kw)
        never = lambda limits, dt_s, accel_dt_s: (1.0 / dt_s, -1.0, -1.0, 1.0, 0.5 * dt_s)   # noqa: E731
        m.setattr(safety, "_tick_constants", never)
        full = safe_command(goal, **kw)
    for got in (compiled, fast):
        assert np.array_equal(got.command_rad, full.command_rad)
        assert np.allclose(got.velocity_rad_s, full.velocity_rad_s, rtol=0, atol=1e-9)
        assert got.changes == full.changes and got.max_change_rad == full.max_change_rad


def test_compiled_fast_path_edge_inputs():
    """Non-finite previous state is refused, and a read-only goal array (which the compiled
    kernel's signature does not take) is decided by the numpy path, not an error."""
    prev = _inside(np.zeros(N))
    vel = np.zeros(N)
    bad = prev.copy()
    bad[3] = np.inf
    with pytest.raises(ValueError, match="not finite"):
        safe_command(prev, previous_rad=bad, previous_velocity_rad_s=vel, dt_s=0.01, limits=LIM)
    vbad = vel.copy()
    vbad[0] = np.nan
    with pytest.raises(ValueError, match="not finite"):
        safe_command(prev, previous_rad=prev, previous_velocity_rad_s=vbad, dt_s=0.01, limits=LIM)
    goal = prev + 1e-4
    goal.setflags(write=False)
    r = safe_command(goal, previous_rad=prev, previous_velocity_rad_s=vel, dt_s=0.01, limits=LIM)
    assert np.array_equal(r.command_rad, goal) and r.changes == ()
    far = prev + 0.5                         # not reachable in one tick: slewed, reported
    far.setflags(write=False)
    r = safe_command(far, previous_rad=prev, previous_velocity_rad_s=vel, dt_s=0.01, limits=LIM)
    assert r.changes and np.all(np.abs(r.command_rad - prev) < 0.5)


def _track(traj, *, kick_at, kick_rad, feedforward, dt=0.01):
    """Stream ``traj`` ((T, N) rad) through the clamp, the command pushed ``kick_rad`` off at
    tick ``kick_at`` (a transient); returns per tick the number of changed joints, and the command."""
    prev, v, pg = traj[0].copy(), np.zeros(N), None
    changed, cmds = [], []
    for k in range(1, len(traj)):
        if k == kick_at:
            prev = prev + kick_rad
        r = safe_command(traj[k], previous_rad=prev, previous_velocity_rad_s=v, dt_s=dt, limits=LIM,
                         previous_goal_rad=pg if feedforward else None)
        changed.append(len(r.changes))
        cmds.append(r.command_rad)
        prev, v, pg = r.command_rad, r.velocity_rad_s, traj[k]
    return np.array(changed), np.array(cmds)


def _feasible_wave(seconds=12.0, dt=0.01):
    t = np.arange(int(seconds / dt)) * dt
    stand = np.array(PROFILE.stand_pose_rad)
    amp = np.minimum(0.25, 0.8 * np.minimum(stand - LIM.min_rad, LIM.max_rad - stand))
    s = np.clip(t / 2.0, 0.0, 1.0)
    env = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
    return stand[None] + amp[None] * env[:, None] * np.sin(2 * np.pi * 0.8 * t[:, None] + np.linspace(0, np.pi, N))


def test_a_slewed_joint_locks_back_onto_a_moving_feasible_goal():
    """After a 1-degree transient, with the last goal given the clamp catches the moving goal
    and passes the trajectory unchanged again within a fraction of a second; without it the
    joint trails the goal for the rest of the dance."""
    traj = _feasible_wave()
    changed, cmds = _track(traj, kick_at=500, kick_rad=0.02, feedforward=True)
    assert changed[:498].sum() == 0                      # feasible: untouched before the transient
    after = np.flatnonzero(changed[498:])
    assert after.size and after.max() < 50               # re-locked within 0.5 s
    np.testing.assert_array_equal(cmds[-200:], traj[-200:])
    old, old_cmds = _track(traj, kick_at=500, kick_rad=0.02, feedforward=False)
    assert old[-200:].all() and np.abs(old_cmds[-1] - traj[-1]).max() > 0.01


def test_a_still_goal_is_slewed_the_same_with_or_without_the_last_goal():
    prev, v = np.zeros(N), np.zeros(N)
    goal = np.full(N, 0.3)
    a = safe_command(goal, previous_rad=prev, previous_velocity_rad_s=v, dt_s=0.01, limits=LIM)
    b = safe_command(goal, previous_rad=prev, previous_velocity_rad_s=v, dt_s=0.01, limits=LIM,
                     previous_goal_rad=goal.copy())
    np.testing.assert_allclose(a.command_rad, b.command_rad, rtol=0, atol=1e-12)
    assert a.changes == b.changes


@pytest.mark.parametrize("seconds,hinted", [(4.0, True), (20.0, False)])
def test_a_short_song_that_fails_the_arm_range_says_why(seconds, hinted):
    """Songs of 2-6 s cannot sweep half the arms' range: the failed check says the song is too short."""
    from robodance.report import trajectory_checks
    from robodance.types import JointTrajectory, LimitReport

    p = load_profile("op3")
    n = int(seconds * 50) + 1
    still = JointTrajectory(p.joint_names, 50.0, np.tile(np.array(p.stand_pose_rad), (n, 1)))
    (arm,) = [c for c in trajectory_checks(still, p, limit_report=LimitReport(), downbeats_s=np.zeros(0))
              if c.name == "arm_range_fraction"]
    assert arm.status == "FAIL"
    assert ("too short" in arm.detail) == hinted


def test_a_check_that_does_not_pass_never_shows_a_value_on_the_passing_side():
    """A velocity 1.0004x its limit printed 'FAIL 1.0 <= 1.0' (rounded to 3 decimals; review,
    session 12): the shown value rounds away from the limit when the check does not pass."""
    from robodance.report import trajectory_checks
    from robodance.types import JointTrajectory, LimitReport, shown

    p = load_profile("op3")
    rate = 100.0
    q = np.tile(np.array(p.stand_pose_rad), (200, 1))
    j = p.joint_names.index("l_el")
    v = 1.0004 * p.joints[j].max_velocity_rad_s
    q[100:, j] += v / rate * np.arange(1, 101)          # one ramp at 1.0004x the velocity limit
    checks = {c.name: c for c in trajectory_checks(JointTrajectory(p.joint_names, rate, q), p,
                                                   limit_report=LimitReport(), downbeats_s=np.zeros(0))}
    vel = checks["velocity_limits"]
    assert vel.status == "FAIL" and vel.value > vel.limit
    assert shown(0.03486, 0.0349, passing=False, bound="min") < 0.0349
    assert shown(0.034907, 0.0349, passing=True, bound="min") >= 0.0349
    assert shown(1e-6, 0.0, passing=False) > 0.0


def test_a_bar_without_motion_is_named_by_its_time():
    """bars_without_motion said how many bars held still but not where (QA, session 12)."""
    from robodance.report import trajectory_checks
    from robodance.types import JointTrajectory, LimitReport

    p = load_profile("op3")
    rate = 50.0
    t = np.arange(0, 8, 1 / rate)
    q = np.tile(np.array(p.stand_pose_rad), (t.size, 1))
    j = p.joint_names.index("l_sho_pitch")
    q[:, j] += 0.3 * np.sin(2 * np.pi * t) * ((t < 4.0) | (t >= 6.0))     # still from 4 s to 6 s
    tr = JointTrajectory(p.joint_names, rate, q)
    (bars,) = [c for c in trajectory_checks(tr, p, limit_report=LimitReport(), downbeats_s=np.arange(0, 8.01, 2.0))
               if c.name == "bars_without_motion"]
    assert bars.status == "FAIL" and bars.value == 1
    assert "the first starts at t = 4.00 s" in bars.detail


def test_motion_accents_are_found_on_the_beats_and_not_half_a_tick_late():
    """report.accents_on_beats: a joint that stops on every beat has its accents there; the same
    motion 60 ms late has none within the 50 ms tolerance (the beat_accents_kept check)."""
    from robodance.report import accents_on_beats
    from robodance.types import JointTrajectory

    rate, period = 100.0, 0.5
    t = np.arange(0, 10, 1 / rate)
    beats = np.arange(1.0, 9.01, period)
    q = np.zeros((t.size, N))
    q[:, 2] = 0.3 * np.cos(np.pi * t / period)              # at rest on every beat
    on = accents_on_beats(JointTrajectory(PROFILE.joint_names, rate, q), beats)
    assert on.all()
    late = accents_on_beats(JointTrajectory(PROFILE.joint_names, rate, q, t0_s=0.06), beats)
    assert not late.any()
    noise = 1e-12 * np.random.default_rng(0).standard_normal(q.shape)      # a still hold, rounding noise
    assert not accents_on_beats(JointTrajectory(PROFILE.joint_names, rate, noise), beats).any()


def test_uneven_steps_still_reach_a_goal_on_the_edge():
    """With uneven_steps a still goal on the range edge is reached (the bound alone left the joint up to
    amax dt**2 / 8 short for ever, and the live stop loops ran out their time: review)."""
    i = PROFILE.joint_names.index("head_pan")
    prev, v = _inside(np.zeros(N)), np.zeros(N)
    prev[i] = LIM.max_rad[i] - 0.2
    g = prev.copy()
    g[i] = LIM.max_rad[i]
    for _ in range(100):
        r = safe_command(g, previous_rad=prev, previous_velocity_rad_s=v, dt_s=0.01, limits=LIM, previous_goal_rad=g,
                         uneven_steps=True)
        prev, v = r.command_rad, r.velocity_rad_s
    assert prev[i] == LIM.max_rad[i] and v[i] == 0.0


def test_a_report_of_a_non_finite_trajectory_fails_it_without_crashing(short_song):
    """build_report on a trajectory with a NaN: the finite check FAILs (the accent check crashed with
    StopIteration looking for beat_lag_s, which a non-finite trajectory does not get: review)."""
    from dataclasses import replace

    from robodance.pipeline import make_dance
    from robodance.report import build_report

    d = make_dance(short_song, seed=0)
    q = d.trajectory.positions_rad.copy()
    q[10, 3] = np.nan
    rep = build_report(replace(d, trajectory=replace(d.trajectory, positions_rad=q)))
    assert rep.verdict == "FAIL" and [c.name for c in rep.checks if c.status == "FAIL"] == ["finite"]
