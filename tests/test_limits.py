"""Beat-preserving limit enforcement: property tests (Hypothesis) and known cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robodance.errors import InputError, SafetyError
from robodance.robot.limits import (
    LimitConfig,
    enforce_limits,
    joint_groups_range,
    keyframe_times,
    segment_peaks,
)
from robodance.robot.profile import load_profile
from robodance.types import JointTrajectory

OP3 = load_profile("op3")
STS = load_profile("sts_kit")
MARGIN = math.radians(5.0)


def _arrays(profile):
    lo = np.array([j.min_rad for j in profile.joints])
    hi = np.array([j.max_rad for j in profile.joints])
    m = np.minimum(MARGIN, (hi - lo) / 4)
    v = np.array([j.max_velocity_rad_s for j in profile.joints])
    a = np.array([j.max_acceleration_rad_s2 for j in profile.joints])
    return lo + m, hi - m, v, a


def assert_safe(out: JointTrajectory, profile, rate_hz: float) -> None:
    lo, hi, vmax, amax = _arrays(profile)
    q = out.positions_rad
    assert out.joint_names == profile.joint_names
    assert out.rate_hz == rate_hz
    assert np.all(np.isfinite(q))
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
    if q.shape[0] > 1:
        assert np.all(np.abs(np.diff(q, axis=0)) * rate_hz <= vmax * (1 + 1e-9))
    if q.shape[0] > 2:
        assert np.all(np.abs(np.diff(q, n=2, axis=0)) * rate_hz**2 <= amax * (1 + 1e-9))


def make_traj(profile, *, fps: float, duration_s: float, amp: np.ndarray, freq_hz: np.ndarray,
              phase: np.ndarray | None = None, t0_s: float = 0.0) -> JointTrajectory:
    t = np.arange(int(round(duration_s * fps)) + 1) / fps
    ph = np.zeros(profile.n_joints) if phase is None else phase
    q = np.array(profile.stand_pose_rad) + amp * np.sin(2 * np.pi * freq_hz * t[:, None] + ph)
    return JointTrajectory(profile.joint_names, fps, q, t0_s=t0_s)


def value_at(q: np.ndarray, t0: float, rate: float, t: float) -> np.ndarray:
    f = (t - t0) * rate
    i = min(int(math.floor(f)), q.shape[0] - 2)
    w = f - i
    return q[i] * (1 - w) + q[i + 1] * w


# ------------------------------------------------------------------------------------
# properties
# ------------------------------------------------------------------------------------

@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    fps=st.sampled_from([30.0, 50.0, 60.0]),
    rate_hz=st.sampled_from([50.0, 100.0, 125.0]),
    tempo=st.floats(60.0, 200.0),
    beat_offset=st.floats(0.0, 1.0),
    duration_s=st.floats(0.05, 4.0),
    scale=st.floats(0.0, 2.0),
    t0_s=st.floats(-2.0, 5.0),
    sts=st.booleans(),
    noise=st.floats(0.0, 0.5),
)
def test_output_always_within_limits_and_time_monotonic(seed, fps, rate_hz, tempo, beat_offset, duration_s,
                                                        scale, t0_s, sts, noise):
    prof = STS if sts else OP3
    rng = np.random.default_rng(seed)
    n = prof.n_joints
    tr = make_traj(prof, fps=fps, duration_s=duration_s, amp=scale * rng.uniform(0, 1.5, n),
                   freq_hz=rng.uniform(0.1, 6.0, n), phase=rng.uniform(0, 6.3, n), t0_s=t0_s)
    q = tr.positions_rad + noise * rng.standard_normal(tr.positions_rad.shape)   # jumps, out of range
    tr = JointTrajectory(tr.joint_names, fps, q, t0_s=t0_s)
    beats = t0_s + beat_offset + np.arange(0, 20) * 60.0 / tempo
    out, rep = enforce_limits(tr, prof, beats_s=beats, rate_hz=rate_hz)
    assert_safe(out, prof, rate_hz)
    t = out.times_s
    assert t[0] == pytest.approx(t0_s)
    assert np.all(np.diff(t) > 0)
    span = (tr.n_frames - 1) / fps
    _, _, vmax, amax = _arrays(prof)
    brake_s = float((vmax / amax).max()) + LimitConfig().max_keyframe_interval_s + 2.0 / rate_hz
    assert t[-1] > t0_s + span - 1.0 / rate_hz - 1e-9
    assert t[-1] <= t0_s + span + 1e-9 or t[-1] <= t0_s + span + brake_s   # braking to rest after the end
    assert rep.max_lag_s == 0.0                       # beats kept: nothing fell back to the clamp
    assert not any(c.kind in ("clamp_velocity", "clamp_acceleration") for c in rep.changes)
    assert set(rep.peak_velocity_rad_s) == set(prof.joint_names)
    for c in rep.changes:
        assert c.start_s <= c.end_s and c.joint in prof.joint_names
        if c.kind == "shrink":
            assert 0.0 <= c.amount < 1.0


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), tempo=st.floats(70.0, 180.0), scale=st.floats(0.0, 1.5))
def test_beats_kept_where_feasible(seed, tempo, scale):
    """A keyframe on a beat is exactly the (range-clipped) input there unless its segment was shrunk."""
    rng = np.random.default_rng(seed)
    rate = 100.0
    n = OP3.n_joints
    amp, freq = scale * rng.uniform(0, 1, n), rng.uniform(0.1, 3, n)
    tr = make_traj(OP3, fps=50.0, duration_s=3.0, amp=amp, freq_hz=freq, phase=rng.uniform(0, 6.3, n))
    # beats on the control grid so a sample sits on every beat
    period = round(60.0 / tempo * rate) / rate
    beats = np.round((0.37 + np.arange(10) * period) * rate) / rate
    beats = beats[beats < 2.9]
    out, rep = enforce_limits(tr, OP3, beats_s=beats, rate_hz=rate)
    lo, hi, vmax, amax = _arrays(OP3)
    kept = 0
    for b in beats:
        want = np.clip(value_at(tr.positions_rad, 0.0, 50.0, b), lo, hi)
        got = out.positions_rad[int(round(b * rate))]
        for j, name in enumerate(OP3.joint_names):
            shrunk = any(c.joint == name and c.kind == "shrink" and c.start_s < b <= c.end_s + 1e-12
                         for c in rep.changes)
            if not shrunk:
                assert got[j] == pytest.approx(want[j], abs=1e-9), (name, b)
                kept += 1
    w = 2 * np.pi * freq
    if np.all(amp * w <= 0.5 * vmax) and np.all(amp * w * w <= 0.5 * amax):
        assert kept == len(beats) * n                # slow input: every beat kept on every joint


def test_slow_motion_is_unchanged():
    tr = make_traj(OP3, fps=50.0, duration_s=4.0, amp=np.full(OP3.n_joints, 0.1), freq_hz=np.full(OP3.n_joints, 0.3))
    out, rep = enforce_limits(tr, OP3, beats_s=np.arange(0.25, 4, 0.5), rate_hz=100.0)
    assert not rep.changes
    ref = np.array([value_at(tr.positions_rad, 0.0, 50.0, t) for t in out.times_s])
    err = np.abs(out.positions_rad - ref)
    assert err[10:-10].max() < 5e-4          # the interpolant follows the dance
    assert err.max() < 5e-3                  # first/last keyframe segment: starts and ends at rest
    assert_safe(out, OP3, 100.0)


def test_nan_and_inf_are_rejected():
    tr = make_traj(OP3, fps=50.0, duration_s=1.0, amp=np.zeros(OP3.n_joints), freq_hz=np.ones(OP3.n_joints))
    for bad in (np.nan, np.inf, -np.inf):
        q = tr.positions_rad.copy()
        q[10, 3] = bad
        with pytest.raises(SafetyError, match="non-finite"):
            enforce_limits(JointTrajectory(tr.joint_names, 50.0, q), OP3, beats_s=np.array([0.5]), rate_hz=100.0)
    with pytest.raises(InputError):
        enforce_limits(tr, OP3, beats_s=np.array([0.5, np.nan]), rate_hz=100.0)
    with pytest.raises(InputError):
        enforce_limits(tr, OP3, beats_s=np.array([0.5]), rate_hz=0.0)
    with pytest.raises(SafetyError, match="do not match"):
        enforce_limits(tr, STS, beats_s=np.array([0.5]), rate_hz=100.0)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_nan_anywhere_raises(seed):
    rng = np.random.default_rng(seed)
    q = np.tile(np.array(OP3.stand_pose_rad), (int(rng.integers(1, 80)), 1))
    q[rng.integers(q.shape[0]), rng.integers(q.shape[1])] = np.nan
    with pytest.raises(SafetyError):
        enforce_limits(JointTrajectory(OP3.joint_names, 50.0, q), OP3, beats_s=np.array([]), rate_hz=100.0)


def test_fast_step_is_shrunk_on_the_beat_and_caught_up():
    """An arm flung 1.2 rad within one sub-beat: shrunk, beats kept, caught up afterwards."""
    fps, rate = 50.0, 100.0
    t = np.arange(int(3 * fps) + 1) / fps
    q = np.tile(np.array(OP3.stand_pose_rad), (t.size, 1))
    j = OP3.joint_names.index("l_sho_roll")
    q[t >= 1.0, j] -= 1.2
    out, rep = enforce_limits(JointTrajectory(OP3.joint_names, fps, q), OP3, beats_s=np.arange(0.5, 3, 0.5),
                              rate_hz=rate)
    assert_safe(out, OP3, rate)
    shrinks = [c for c in rep.changes if c.kind == "shrink" and c.joint == "l_sho_roll"]
    assert shrinks and min(c.amount for c in shrinks) < 1.0
    assert rep.max_lag_s == 0.0
    # caught up: holds the target well before the end
    assert out.positions_rad[int(2.0 * rate):, j] == pytest.approx(q[-1, j], abs=1e-9)
    # other joints untouched
    k = OP3.joint_names.index("r_sho_roll")
    assert np.allclose(out.positions_rad[:, k], OP3.stand_pose_rad[k])
    assert rep.peak_acceleration_rad_s2["l_sho_roll"] <= OP3.joint("l_sho_roll").max_acceleration_rad_s2


def test_shrink_keeps_flat_feet_coupling():
    """Legs shrunk together: ank_pitch = hip_pitch + knee survives the limits exactly."""
    fps = 50.0
    t = np.arange(int(4 * fps) + 1) / fps
    q = np.tile(np.array(OP3.stand_pose_rad), (t.size, 1))
    dk = 0.35 * np.sign(np.sin(2 * np.pi * 2.0 * t))        # violent square-wave knee bounce
    for s, sign in (("l", 1.0), ("r", -1.0)):
        kn, hp, ap = (OP3.joint_names.index(f"{s}_{x}") for x in ("knee", "hip_pitch", "ank_pitch"))
        q[:, kn] += sign * dk
        q[:, hp] -= sign * 0.5 * dk
        q[:, ap] = q[:, hp] + q[:, kn]
    out, rep = enforce_limits(JointTrajectory(OP3.joint_names, fps, q), OP3, beats_s=np.arange(0.125, 4, 0.25),
                              rate_hz=100.0)
    assert_safe(out, OP3, 100.0)
    assert any(c.kind == "shrink" and c.joint == "l_knee" for c in rep.changes)
    for s in ("l", "r"):
        kn, hp, ap = (OP3.joint_names.index(f"{s}_{x}") for x in ("knee", "hip_pitch", "ank_pitch"))
        assert np.abs(out.positions_rad[:, ap] - out.positions_rad[:, hp] - out.positions_rad[:, kn]).max() < 1e-9


def test_clamp_baseline_drifts_and_reports_lag():
    """§3 point 3: the per-tick clamp alone loses the beat; the report shows it."""
    fps = 50.0
    n = OP3.n_joints
    tr = make_traj(OP3, fps=fps, duration_s=3.0, amp=np.full(n, 0.6), freq_hz=np.full(n, 2.0))
    beats = np.arange(0.25, 3, 0.5)
    out, rep = enforce_limits(tr, OP3, beats_s=beats, rate_hz=100.0, config=LimitConfig(strategy="clamp"))
    assert rep.max_lag_s > 0.5
    assert any(c.kind in ("clamp_velocity", "clamp_acceleration") for c in rep.changes)
    lo, hi, vmax, _ = _arrays(OP3)
    q = out.positions_rad
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
    assert np.all(np.abs(np.diff(q, axis=0)) * 100.0 <= vmax * (1 + 1e-9))
    out2, rep2 = enforce_limits(tr, OP3, beats_s=beats, rate_hz=100.0)
    assert rep2.max_lag_s == 0.0


def test_reordered_joints_and_single_sample():
    perm = list(reversed(range(OP3.n_joints)))
    names = tuple(OP3.joint_names[i] for i in perm)
    q = np.array(OP3.stand_pose_rad)[perm][None]
    out, rep = enforce_limits(JointTrajectory(names, 50.0, q, t0_s=1.5), OP3, beats_s=np.array([1.0]), rate_hz=100.0)
    assert out.joint_names == OP3.joint_names and out.positions_rad.shape == (1, OP3.n_joints)
    assert np.allclose(out.positions_rad[0], OP3.stand_pose_rad) and out.t0_s == 1.5
    assert not rep.changes


def test_out_of_range_input_is_clipped_with_margin_and_reported():
    q = np.tile(np.array(OP3.stand_pose_rad), (101, 1))
    j = OP3.joint_names.index("head_tilt")
    q[:, j] = 2.0                                              # far beyond +40 deg
    out, rep = enforce_limits(JointTrajectory(OP3.joint_names, 50.0, q), OP3, beats_s=np.array([1.0]), rate_hz=100.0)
    assert np.allclose(out.positions_rad[:, j], OP3.joint("head_tilt").max_rad - MARGIN)
    clips = [c for c in rep.changes if c.kind == "clamp_position"]
    assert len(clips) == 1 and clips[0].joint == "head_tilt"
    assert clips[0].amount == pytest.approx(2.0 - (OP3.joint("head_tilt").max_rad - MARGIN))


# ------------------------------------------------------------------------------------
# building blocks
# ------------------------------------------------------------------------------------

@settings(max_examples=200, deadline=None)
@given(q0=st.floats(-2, 2), m0=st.floats(-5, 5), q1=st.floats(-2, 2), m1=st.floats(-5, 5), h=st.floats(0.01, 1.0))
def test_segment_peaks_match_dense_sampling(q0, m0, q1, m1, h):
    v, a, lo, hi = segment_peaks(np.array(q0), np.array(m0), np.array(q1), np.array(m1), np.array(h))
    s = np.linspace(0, 1, 20001)
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    p = h00 * q0 + h10 * h * m0 + h01 * q1 + h11 * h * m1
    dp = np.gradient(p, s * h)
    ddp = np.gradient(dp, s * h)
    assert float(lo) == pytest.approx(p.min(), abs=1e-6) and float(hi) == pytest.approx(p.max(), abs=1e-6)
    assert float(v) == pytest.approx(np.abs(dp[1:-1]).max(), rel=1e-3, abs=1e-3)
    assert float(a) == pytest.approx(np.abs(ddp[2:-2]).max(), rel=2e-3, abs=1e-2)


def test_keyframe_grid():
    cfg = LimitConfig(subdivisions=4, max_keyframe_interval_s=0.1)
    beats = np.array([0.5, 1.0, 1.5, 1.501, 3.0])
    tau, is_beat = keyframe_times(0.0, 2.0, beats, config=cfg)
    assert tau[0] == 0.0 and tau[-1] == 2.0 and np.all(np.diff(tau) > 0)
    assert np.all(np.diff(tau) <= 0.1 + 1e-12)
    assert np.allclose(tau[is_beat], [0.5, 1.0, 1.5])        # 1.501 too close, 3.0 outside
    slow = keyframe_times(0.0, 4.0, np.array([1.0, 3.0]), config=LimitConfig(max_keyframe_interval_s=10.0))[0]
    assert np.allclose(slow, [0.0, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0])   # 4 subdivisions between beats only


def test_joint_groups_range():
    lo = np.array([j.min_rad for j in OP3.joints])
    hi = np.array([j.max_rad for j in OP3.joints])
    stand = np.array(OP3.stand_pose_rad)
    still = JointTrajectory(OP3.joint_names, 50.0, np.tile(stand, (10, 1)))
    r = joint_groups_range(still, OP3)
    assert set(r) == {"head", "arms", "legs"} and all(v == 0.0 for v in r.values())
    q = np.tile(stand, (3, 1))
    arms = [i for i, j in enumerate(OP3.joints) if j.group == "arms"]
    q[0, arms] = lo[arms] + MARGIN
    q[1, arms] = hi[arms] - MARGIN
    r = joint_groups_range(JointTrajectory(OP3.joint_names, 50.0, q), OP3)
    assert r["arms"] == pytest.approx(1.0)
    q[1, arms] = (lo[arms] + hi[arms]) / 2
    q[2, arms] = q[0, arms]
    r = joint_groups_range(JointTrajectory(OP3.joint_names, 50.0, q), OP3)
    rng = (hi - lo)[arms]
    assert r["arms"] == pytest.approx(np.mean((rng / 2 - MARGIN) / (rng - 2 * MARGIN)))


def test_a_move_shrunk_by_the_limits_still_stops_on_the_beat():
    """A back-and-forth that stops on every beat and asks ~2x the shoulder's speed and acceleration:
    shrunk, it must still stop on the beats (speed minima within a tick), not coast past them.
    Letting a shrunk segment arrive at its beat still moving put the stops 45 ms late here and took
    the dance off the beat on the robot (session 11: robot FK BAS 0.33 -> 0.51 on op3, 0.19 -> 0.45 on
    sts_kit, with the human dance at 0.55)."""
    p = load_profile("op3")
    rate, period = 100.0, 0.5
    t = np.arange(0, 12, 1 / rate)
    beats = np.arange(0, 12.001, period)
    j = p.joint_names.index("l_sho_pitch")
    u = (t % period) / period
    start = 0.9 * (-1.0) ** np.floor(t / period)
    q = np.tile(np.array(p.stand_pose_rad), (t.size, 1))
    q[:, j] = start - 2 * start * (10 * u**3 - 15 * u**4 + 6 * u**5)      # min-jerk from beat to beat
    out, _ = enforce_limits(JointTrajectory(p.joint_names, rate, q), p, beats_s=beats, rate_hz=rate)
    x = out.positions_rad[:, j]
    v = np.abs(np.diff(x)) * rate
    tv = (np.arange(v.size) + 0.5) / rate + out.t0_s
    stops = tv[1:-1][(v[1:-1] <= v[:-2]) & (v[1:-1] <= v[2:])]
    inner = beats[(beats > 1) & (beats < 11)]
    late = np.abs(inner[:, None] - stops[None, :]).min(axis=1)
    assert np.max(late) <= 0.011
    assert np.ptp(x[300:900]) > 0.6            # still a move (1.8 rad asked), not shrunk to nothing
