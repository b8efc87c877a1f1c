"""robodance.sim.simulate: standing, falling, self-collision, determinism, rate checks."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from robodance.errors import ProfileError, SimulationError
from robodance.robot.profile import load_profile
from robodance.sim.demo import arm_dance, hold
from robodance.sim.simulate import load_model, support_margin, simulate
from robodance.types import JointTrajectory

ROBOTS = ["op3", "sts_kit"]
RATE_HZ = 100.0


@pytest.fixture(scope="module", params=ROBOTS)
def profile(request):
    return load_profile(request.param)


def _pose(profile, **deg):
    q = np.array(profile.stand_pose_rad)
    for name, v in deg.items():
        q[profile.joint_names.index(name)] = math.radians(v)
    return q


def test_standing_still_passes_every_check(profile):
    """10 s in the profile's stand pose on a free base, no support: every check PASSes."""
    res = simulate(hold(profile, duration_s=10.0, rate_hz=RATE_HZ), profile, settle_s=0.5)
    bad = [(c.name, c.status, c.value, c.detail) for c in res.checks if c.status != "PASS"]
    assert not bad, bad
    assert res.verdict == "PASS"
    names = {c.name for c in res.checks}
    assert {"fall", "tilt_max_deg", "self_collision", "joint_limit", "torque_saturation", "tracking_rms_rad",
            "tracking_max_rad", "foot_slip_m", "com_margin_m"} <= names
    assert res.joint_positions_rad.shape == (1000, profile.n_joints)
    assert res.qpos.shape[0] == res.n_preroll + 1000 == res.state_times_s.shape[0]
    assert res.torso_height_m.shape == res.torso_tilt_rad.shape == (res.qpos.shape[0],)
    # the torso stays at its stand height and the CoM well inside the feet
    assert abs(res.torso_height_m[-1] - res.stand_height_m) < 0.01
    assert res.check("com_margin_m").value > 0.02
    assert res.realtime_factor > 0 and res.wall_time_s > 0


def test_arm_dance_keeps_the_robot_standing(profile):
    traj = arm_dance(profile, duration_s=8.0, rate_hz=RATE_HZ, tempo_bpm=120.0)
    res = simulate(traj, profile, settle_s=0.5)
    bad = [(c.name, c.status, c.value, c.detail) for c in res.checks if c.status != "PASS"]
    assert not bad, bad       # the demo dance is feasible: even safe_command leaves it alone
    # the arms really moved
    j = profile.joint_names.index("l_sho_pitch")
    assert np.ptp(res.joint_positions_rad[:, j]) > 0.3


def test_slamming_the_hips_throws_the_robot_over(profile):
    bent = _pose(profile, l_hip_pitch=-72, r_hip_pitch=72, l_knee=0, r_knee=0, l_ank_pitch=0, r_ank_pitch=0)
    pos = np.tile(np.array(profile.stand_pose_rad), (300, 1))
    pos[20:] = bent
    res = simulate(JointTrajectory(profile.joint_names, RATE_HZ, pos), profile, settle_s=0.3)
    assert res.check("fall").status == "FAIL"
    assert "fell at t" in res.check("fall").detail
    assert res.verdict == "FAIL"
    assert res.torso_tilt_rad.max() > math.radians(45)


def test_forearm_into_the_torso_is_a_self_collision(profile):
    pose = _pose(profile, l_sho_pitch=0, l_sho_roll=89, l_el=-89)
    res = simulate(hold(profile, pose, duration_s=1.5, rate_hz=RATE_HZ), profile, settle_s=0.2)
    c = res.check("self_collision")
    assert c.status == "FAIL", c
    assert "l_el_link" in c.detail


def test_same_seed_same_result_other_seed_differs():
    p = load_profile("op3")
    traj = arm_dance(p, duration_s=2.0, rate_hz=RATE_HZ)
    a = simulate(traj, p, seed=3, settle_s=0.2)
    b = simulate(traj, p, seed=3, settle_s=0.2)
    c = simulate(traj, p, seed=4, settle_s=0.2)
    assert np.array_equal(a.qpos, b.qpos)
    assert a.checks == b.checks
    assert not np.array_equal(a.qpos, c.qpos)


def test_any_control_rate_runs_a_whole_number_of_physics_steps():
    p = load_profile("op3")
    nominal = float(load_model(p).opt.timestep)
    for rate in (30.0, 60.0, 125.0, 250.0, 50.0, 200.0):
        res = simulate(hold(p, duration_s=0.5, rate_hz=rate), p, settle_s=0.0)
        assert res.rate_hz == rate and res.joint_positions_rad.shape[0] == int(0.5 * rate)
        steps = 1.0 / (rate * res.timestep_s)
        assert abs(steps - round(steps)) < 1e-9 and res.timestep_s <= nominal * (1 + 1e-4)
        assert res.timestep_s > nominal / 2 or rate > 1 / nominal
        assert res.timestep_s <= nominal * (1 + 1e-4)
    for bad in (0.0, -10.0, float("nan"), 5000.0):
        with pytest.raises(SimulationError):
            simulate(JointTrajectory(p.joint_names, bad, np.zeros((3, p.n_joints))), p, settle_s=0.0)


def test_joint_order_is_taken_from_the_names():
    p = load_profile("sts_kit")
    traj = arm_dance(p, duration_s=1.0, rate_hz=RATE_HZ)
    perm = np.random.default_rng(0).permutation(p.n_joints)
    shuffled = JointTrajectory(tuple(traj.joint_names[i] for i in perm), RATE_HZ, traj.positions_rad[:, perm])
    a = simulate(traj, p, settle_s=0.1)
    b = simulate(shuffled, p, settle_s=0.1)
    assert np.array_equal(a.qpos, b.qpos)
    wrong = JointTrajectory(("head_pan",) + traj.joint_names[1:-1] + ("tail",), RATE_HZ, traj.positions_rad)
    with pytest.raises(SimulationError, match="unknown"):
        simulate(wrong, p, settle_s=0.1)


def test_commands_go_through_the_safety_function():
    """A jump beyond the velocity limit is slewed (WARN); one the clamp must change by more than the
    profile's bound FAILs, as the live stream would stop there; NaN goals are held and FAIL."""
    p = load_profile("op3")
    j = p.joint_names.index("head_pan")
    pos = np.tile(np.array(p.stand_pose_rad), (100, 1))
    pos[50:, j] = p.stand_pose_rad[j] + 0.15          # 8.6 deg: 15 rad/s in one tick, within the 10 deg bound
    res = simulate(JointTrajectory(p.joint_names, RATE_HZ, pos), p, settle_s=0.0)
    vel = np.diff(res.commanded_rad[:, j]) * RATE_HZ
    assert np.abs(vel).max() <= p.joint("head_pan").max_velocity_rad_s + 1e-9
    assert res.check("safety_clamps").status == "WARN"
    assert any(c.joint == "head_pan" and c.kind.startswith("clamp") for c in res.safety_changes)
    pos[50:, j] = 1.2
    res = simulate(JointTrajectory(p.joint_names, RATE_HZ, pos), p, settle_s=0.0)
    assert res.check("safety_clamps").status == "FAIL"
    assert "live play would stop at t = 0.4" in res.check("safety_clamps").detail    # the jump, less the command lead
    assert "the clamp moves head_pan by 68.6 deg" in res.check("safety_clamps").detail
    pos[60:70, j] = np.nan
    res = simulate(JointTrajectory(p.joint_names, RATE_HZ, pos), p, settle_s=0.0)
    assert res.check("safety_clamps").status == "FAIL"
    assert np.isfinite(res.commanded_rad).all()


def test_the_clamp_bound_failure_names_the_first_tick_over_it():
    """A ramp at 5 rad/s against 3.3: the lag passes the 10 deg bound at t = 0.50 s and peaks at 0.70 s;
    live play stops at the first, so the report names it (it named the largest: review)."""
    p = load_profile("op3")
    j = p.joint_names.index("head_pan")
    pos = np.tile(np.array(p.stand_pose_rad), (200, 1))
    pos[:, j] = p.stand_pose_rad[j] + np.clip((np.arange(200) - 50) / RATE_HZ, 0, 0.25) * 5.0
    res = simulate(JointTrajectory(p.joint_names, RATE_HZ, pos), p, settle_s=0.0)
    c = res.check("safety_clamps")
    assert c.status == "FAIL" and "stop at t = 0.50 s" in c.detail and "at most 33.8 deg" in c.detail


def test_missing_model_and_bad_settle_raise(tmp_path):
    p = load_profile("op3")
    gone = replace(p, mjcf=str(tmp_path / "nope.xml"))
    with pytest.raises(ProfileError, match="not found"):
        simulate(hold(p, duration_s=0.1, rate_hz=RATE_HZ), gone, settle_s=0.0)
    with pytest.raises(SimulationError, match="settle_s"):
        simulate(hold(p, duration_s=0.1, rate_hz=RATE_HZ), p, settle_s=-1.0)


def test_diverging_model_raises(tmp_path):
    """An absurdly stiff actuator with explicit Euler integration blows up -> SimulationError."""
    p = load_profile("op3")
    xml = p.mjcf_path().read_text()
    xml = xml.replace('integrator="implicitfast"', 'integrator="Euler"').replace('kp="21.1"', 'kp="1e9"')
    xml = xml.replace('forcerange="-4.1 4.1"', 'forcerange="-1e12 1e12"').replace('armature="0.045"', 'armature="0"')
    xml = xml.replace('damping="1.084"', 'damping="0"')
    f = tmp_path / "unstable.xml"
    f.write_text(xml)
    with pytest.raises(SimulationError, match="diverged"):
        simulate(arm_dance(p, duration_s=2.0, rate_hz=RATE_HZ), replace(p, mjcf=str(f)), settle_s=0.2)


def test_support_margin_geometry():
    sq = np.array([[[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [9, 9]]], float)
    ok = np.array([[True, True, True, True, True, False]])
    m = support_margin(np.repeat(sq, 3, 0), np.repeat(ok, 3, 0), np.array([[0.5, 0.5], [0.9, 0.5], [1.5, 0.5]]))
    np.testing.assert_allclose(m, [0.5, 0.1, -0.5], atol=1e-12)
    # a segment, a single point, nothing
    seg = np.array([[[0, 0], [1, 0], [0.5, 0]]], float)
    assert math.isclose(support_margin(seg, np.ones((1, 3), bool), np.array([[0.5, 0.2]]))[0], -0.2, abs_tol=1e-12)
    pt = np.zeros((1, 2, 2))
    assert math.isclose(support_margin(pt, np.array([[True, False]]), np.array([[3.0, 4.0]]))[0], -5.0)
    assert support_margin(pt, np.zeros((1, 2), bool), np.array([[0.0, 0.0]]))[0] == -np.inf


def test_support_margin_matches_scipy_hull():
    from scipy.spatial import ConvexHull

    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.1, 0.1, (200, 8, 2))
    ok = rng.uniform(size=(200, 8)) > 0.25
    ok[:, :3] = True
    com = rng.uniform(-0.12, 0.12, (200, 2))
    got = support_margin(pts, ok, com)
    for k in range(200):
        hull = ConvexHull(pts[k][ok[k]])
        want = np.min(-(hull.equations[:, :2] @ com[k] + hull.equations[:, 2]))
        assert math.isclose(got[k], want, abs_tol=1e-9), k


def test_commanding_ahead_by_the_profiles_lead_puts_the_robot_on_time(profile):
    """Position servos trail their goals: with the profile's command lead the simulated joints
    follow the trajectory on its own times far closer than with none (commands are the
    trajectory shifted by whole ticks, held at the end)."""
    traj = arm_dance(profile, duration_s=6.0, rate_hz=RATE_HZ, tempo_bpm=120.0)
    lead = profile.bus.command_lead_s
    assert lead > 0
    on_time, late = (simulate(traj, profile, settle_s=0.3, lead_s=x) for x in (None, 0.0))
    n_lead = round(lead * RATE_HZ)
    assert on_time.command_lead_s == pytest.approx(n_lead / RATE_HZ) and late.command_lead_s == 0.0
    q = traj.positions_rad
    assert np.allclose(on_time.commanded_rad[:-n_lead], q[n_lead:], atol=1e-12)    # the clamp left it alone
    assert np.allclose(on_time.commanded_rad[-n_lead:], q[-1], atol=1e-12)

    def rms(res):        # row k: the state at the end of tick k, the time of sample k + 1
        return float(np.sqrt(np.mean((res.joint_positions_rad[:-1] - q[1:]) ** 2)))

    assert rms(on_time) < 0.6 * rms(late)
    with pytest.raises(SimulationError, match="lead_s"):
        simulate(traj, profile, settle_s=0.3, lead_s=-0.1)


def test_foot_slip_is_the_furthest_a_planted_foot_moved_not_its_jitter():
    """A foot jittering on the floor for a long song has not slipped (the summed path did and grew
    with the song's length: every 8-minute dance failed); a foot dragged 8 cm has, also when its
    contact chatters 30 ms at a time (restarting the stance at each chatter hid it: review); a foot
    that steps, quick (120 ms in the air) or slow, has not."""
    from robodance.sim.simulate import _stance_slip

    dt = 0.01
    rng = np.random.default_rng(0)
    k = 48000                                            # 8 minutes at 100 Hz
    on = np.ones((k, 2), bool)
    xy = 0.0005 * rng.standard_normal((k, 2, 2))
    assert _stance_slip(on, xy, dt=dt).max() < 0.004
    chatter = np.ones((400, 2), bool)                    # dragged 8 cm, off the floor 30 ms every 250 ms
    drag = np.zeros((400, 2, 2))
    drag[:, 0, 0] = np.linspace(0.0, 0.08, 400)
    for i in range(25, 400, 25):
        chatter[i:i + 3, 0] = False
    assert 0.06 < _stance_slip(chatter, drag, dt=dt)[0] <= 0.08      # the drift on the floor, not in the air
    for air in (12, 50):                                 # a tap (120 ms) and a step (0.5 s), landing 6 cm on
        step = np.zeros((300, 2, 2))
        step[100 + air:, 1, 0] = 0.06
        lift = np.ones((300, 2), bool)
        lift[100:100 + air, 1] = False
        assert _stance_slip(lift, step, dt=dt)[1] == pytest.approx(0.0)
    # the bridge is in seconds: at 50 Hz the same 30 ms chatter (2 rows) is still bridged
    half = _stance_slip(chatter[::2], drag[::2], dt=0.02)[0]
    assert half > 0.05


def test_servos_weaker_than_the_model_limit_the_simulated_torque():
    """An AX-12A (1.5 N*m) profile on the OP3 model (4.1 N*m actuators) was simulated with the
    model's torque and passed torque checks its servos would fail."""
    p = load_profile("op3")
    ax = replace(p, joints=tuple(replace(j, servo_model="AX-12A") for j in p.joints))
    traj = arm_dance(p, duration_s=6.0, rate_hz=RATE_HZ, tempo_bpm=120.0)
    strong = simulate(traj, p, settle_s=0.5)
    weak = simulate(traj, ax, settle_s=0.5)
    assert strong.torque_note == ""
    assert "all 20 joints limited to the AX-12A stall torque, 1.5 N*m" in weak.torque_note
    sat_strong, sat_weak = strong.check("torque_saturation").value, weak.check("torque_saturation").value
    assert sat_weak > sat_strong + 0.05, (sat_strong, sat_weak)
    # the shared compiled model (the cache entry simulate uses) is unchanged: the OP3 again, after
    # the weak one, simulates exactly as before
    again = simulate(traj, p, settle_s=0.5)
    assert again.check("torque_saturation").value == sat_strong
    np.testing.assert_array_equal(again.joint_positions_rad, strong.joint_positions_rad)
    w210 = replace(p, joints=tuple(replace(j, servo_model="XM430-W210") if j.group == "head" else j
                                   for j in p.joints))
    res = simulate(hold(p, duration_s=1.0, rate_hz=RATE_HZ), w210, settle_s=0.2)
    assert res.torque_note == "the XM430-W210 stall torque is not in robodance's servo tables: head_pan, " \
                              "head_tilt keep the model's torque limit"
    # measured against the model's limit, the torque check cannot PASS (QA, session 12: an SCS0009
    # micro servo on the model's 2.94 N*m joints did)
    sat = res.check("torque_saturation")
    assert sat.status == "WARN" and "XM430-W210 stall torque is not in robodance's servo tables" in sat.detail
    assert simulate(hold(p, duration_s=1.0, rate_hz=RATE_HZ), p, settle_s=0.2).check("torque_saturation").status \
        == "PASS"


def test_a_time_before_the_song_says_which_part_of_the_run_it_is():
    """A fall "at t = -1.51 s" was unexplained (the settle and the ramp run before the song)."""
    from robodance.sim.simulate import _at

    times = (np.arange(10) - 6 + 1) * 0.5                     # settle 2, ramp 2, lead 2 ticks, then the song
    said = [_at(k, times, 2, 2, 6) for k in range(10)]
    assert "settle" in said[1] and "ramp" in said[3] and "lead-in" in said[5]
    assert said[6] == "at t = 0.50 s" and "(" not in said[9]


def test_the_simulation_ramps_as_the_robot_does(profile):
    """The ramp from the stand pose to the first frame is the live stream's plan
    (robodance.robot.ramp: minimum jerk, the profile's ramp speed, inside the limits), so
    check validates the ramp the robot makes (it had its own cosine ramp until session 12)."""
    from robodance.robot.ramp import ramp_duration_s, ramp_steps
    from robodance.robot.safety import JointLimits

    traj = hold(profile, duration_s=1.0, rate_hz=RATE_HZ)
    first = _pose(profile, l_sho_roll=math.degrees(profile.stand_pose_rad[profile.joint_names.index("l_sho_roll")]) - 20)
    traj = replace(traj, positions_rad=np.repeat(first[None], traj.n_frames, axis=0))
    res = simulate(traj, profile, settle_s=0.2)
    want = ramp_steps(ramp_duration_s(np.array(profile.stand_pose_rad), first, JointLimits.from_profile(profile),
                                      profile.bus.ramp_speed_rad_s), RATE_HZ) / RATE_HZ
    assert res.ramp_s == pytest.approx(want)
    assert want > 1.0                        # 20 deg at 0.3 rad/s: more than the 0.5 s floor
