"""The whole live path (play_on_port) over the in-process emulated bus, both robots, the
other protocols, and every fault ending in the safe stop within two control periods
with the right exit code and a whole run log / calibration file."""

from __future__ import annotations

import json
from pathlib import Path
import math
import os
from types import SimpleNamespace

import numpy as np
import pytest

from robodance.cli_hardware import play_on_port
from robodance.hardware import calibration
from robodance.hardware.audio_out import ClockPlayer
from robodance.hardware.clock import VirtualClock
from robodance.hardware.emulator import EmulatedBus, EmulatedSerial, Fault
from robodance.hardware.live import EXIT_SAFETY
from robodance.robot.profile import load_profile, parse_profile
from robodance.types import JointTrajectory

RATE = 100.0


@pytest.fixture(autouse=True)
def _calibration_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBODANCE_CALIBRATION_DIR", str(tmp_path / "cal"))


def wave(profile, *, seconds=2.0, rate=RATE, amp_rad=0.15, freq_hz=0.5):
    """A smooth dance around the stand pose, inside the limits."""
    t = np.arange(int(seconds * rate)) / rate
    lo = np.array([j.min_rad for j in profile.joints])
    hi = np.array([j.max_rad for j in profile.joints])
    phase = np.linspace(0, math.pi, profile.n_joints)
    pos = np.array(profile.stand_pose_rad)[None] + amp_rad * np.sin(2 * math.pi * freq_hz * t[:, None] + phase[None])
    return JointTrajectory(profile.joint_names, rate, np.clip(pos, lo + 0.01, hi - 0.01))


class Rig:
    """An emulated robot on a virtual clock, and a play_on_port call against it."""

    def __init__(self, profile, *, faults="", pose_rad=None, tmp_path=None):
        self.profile = profile
        self.clock = VirtualClock()
        self.emu = EmulatedBus.from_profile(profile, clock=self.clock, faults=Fault.parse(faults), pose_rad=pose_rad)
        self.ser = EmulatedSerial(self.emu)
        self.log_path = str(tmp_path / "run.json") if tmp_path is not None else None

    def play(self, trajectory, *, stop_flag=None, **args):
        a = SimpleNamespace(port="emulated", baud=None, rate_hz=None, no_audio=True, log=self.log_path,
                            robot=self.profile.name, calibration=None)
        for k, v in args.items():
            setattr(a, k, v)
        dance = SimpleNamespace(trajectory=trajectory, profile=self.profile, audio_path=None)
        return play_on_port(a, dance, serial_factory=lambda *x: self.ser, clock=self.clock,
                            player=ClockPlayer(self.clock), stop_flag=stop_flag)

    def runlog(self):
        with open(self.log_path) as f:
            return json.load(f)


def present_joint(rig):
    from robodance.hardware.joint_map import JointMap

    jm = JointMap.from_profile(rig.profile)
    ticks = np.array([rig.emu.servo(j.servo_id).present for j in rig.profile.joints])
    return jm.from_ticks(np.rint(ticks).astype(int))


@pytest.mark.parametrize("robot", ["op3", "sts_kit"])
def test_play_on_port_dances_and_holds(robot, tmp_path):
    p = load_profile(robot)
    start = np.clip(np.array(p.stand_pose_rad) + 0.3, [j.min_rad for j in p.joints], [j.max_rad for j in p.joints])
    rig = Rig(p, pose_rad=start, tmp_path=tmp_path)
    traj = wave(p)
    assert rig.play(traj) == 0
    log = rig.runlog()
    s = log["summary"]
    assert s["reason"] == "completed" and s["exit_code"] == 0 and s["missed_deadlines"] == 0
    assert s["dance_ticks"] >= traj.n_frames
    # streaming settings reached the servos
    for j in p.joints:
        sv = rig.emu.servo(j.servo_id)
        assert sv.mem[sv.model.reg("return_delay").addr] == 0 and sv.torque       # on_stop = hold
    # the ramp started from where the robot stood, not from frame 0
    cmd = np.array(log["ticks"]["commanded_rad"], dtype=float)
    phase = np.array(log["ticks"]["phase"])
    assert np.max(np.abs(cmd[0] - start)) < 0.05
    # commands respect the velocity limit; the servos tracked them
    vmax = np.array([j.max_velocity_rad_s for j in p.joints])
    assert np.all(np.abs(np.diff(cmd, axis=0)) <= vmax * (1 / RATE) + 1e-9)
    pres = np.array([[np.nan if v is None else v for v in r] for r in log["ticks"]["present_rad"]])
    dance = phase == 1
    err = np.abs(pres[1:][dance[1:]] - cmd[:-1][dance[1:]])
    assert np.nanmax(err) < math.radians(2.0)
    np.testing.assert_allclose(present_joint(rig), traj.positions_rad[-1], atol=math.radians(0.5))
    # an X-series watchdog was armed during the run and disarmed for the hold
    if robot == "op3":
        assert all(rig.emu.servo(j.servo_id).mem[98] == 0 for j in p.joints)
        assert not any(rig.emu.servo(j.servo_id).watchdog_tripped for j in p.joints)


def test_the_ramp_is_the_plan_the_simulation_checks(tmp_path):
    """Live ramps from the present pose with robodance.robot.ramp, the plan the simulation ramps
    with from its stand pose (until session 12 the simulation used its own cosine ramp at a
    quarter of each joint's velocity limit, so check validated a ramp the robot did not make)."""
    from robodance.robot.ramp import ramp_duration_s, ramp_goals, ramp_steps
    from robodance.robot.safety import JointLimits

    p = load_profile("op3")
    rig = Rig(p, pose_rad=np.array(p.stand_pose_rad), tmp_path=tmp_path)
    traj = wave(p, seconds=0.5, amp_rad=0.3)
    assert rig.play(traj) == 0
    ticks = rig.runlog()["ticks"]
    phase = np.array(ticks["phase"])
    cmd = np.array(ticks["commanded_rad"], dtype=float)[phase == 0]
    start = np.array(ticks["present_rad"], dtype=float)[phase == 0][0]
    target = traj.positions_rad[0]
    n = ramp_steps(ramp_duration_s(start, target, JointLimits.from_profile(p), p.bus.ramp_speed_rad_s), RATE)
    np.testing.assert_allclose(cmd[:n], ramp_goals(start, target, n), atol=5e-6)   # the log keeps 6 decimals


@pytest.mark.parametrize("ramp_speed", [2.0, 10.0])
def test_a_fast_ramp_stays_between_its_start_and_target_within_the_limits(ramp_speed, tmp_path):
    """A ramp speed above what the joints can do is slowed to their limits: the minimum-jerk curve
    then passes the clamp unchanged instead of being slewed and overshooting when it brakes (19 deg
    on the op3's knees at 2 rad/s from the zero pose)."""
    import dataclasses

    p = load_profile("op3")
    p = dataclasses.replace(p, bus=dataclasses.replace(p.bus, ramp_speed_rad_s=ramp_speed))
    start = np.zeros(p.n_joints)
    rig = Rig(p, pose_rad=start, tmp_path=tmp_path)
    traj = wave(p, seconds=0.5, amp_rad=0.0)
    assert rig.play(traj) == 0
    log = rig.runlog()
    cmd = np.array(log["ticks"]["commanded_rad"], dtype=float)
    ramp = cmd[np.array(log["ticks"]["phase"]) == 0]
    target = traj.positions_rad[0]
    lo, hi = np.minimum(start, target), np.maximum(start, target)
    assert np.all(ramp >= lo - 1e-6) and np.all(ramp <= hi + 1e-6)
    vmax = np.array([j.max_velocity_rad_s for j in p.joints])
    assert np.all(np.abs(np.diff(ramp, axis=0)) <= vmax / RATE + 1e-9)


def _run_with_fault(spec, tmp_path, robot="op3", **kw):
    p = load_profile(robot)
    rig = Rig(p, faults=spec, tmp_path=tmp_path)
    cal_path = calibration.default_path(p.name)
    cal_path.parent.mkdir(parents=True)
    calibration.save(cal_path, p, {j.name: 0.0 for j in p.joints})
    cal_before = cal_path.read_bytes()
    code = rig.play(wave(p, seconds=4.0), **kw)
    assert cal_path.read_bytes() == cal_before
    calibration.load(cal_path, p)
    return rig, code


def _assert_log_whole(rig):
    d = rig.runlog()                                    # valid JSON
    n = len(d["ticks"]["t_s"])
    for k in ("phase", "song_s", "late_s", "commanded_rad", "present_rad"):
        assert len(d["ticks"][k]) == n
    assert all(len(r) == len(d["meta"]["joints"]) for r in d["ticks"]["commanded_rad"])
    leftovers = [f for f in os.listdir(os.path.dirname(rig.log_path)) if f.endswith(".tmp")]
    assert not leftovers
    return d


def _play_with_player(rig, traj, player):
    """play_on_port on ``rig`` with a custom song clock; (exit code, run log)."""
    p = rig.profile
    a = SimpleNamespace(port="emulated", baud=None, rate_hz=None, no_audio=False, log=rig.log_path, robot=p.name)
    dance = SimpleNamespace(trajectory=traj, profile=p, audio_path=None)
    code = play_on_port(a, dance, serial_factory=lambda *x: rig.ser, clock=rig.clock, player=player)
    return code, _assert_log_whole(rig)


def _dance_columns(d, traj, profile):
    """Dance ticks of a run log: (song_s, motion_s, commanded, the plan at motion + lead)."""
    from robodance.hardware.live import sample_trajectory

    ph = np.array(d["ticks"]["phase"])
    song = np.array(d["ticks"]["song_s"], dtype=float)[ph == 1]
    motion = np.array(d["ticks"]["motion_s"], dtype=float)[ph == 1]
    cmd = np.array(d["ticks"]["commanded_rad"], dtype=float)[ph == 1]
    want = np.array([sample_trajectory(traj, m + profile.bus.command_lead_s) for m in motion])   # poses lead the song
    return song, motion, cmd, want


FAULTS = [
    ("silent:id=5,after_writes=200", 3, "servo_silent", "servo 5 (r_el) stopped answering"),
    ("drop:id=3,after_writes=200,count=2", 3, "servo_silent", "servo 3 (r_sho_roll) stopped answering"),
    ("corrupt:id=12,after_writes=200", 3, "servo_silent", "servo 12 (l_hip_pitch) stopped answering"),
    ("alert:id=4,after_writes=200,error=overload", 3, "hardware_error", "servo 4 (l_sho_roll) reports overload"),
    ("alert:id=14,after_writes=200,error=overheat", 3, "hardware_error", "overheating"),
    ("alert:id=9,after_writes=200,error=voltage", 3, "hardware_error", "input voltage"),
    ("vanish:after_writes=200", 3, "port_lost", "failed or disappeared"),
]


@pytest.mark.parametrize("spec,code,reason,text", FAULTS, ids=[f[0].split(":")[0] + "-" + f[2] for f in FAULTS])
def test_fault_ends_in_safe_stop_within_two_periods(spec, code, reason, text, tmp_path, capsys):
    rig, exit_code = _run_with_fault(spec, tmp_path)
    assert exit_code == code
    err = capsys.readouterr().err
    assert text in err and err.count("dance stopped") == 1
    d = _assert_log_whole(rig)
    s = d["summary"]
    assert s["reason"] == reason
    fault = rig.emu.faults[0]
    assert fault.fired_at_s is not None
    fired = rig.emu.t0_s + fault.fired_at_s
    t0 = s["t0_clock_s"]
    if reason == "port_lost":
        assert t0 + s["detect_t_s"] - fired <= 2 / RATE + 1e-9
        assert "bus watchdog" in s["torque"]
    else:
        assert t0 + s["stop_t_s"] - fired <= 2 / RATE + 1e-9
        phase = np.array(d["ticks"]["phase"])
        assert (phase == 2).any() and s["torque"].startswith("holding")
        # an X series servo switches its own torque off on overheating or overload (Shutdown): said so
        limp = [i for i, sv in rig.emu.servos.items() if not sv.torque]
        assert ("except servo" in s["torque"]) == bool(limp), (limp, s["torque"])
        assert all(f"{i} ({rig.profile.joints[[j.servo_id for j in rig.profile.joints].index(i)].name})"
                   in s["torque"] for i in limp)
        # the fault record names the servo
        sid = int(spec.split("id=")[1].split(",")[0])
        assert d["faults"][-1]["servo_id"] == sid and d["faults"][-1]["joint"]
        # the stop decelerated within the limits: no jump in the commands
        cmd = np.array(d["ticks"]["commanded_rad"], dtype=float)
        vmax = np.array([j.max_velocity_rad_s for j in rig.profile.joints])
        assert np.all(np.abs(np.diff(cmd, axis=0)) <= vmax / RATE + 1e-9)
    assert d["faults"][-1]["kind"] == reason
    # the fault is logged at the tick it was seen (it was the last tick, after the stop's ramp:
    # "tick 313" beside "at tick 298" in its message)
    seen = d["faults"][-1]["tick"]
    assert seen <= len(d["ticks"]["t_s"])
    if reason != "port_lost":
        assert abs(d["ticks"]["t_s"][seen] - s["detect_t_s"]) <= 1.5 / RATE
    if "at tick" in d["faults"][-1]["message"]:
        assert f"at tick {seen})" in d["faults"][-1]["message"]


def test_a_single_dropped_reply_is_tolerated_and_logged(tmp_path):
    rig, code = _run_with_fault("drop:id=3,after_writes=200,count=1", tmp_path)
    assert code == 0
    d = _assert_log_whole(rig)
    assert [f["kind"] for f in d["faults"]] == ["missed_reply"] and d["faults"][0]["servo_id"] == 3


def test_many_dropped_replies_are_counted_not_each_printed(tmp_path, capsys, caplog):
    """A loaded host can miss a reply every second: 105 lines of the same warning (QA). Three are
    shown, the rest go to the run log, the final message counts them."""
    spec = ";".join(f"drop:id=3,after_writes={w},count=1" for w in range(120, 380, 20))
    rig, code = _run_with_fault(spec, tmp_path)
    assert code == 0
    d = _assert_log_whole(rig)
    n = sum(f["kind"] == "missed_reply" for f in d["faults"])
    assert n == 13 and d["summary"]["missed_replies"] == 13
    shown = [r for r in caplog.records if "missed one reply" in r.getMessage()]
    assert len(shown) == 3
    assert "13 replies missed and recovered on retry" in capsys.readouterr().out


def test_several_missing_replies_are_retried_in_one_transaction(tmp_path):
    """Five replies lost in one tick (a late or garbled batch): one retry request for the five,
    the dance goes on, one fault line names them."""
    p = load_profile("op3")
    rig = Rig(p, faults="drop:after_writes=200,count=5", tmp_path=tmp_path)
    reads = []
    orig = rig.emu.host_write

    def host_write(data):
        if len(data) > 7 and data[4] == 0xFE and data[7] == 0x82:          # a sync read
            reads.append((rig.emu.sync_writes, data[5] - 7))               # (tick, servos asked)
        orig(data)

    rig.emu.host_write = host_write
    assert rig.play(wave(p, seconds=4.0)) == 0
    d = _assert_log_whole(rig)
    assert [f["kind"] for f in d["faults"]] == ["missed_reply"]
    assert d["faults"][0]["message"].count("(") == 6          # five servos named, and "(recovered ...)"
    retry = [n for n in (reads[i][1] for i in range(1, len(reads)) if reads[i][0] == reads[i - 1][0])]
    assert retry == [5]


def test_a_whole_batch_missing_twice_stops_with_a_bus_message(tmp_path, capsys):
    rig, code = _run_with_fault("latency:ms=40,after=2", tmp_path)
    assert code == 3
    d = _assert_log_whole(rig)
    assert d["summary"]["reason"] == "servo_silent"
    assert "no servo answered" in d["summary"]["message"]


class _FlagAt:
    def __init__(self, clock, t_s, signum):
        self.clock, self.t_s, self.signum = clock, t_s, signum

    def is_set(self):
        return self.clock.now_s() >= self.t_s


def test_a_port_lost_during_the_stop_is_a_hardware_fault(tmp_path, capsys):
    """Ctrl-C, then the port goes while the robot decelerates: exit 3 and a port_lost record (QA: exit
    130 and only "interrupted" in the log, while the robot's state was unknown)."""
    p = load_profile("sts_kit")
    rig = Rig(p, tmp_path=tmp_path)
    assert rig.play(wave(p, seconds=4.0), stop_flag=_FlagAt(rig.clock, 1.5, 2)) == 130
    ph = np.asarray(rig.runlog()["ticks"]["phase"])
    writes = int(np.sum(ph != 2)) + 2                  # sync writes before the stop, and two into it
    rig = Rig(p, faults=f"vanish:after_writes={writes}", tmp_path=tmp_path)
    assert rig.play(wave(p, seconds=4.0), stop_flag=_FlagAt(rig.clock, 1.5, 2)) == 3
    d = rig.runlog()
    assert [f["kind"] for f in d["faults"]][-2:] == ["interrupted", "port_lost"], d["faults"]
    assert "unknown" in d["summary"]["torque"] and d["summary"]["exit_code"] == 3


def test_a_port_lost_at_the_hold_is_reported(tmp_path, monkeypatch):
    """on_stop hold reads each servo's torque; a port that dies there is a lost port, not a servo
    that did not answer (review: exit 130 and 'holding the last pose, torque on')."""
    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    from robodance.hardware import tables

    torque_addr = tables.model(p.joints[0].servo_model).reg("torque_enable").addr
    real = rig.emu.host_write

    def host_write(data):
        real(data)
        # the port goes (at the serial port, as the emulator's vanish fault does) with the first
        # Protocol 2.0 read of Torque Enable after the dance started: the hold's reads
        if (len(data) > 9 and data[:4] == b"\xff\xff\xfd\x00" and data[7] == 0x02 and data[8] == torque_addr
                and rig.clock.now_s() > 1.0):
            rig.emu.vanished = True

    monkeypatch.setattr(rig.emu, "host_write", host_write)
    assert rig.play(wave(p, seconds=4.0), stop_flag=_FlagAt(rig.clock, 1.5, 2)) == 3
    d = rig.runlog()
    assert d["faults"][-1]["kind"] == "port_lost" and "unknown" in d["summary"]["torque"]


@pytest.mark.parametrize("signum,code", [(2, 130), (15, 143), (1, 129)])
def test_signal_stops_within_two_periods(signum, code, tmp_path):
    """Ctrl-C, SIGTERM and SIGHUP (the terminal closed: it killed the stream at once, no safe stop)."""
    p = load_profile("sts_kit")
    rig = Rig(p, tmp_path=tmp_path)
    flag = _FlagAt(rig.clock, 3.0, signum)
    assert rig.play(wave(p, seconds=4.0), stop_flag=flag) == code
    s = _assert_log_whole(rig)["summary"]
    assert s["reason"] == {2: "interrupted", 15: "terminated", 1: "hangup"}[signum]
    assert s["t0_clock_s"] + s["stop_t_s"] - 3.0 <= 2 / RATE + 1e-9


def test_clamp_bound_stops_the_dance(tmp_path, capsys):
    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    traj = wave(p, seconds=3.0)
    pos = traj.positions_rad.copy()
    k = p.joint_names.index("l_el")
    pos[150:, k] += math.radians(30.0)                   # a jump the clamp would have to flatten
    bad = JointTrajectory(p.joint_names, RATE, pos)
    assert rig.play(bad) == 1
    d = _assert_log_whole(rig)
    assert d["summary"]["reason"] == "clamp_bound"
    assert "l_el" in capsys.readouterr().err
    # nothing beyond the bound was sent
    cmd = np.array(d["ticks"]["commanded_rad"], dtype=float)
    assert np.all(np.abs(np.diff(cmd[:, k])) <= p.joint("l_el").max_velocity_rad_s / RATE + 1e-9)


def test_missing_and_unexpected_ids_are_named(tmp_path, capsys):
    p = load_profile("op3")
    rig = Rig(p, faults="silent:id=7;silent:id=8", tmp_path=tmp_path)
    assert rig.play(wave(p)) == 3
    err = capsys.readouterr().err
    assert "servos 8 (l_hip_yaw), 7 (r_hip_yaw) did not answer" in err or "7 (r_hip_yaw)" in err
    assert "found IDs 1-6, 9-20" in err
    summary = rig.runlog()["summary"]
    assert summary["reason"] == "setup_failed" and summary["exit_code"] == 3
    assert "found IDs 1-6, 9-20" in summary["message"]          # the error itself, not "see the error"
    assert not any(rig.emu.servo(j.servo_id).torque for j in p.joints)    # nothing moved


def test_a_bus_where_nothing_answers_gets_one_bus_wide_message(tmp_path, capsys):
    p = load_profile("op3")
    rig = Rig(p, faults="silent", tmp_path=tmp_path)
    assert rig.play(wave(p)) == 3
    err = capsys.readouterr().err
    assert "no servo answered on emulated at 1000000 baud (dynamixel protocol 2, robot 'op3')" in err
    assert "did not answer" not in err


def test_start_outside_the_limits_is_refused(tmp_path, capsys):
    p = load_profile("sts_kit")
    pose = np.array(p.stand_pose_rad)
    k = p.joint_names.index("l_knee")
    pose[k] = p.joint("l_knee").max_rad + math.radians(10)
    rig = Rig(p, pose_rad=pose, tmp_path=tmp_path)
    assert rig.play(wave(p)) == 3
    assert "l_knee" in capsys.readouterr().err
    assert not any(rig.emu.servo(j.servo_id).torque for j in p.joints)


def _adhoc(models_ids, kind, protocol, on_stop="hold", extra_bus=None):
    joints = []
    names = ["head_pan", "head_tilt", "l_el", "r_el"]
    for (model, sid), name in zip(models_ids, names):
        joints.append({"name": name, "group": "arms", "id": sid, "model": model, "min_deg": -60, "max_deg": 60,
                       "stand_deg": 5, "max_velocity_rad_s": 3.0, "max_acceleration_rad_s2": 20.0})
    return parse_profile({"robot": {"name": "adhoc", "mjcf": "x.xml", "on_stop": on_stop},
                          "bus": {"kind": kind, "protocol": protocol, "baud": 1_000_000, **(extra_bus or {})},
                          "joints": joints})


@pytest.mark.parametrize("models,kind,protocol", [
    ([("MX-28", 1), ("MX-28", 2), ("MX-28", 3)], "dynamixel", 1.0),
    ([("AX-12A", 1), ("AX-12A", 2), ("MX-28", 3)], "dynamixel", 1.0),
    ([("XL330-M288", 1), ("XL430-W250", 2), ("XL330-M077", 3)], "dynamixel", 2.0),
    ([("SCS0009", 1), ("SCS0009", 2)], "feetech", 1),
])
def test_other_protocols_and_models_dance(models, kind, protocol, tmp_path):
    p = _adhoc(models, kind, protocol)
    rig = Rig(p, tmp_path=tmp_path)
    traj = wave(p, seconds=1.5)
    assert rig.play(traj) == 0
    np.testing.assert_allclose(present_joint(rig), traj.positions_rad[-1], atol=math.radians(1.0))


def test_on_stop_sit_and_torque_off(tmp_path):
    p = _adhoc([("XM430-W350", 1), ("XM430-W350", 2)], "dynamixel", 2.0, on_stop="sit",
               extra_bus={"sit_pose_deg": {"head_pan": -20, "head_tilt": 30}})
    rig = Rig(p, tmp_path=tmp_path)
    assert rig.play(wave(p, seconds=1.0)) == 0
    np.testing.assert_allclose(present_joint(rig), np.radians([-20, 30]), atol=math.radians(0.5))
    assert not any(s.torque for s in rig.emu.servos.values())
    q = _adhoc([("STS3215", 1), ("STS3215", 2)], "feetech", 0, on_stop="torque_off")
    rig = Rig(q, faults="silent:id=2,after_writes=120", tmp_path=tmp_path)
    assert rig.play(wave(q, seconds=2.0)) == 3
    assert not rig.emu.servo(1).torque
    # a servo stopped as silent that answers again (two replies lost) goes limp with the others:
    # it was skipped and kept its torque on
    rig = Rig(q, faults="drop:id=2,after_writes=120,count=2", tmp_path=tmp_path)
    assert rig.play(wave(q, seconds=2.0)) == 3
    assert not rig.emu.servo(1).torque and not rig.emu.servo(2).torque


def test_sit_after_a_tripped_watchdog_still_sits_before_torque_off(tmp_path):
    """A tripped watchdog refuses goals: the stop clears it first, so on_stop = 'sit' sits the robot
    down instead of switching torque off where it stands."""
    p = _adhoc([("XM430-W350", 1), ("XM430-W350", 2)], "dynamixel", 2.0, on_stop="sit",
               extra_bus={"sit_pose_deg": {"head_pan": -20, "head_tilt": 30}})
    rig, code = _play_through_a_stall(tmp_path, 0.3, profile=p)
    assert code == 3 and all(s.watchdog_trips == 1 for s in rig.emu.servos.values())
    np.testing.assert_allclose(present_joint(rig), np.radians([-20, 30]), atol=math.radians(0.5))
    assert not any(s.torque for s in rig.emu.servos.values())


def test_calibration_is_applied(tmp_path):
    p = load_profile("sts_kit")
    cal = {j.name: 0.0 for j in p.joints}
    cal["l_knee"] = math.radians(4.0)
    path = calibration.default_path(p.name)
    path.parent.mkdir(parents=True)
    calibration.save(path, p, cal)
    rig = Rig(p, tmp_path=tmp_path)
    traj = wave(p, seconds=1.0)
    assert rig.play(traj) == 0
    sv = rig.emu.servo(p.joint("l_knee").servo_id)
    expected_ticks = 2048 + (traj.positions_rad[-1][p.joint_names.index("l_knee")] + math.radians(4.0)) * 4096 / (2 * math.pi)
    assert abs(sv.present - expected_ticks) <= 1.0
    meta = rig.runlog()["meta"]                      # the log says what its angles were relative to
    assert meta["calibration_offsets_rad"]["l_knee"] == pytest.approx(math.radians(4.0))
    assert meta["profile"] == p.source


class _StallingPlayer(ClockPlayer):
    """A sound device whose position freezes at ``at_s`` (or raises there)."""

    def __init__(self, clock, at_s, *, error=False):
        super().__init__(clock)
        self.at_s, self.error = at_s, error

    def position_s(self):
        p = super().position_s()
        if p >= self.at_s:
            if self.error:
                raise RuntimeError("sound device exploded")
            return self.at_s
        return p


def test_a_stalled_song_clock_falls_back_to_the_run_clock(tmp_path):
    p = load_profile("sts_kit")
    rig = Rig(p, tmp_path=tmp_path)
    a = SimpleNamespace(port="emulated", baud=None, rate_hz=None, no_audio=False, log=rig.log_path, robot=p.name)
    dance = SimpleNamespace(trajectory=wave(p, seconds=2.0), profile=p, audio_path=None)
    code = play_on_port(a, dance, serial_factory=lambda *x: rig.ser, clock=rig.clock,
                        player=_StallingPlayer(rig.clock, 1.0))
    assert code == 0
    d = _assert_log_whole(rig)
    assert [f["kind"] for f in d["faults"]] == ["audio_stalled"]
    song = np.array([s for s, ph in zip(d["ticks"]["song_s"], d["ticks"]["phase"]) if ph == 1], dtype=float)
    assert np.all(np.diff(song) >= 0) and song[-1] >= 1.99


def test_a_song_clock_that_never_starts_falls_back_without_a_jump(tmp_path):
    """The dance's pre-roll (the command lead) runs on while the sound device never starts:
    after 0.5 s the run clock takes over from where the motion is, not from the song's start."""
    p = load_profile("op3")
    assert p.bus.command_lead_s > 0
    rig = Rig(p, tmp_path=tmp_path)
    traj = wave(p, seconds=2.0)
    code, d = _play_with_player(rig, traj, _StallingPlayer(rig.clock, 0.0))
    assert code == 0
    assert [f["kind"] for f in d["faults"]] == ["audio_stalled"]
    _, motion, _, _ = _dance_columns(d, traj, p)
    steps = np.diff(motion)
    assert steps.min() > 0.0098 and steps.max() <= 0.0101 and motion[-1] >= 1.99    # never frozen, no jump


def _limited_wave(p):
    """A dance cut down to (the headroom below) the joint limits, as the pipeline plans them."""
    from robodance.robot.limits import enforce_limits

    traj, rep = enforce_limits(wave(p, seconds=4.0, amp_rad=0.6, freq_hz=2.0), p, beats_s=np.arange(0.5, 4.0, 0.5),
                               rate_hz=RATE)
    assert any(c.kind == "shrink" for c in rep.changes)
    return traj


def test_a_slow_stream_rate_is_not_taken_for_a_servo_that_does_not_follow(tmp_path):
    """At 5 Hz a joint at its velocity limit moves 38 deg a tick; the reply read right after a write
    shows the servo one step behind: that is no tracking fault (it stopped every 5 Hz run as
    'servo 2 does not follow its command')."""
    from robodance.robot.limits import enforce_limits

    p = load_profile("op3")
    traj, _ = enforce_limits(wave(p, seconds=6.0, rate=5.0, amp_rad=0.8, freq_hz=0.5), p,
                             beats_s=np.arange(0.5, 6.0, 0.5), rate_hz=5.0)
    step = np.abs(np.diff(traj.positions_rad, axis=0)).max()
    assert step > math.radians(20.0)                    # the case: one step is above the old tolerance
    rig = Rig(p, tmp_path=tmp_path)
    assert rig.play(traj, rate_hz=5.0) == 0
    assert rig.runlog()["summary"]["reason"] == "completed"


def test_short_host_stalls_do_not_stop_a_dance_at_its_limits(tmp_path):
    """40 ms stalls (4 periods, ordinary without real-time priority) in a dance at its limits:
    the clamp's step covers the real time since the last command, so every command is the plan's."""
    from robodance.hardware.live import MAX_STEP_PERIODS

    p = load_profile("sts_kit")
    traj = _limited_wave(p)
    rig = Rig(p, tmp_path=tmp_path)
    player = _JitteryPlayer(rig.clock, stall_every=60)
    player.stall_s = 0.04
    assert 0.04 * RATE < MAX_STEP_PERIODS
    code, d = _play_with_player(rig, traj, player)
    assert code == 0 and d["summary"]["missed_deadlines"] >= 5
    _, _, cmd, want = _dance_columns(d, traj, p)
    assert np.abs(cmd - want).max() < 2e-6


def test_a_long_host_stall_is_slewed_not_sent_in_one_write(tmp_path):
    """After a 100 ms stall (10 periods) the servos have stopped at their last goal: one write
    carries at most MAX_STEP_PERIODS periods of motion; the rest is slewed, and where the slew
    leaves the dance too far behind the run ends in the safe stop (clamp_bound), by design."""
    from robodance.hardware.live import MAX_STEP_PERIODS

    p = load_profile("sts_kit")
    traj = _limited_wave(p)
    rig = Rig(p, tmp_path=tmp_path)
    player = _JitteryPlayer(rig.clock, stall_every=90)
    player.stall_s = 0.10
    code, d = _play_with_player(rig, traj, player)
    assert (code, d["summary"]["reason"]) in ((0, "completed"), (EXIT_SAFETY, "clamp_bound"))
    _, _, cmd, _ = _dance_columns(d, traj, p)
    vmax = np.array([j.max_velocity_rad_s for j in p.joints])
    assert d["summary"]["missed_deadlines"] >= 9
    step = np.abs(np.diff(cmd, axis=0))
    v_plan = np.abs(np.diff(traj.positions_rad, axis=0)).max(axis=0) * RATE
    # a write carries at most MAX_STEP_PERIODS periods of the dance's motion, or a slew's step
    assert np.all(step <= np.maximum(MAX_STEP_PERIODS * v_plan, vmax) / RATE * 1.02 + 1e-5)


def test_an_unexpected_error_still_ends_in_the_safe_stop(tmp_path, capsys):
    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    a = SimpleNamespace(port="emulated", baud=None, rate_hz=None, no_audio=False, log=rig.log_path, robot=p.name)
    dance = SimpleNamespace(trajectory=wave(p, seconds=2.0), profile=p, audio_path=None)
    code = play_on_port(a, dance, serial_factory=lambda *x: rig.ser, clock=rig.clock,
                        player=_StallingPlayer(rig.clock, 1.0, error=True))
    assert code == 1
    d = _assert_log_whole(rig)
    assert d["summary"]["reason"] == "internal_error" and "exploded" in capsys.readouterr().err
    assert (np.array(d["ticks"]["phase"]) == 2).any()
    assert all(s.torque for s in rig.emu.servos.values())            # on_stop = hold


@pytest.mark.parametrize("spec,reason", [
    ("silent:id=11,after_writes=200", "servo_silent"),
    ("drop:id=2,after_writes=200,count=2", "servo_silent"),
    ("corrupt:id=7,after_writes=200", "servo_silent"),
    ("alert:id=4,after_writes=200,error=overload", "hardware_error"),
    ("vanish:after_writes=200", "port_lost"),
])
def test_feetech_faults_end_in_safe_stop_within_two_periods(spec, reason, tmp_path):
    rig, code = _run_with_fault(spec, tmp_path, robot="sts_kit")
    assert code == 3
    s = _assert_log_whole(rig)["summary"]
    assert s["reason"] == reason
    fired = rig.emu.t0_s + rig.emu.faults[0].fired_at_s
    t_stop = s["detect_t_s"] if reason == "port_lost" else s["stop_t_s"]
    assert s["t0_clock_s"] + t_stop - fired <= 2 / RATE + 1e-9


class _HostStall(ClockPlayer):
    """The host process stalls once for ``stall_s`` (e.g. swapped out) at song time ``at_s``;
    the song pauses with it, or (``song_runs_on``) plays on, as a sound device does."""

    def __init__(self, clock, at_s, stall_s, *, song_runs_on=False):
        super().__init__(clock)
        self.at_s, self.stall_s, self.done, self.runs_on = at_s, stall_s, False, song_runs_on

    def position_s(self):
        p = super().position_s()
        if p >= self.at_s and not self.done:
            self.done = True
            self.clock.advance(self.stall_s)
        if self.runs_on:
            return super().position_s()
        return p if not self.done else super().position_s() - self.stall_s


def _play_through_a_stall(tmp_path, stall_s, *, song_runs_on=False, profile=None):
    """``profile`` (default op3) dances a 4 s wave on the emulator; the host stalls for ``stall_s`` 1 s
    into the song."""
    p = profile or load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    a = SimpleNamespace(port="emulated", baud=None, rate_hz=None, no_audio=False, log=rig.log_path, robot=p.name)
    dance = SimpleNamespace(trajectory=wave(p, seconds=4.0, amp_rad=0.5, freq_hz=0.5), profile=p, audio_path=None)
    code = play_on_port(a, dance, serial_factory=lambda *x: rig.ser, clock=rig.clock,
                        player=_HostStall(rig.clock, 1.0, stall_s, song_runs_on=song_runs_on))
    return rig, code


def test_a_tripped_bus_watchdog_is_detected(tmp_path, capsys):
    """A 300 ms host stall trips the X-series watchdog (100 ms): the servos freeze and refuse
    goals; the run notices they no longer follow and stops instead of streaming blindly."""
    rig, code = _play_through_a_stall(tmp_path, 0.3)
    assert all(s.watchdog_trips == 1 for s in rig.emu.servos.values())
    assert code == 3
    assert _assert_log_whole(rig)["summary"]["reason"] == "watchdog_tripped"
    err = capsys.readouterr().err
    assert "the bus watchdog of all 20 servos tripped: no command reached them for 100 ms" in err


def test_a_slow_garbage_collection_before_the_ramp_does_not_trip_the_watchdog(tmp_path, monkeypatch):
    """The streaming loop starts with a full collection (~80 ms after the pipeline): the 100 ms
    watchdog is armed after it, so the first command arrives in time (armed before it, 4 runs in 5
    stopped before the robot moved)."""
    import gc

    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    real = gc.collect

    def slow_collect(*a):
        rig.clock.advance(0.15)
        return real(*a)

    monkeypatch.setattr(gc, "collect", slow_collect)
    assert rig.play(wave(p, seconds=2.0)) == 0
    assert not any(s.watchdog_trips for s in rig.emu.servos.values())


def test_a_stall_while_the_song_plays_on_is_reported_as_the_watchdog_tripping(tmp_path, capsys):
    """With the song playing on through a 400 ms stall the next command jumps and the clamp stops the
    dance; the servos' tripped watchdogs are what happened, and the stop says so (exit 3)."""
    rig, code = _play_through_a_stall(tmp_path, 0.4, song_runs_on=True)
    assert code == 3
    log = _assert_log_whole(rig)
    assert log["summary"]["reason"] == "watchdog_tripped"
    assert log["faults"][-1]["kind"] == "watchdog_tripped"
    err = capsys.readouterr().err
    assert "bus watchdog of all 20 servos tripped" in err and "(then: " in err
    assert not any(s.watchdog_tripped for s in rig.emu.servos.values())      # disarmed (and cleared) at the hold


def test_the_watchdogs_are_armed_in_one_sync_write(tmp_path, monkeypatch):
    """One packet, not one acknowledged round trip per servo (20 x 4-5 ms through a slow adapter would
    let the first servos armed trip before the first command)."""
    from robodance.hardware.bus import SdkBus

    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    real_sync, real_write, calls = SdkBus.sync_write, SdkBus.write, []

    def sync_write(self, name, values):
        calls.append(("sync", name, dict(values)))
        return real_sync(self, name, values)

    def write(self, sid, name, value):
        if name == "bus_watchdog" and value:
            calls.append(("one", name, sid))
        return real_write(self, sid, name, value)

    monkeypatch.setattr(SdkBus, "sync_write", sync_write)
    monkeypatch.setattr(SdkBus, "write", write)
    assert rig.play(wave(p)) == 0
    assert calls == [("sync", "bus_watchdog", {j.servo_id: 5 for j in p.joints})]


def test_a_partly_armed_watchdog_is_still_disarmed(tmp_path, monkeypatch):
    """A servo that stops answering while the watchdogs are armed one by one (servo models that keep
    the register at different addresses): the ones already armed are disarmed at the stop (else they
    trip while the robot holds its pose)."""
    from robodance.hardware.bus import SdkBus, ServoSilentError

    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    monkeypatch.setattr(SdkBus, "sync_write", lambda self, name, values: False)
    real, seen = SdkBus.write, []

    def write(self, sid, name, value):
        if name == "bus_watchdog" and value:
            seen.append(sid)
            if len(seen) == 6:
                raise ServoSilentError(f"servo {sid} did not answer")
        return real(self, sid, name, value)

    monkeypatch.setattr(SdkBus, "write", write)
    assert rig.play(wave(p)) == 3
    rig.clock.advance(1.0)
    for s in rig.emu.servos.values():
        s.update(rig.clock.now_s())
    assert not any(s.watchdog_tripped for s in rig.emu.servos.values())


def test_servo_side_speed_caps_respect_the_velocity_limit(tmp_path):
    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    for s in rig.emu.servos.values():
        s.mem[44:48] = (120).to_bytes(4, "little")       # a user-lowered Velocity Limit
    assert rig.play(wave(p, seconds=0.5)) == 0
    assert all(s.get("profile_velocity") == 120 for s in rig.emu.servos.values())
    rig2 = Rig(p, tmp_path=tmp_path)
    assert rig2.play(wave(p, seconds=0.5)) == 0
    units = math.ceil(1.5 * 3.3 / (0.229 * 2 * math.pi / 60))
    assert all(s.get("profile_velocity") == min(units, s.get("velocity_limit")) for s in rig2.emu.servos.values())
    assert all(s.get("profile_acceleration") > 0 for s in rig2.emu.servos.values())


def test_ctrl_c_during_setup_never_switches_torque_on(tmp_path, capsys):
    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    assert rig.play(wave(p), stop_flag=_FlagAt(rig.clock, 0.0, 2)) == 130
    assert not any(s.torque for s in rig.emu.servos.values())
    d = _assert_log_whole(rig)
    assert d["summary"]["reason"] == "interrupted"
    # it says what stopped it, in the message and the log's faults (QA: neither did)
    assert "interrupted (Ctrl-C) before the robot moved" in capsys.readouterr().err
    assert [f["kind"] for f in d["faults"]] == ["interrupted"]


@pytest.mark.parametrize("where", ["a folder", "under a file"])
def test_a_run_log_that_cannot_be_written_is_refused_before_anything_moves(where, tmp_path, capsys):
    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    if where == "a folder":
        (tmp_path / "logs").mkdir()
        log = tmp_path / "logs"
    else:
        (tmp_path / "f").write_text("x")
        log = tmp_path / "f" / "run.json"
    assert rig.play(wave(p), log=str(log)) == 2
    assert not any(s.torque for s in rig.emu.servos.values())
    err = capsys.readouterr().err
    assert "--log" in err and ("is a folder" in err or "cannot write" in err)


def test_the_servo_lag_says_it_is_known_to_half_a_control_period(tmp_path, capsys):
    """Positions are read once a tick: a servo that reaches each goal at once and one a tick late
    read alike (QA: 'trailed by 143 ms' at 7 Hz, and the README said to command that far ahead)."""
    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    assert rig.play(wave(p, seconds=6.0, rate=10.0), rate_hz=10.0) == 0
    assert rig.runlog()["summary"]["servo_lag_s"] is not None
    out = capsys.readouterr().out
    assert "+- 50 ms" in out and "stream at 100 Hz or more" in out, out


def test_play_on_port_never_writes_its_log_over_the_calibration(tmp_path, capsys):
    p = load_profile("op3")
    cal_path = calibration.default_path(p.name)
    cal_path.parent.mkdir(parents=True)
    calibration.save(cal_path, p, {j.name: 0.0 for j in p.joints})
    before = cal_path.read_bytes()
    rig = Rig(p, tmp_path=tmp_path)
    assert rig.play(wave(p, seconds=0.5), log=str(cal_path)) == 2
    assert "is the robot's calibration file" in capsys.readouterr().err
    assert cal_path.read_bytes() == before and not any(s.torque for s in rig.emu.servos.values())


def test_a_run_log_is_known_by_its_ends_without_reading_it_all(tmp_path):
    """A log of a long dance is hundreds of MB (review: a 64 MiB parse took a longer one for
    'not a run log'); the check reads its first and last bytes, as RunLog.write lays them out."""
    from robodance.hardware.live import RunLog, is_run_log

    p = load_profile("op3")
    small = tmp_path / "small.json"
    RunLog(p, rate_hz=100.0, port="x", baud=1000000).write(small)
    text = small.read_bytes()
    big = tmp_path / "big.json"
    with open(big, "wb") as f:                       # sparse: 200 MB of holes between the ends
        f.write(text[:-60])
        f.seek(200 << 20)
        f.write(text[-60:])
    assert is_run_log(small) and is_run_log(big)
    (tmp_path / "other.json").write_text('{"meta": {"x": 1}}')
    assert not is_run_log(tmp_path / "other.json") and not is_run_log(tmp_path / "missing.json")


def test_a_run_log_that_could_not_be_written_is_not_exit_0(tmp_path, capsys, monkeypatch):
    """QA: a full disk at the end printed 'no run log was written' and exited 0."""
    from robodance.hardware.live import RunLog

    def full(self, path):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(RunLog, "write", full)
    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    assert rig.play(wave(p, seconds=0.5)) == 2
    err = capsys.readouterr().err
    assert "no run log was written" in err


def test_a_second_run_keeps_the_earlier_run_log(tmp_path, capsys):
    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    assert rig.play(wave(p, seconds=0.5)) == 0
    first = Path(rig.log_path).read_bytes()
    rig = Rig(p, tmp_path=tmp_path)                    # the robot switched on again, the same --log
    assert rig.play(wave(p, seconds=0.5)) == 0
    kept = list(tmp_path.glob("run.json.bak-*"))
    assert len(kept) == 1 and kept[0].read_bytes() == first
    assert f"kept as {kept[0]}" in capsys.readouterr().out
    assert rig.runlog()["summary"]["reason"] == "completed"


@pytest.mark.parametrize("robot,rate", [("op3", 100.0), ("sts_kit", 100.0), ("op3", 250.0)])
def test_health_polls_wait_for_an_idle_bus_and_are_collected(robot, rate, tmp_path):
    """The stream loop's status reads go out only once the position replies are over (the bus
    is half duplex), never block, and their replies are all taken; at 250 Hz, where the
    position reads fill the period, a health tick reads fewer positions to make room."""
    p = load_profile(robot)
    rig = Rig(p, tmp_path=tmp_path)
    sent = []
    orig = rig.emu.host_write

    def host_write(data):
        sent.append((rig.clock.now_s(), rig.emu.bus_free_s, bytes(data)))
        orig(data)

    rig.emu.host_write = host_write
    assert rig.play(wave(p, seconds=3.0), rate_hz=rate) == 0
    s = rig.runlog()["summary"]
    # 5 Hz over a ~4 s run (ramp + 3 s dance)
    assert s["health_polls"] >= 15 and s["health_missed"] == 0
    if robot == "op3":
        status = [(t, free) for t, free, d in sent if len(d) == 14 and d[7] == 0x02 and d[8] == 144]
    else:
        status = [(t, free) for t, free, d in sent if len(d) == 8 and d[4] == 0x02 and d[5] == 62]
    assert len(status) >= s["health_polls"]
    streamed = status[-s["health_polls"]:]
    assert all(t >= free for t, free in streamed)


def test_an_adapter_slower_than_the_period_is_refused_before_anything_moves(tmp_path, capsys, monkeypatch):
    import robodance.hardware.live as live

    monkeypatch.setattr(live, "latency_timer_ms", lambda port: 16)
    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    assert rig.play(wave(p)) == 3
    err = capsys.readouterr().err
    assert "latency timer" in err and "16 ms" in err and "--rate-hz 31" in err
    assert rig.emu.sync_writes == 0 and not any(rig.emu.servo(j.servo_id).torque for j in p.joints)


class _SongJump(ClockPlayer):
    """A song clock that jumps ahead by ``jump_s`` at ``at_s`` (a short host stall)."""

    def __init__(self, clock, at_s, jump_s):
        super().__init__(clock)
        self.at_s, self.jump_s = at_s, jump_s

    def position_s(self):
        p = super().position_s()
        return p + self.jump_s if p >= self.at_s else p


def test_after_a_song_clock_jump_the_commands_lock_back_onto_the_dance(tmp_path):
    """The ramp ends at rest but the dance starts moving, and at 1.5 s the song jumps 40 ms:
    both times the clamp slews, then (following the goal's motion: previous_goal_rad) it
    catches the dance, and the last second goes out exactly as the trajectory says."""

    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    traj = wave(p, seconds=4.0, amp_rad=0.25, freq_hz=0.8)
    code, d = _play_with_player(rig, traj, _SongJump(rig.clock, 1.5, 0.04))
    assert code == 0
    song, motion, cmd, want = _dance_columns(d, traj, p)
    dev = np.abs(cmd - want).max(axis=1)
    jump = int(np.argmax(song >= 1.5))
    assert np.abs(motion - song)[jump + 3:].max() < 1e-6     # the motion clock followed the jump
    assert dev[jump:jump + 6].max() > 1e-3                   # the jump was slewed, not passed
    # (this wave ends moving, so the hold of its last pose is braked: not compared)
    late = (song >= song[-1] - 1.0) & (motion + p.bus.command_lead_s < traj.t0_s + (traj.n_frames - 1) / traj.rate_hz)
    assert late.sum() > 90 and dev[late].max() < 2e-6        # locked on again (log rounding: 1e-6)


class _JitteryPlayer(ClockPlayer):
    """A song clock read a little late on every tick (scheduling, audio blocks: up to about
    3 ms), on a host that stalls for 25 ms every ``stall_every`` ticks (missed deadlines)."""

    def __init__(self, clock, seed=0, stall_every=70):
        super().__init__(clock)
        self.rng, self.last, self.calls, self.stall_every = np.random.default_rng(seed), 0.0, 0, stall_every
        self.stall_s = 0.025

    def position_s(self):
        p = super().position_s()
        if p > 0:
            p += abs(self.rng.normal(0.0, 0.001))
        self.last = max(self.last, p)
        self.calls += 1
        if self.calls % self.stall_every == 0:
            self.clock.advance(self.stall_s)          # the host stalls before this tick's write
        return self.last


def test_a_dance_at_its_limits_streams_unchanged_through_an_uneven_song_clock(tmp_path):
    """A pipeline dance sits at (the headroom below) the joint limits. Sampled at each tick's
    raw song position, the song clock's unevenness alone would make the clamp change it
    (and fall behind); sampled at the motion clock, and clamped over the real time since the
    last command after missed deadlines, every command passes unchanged."""
    from robodance.hardware.live import sample_trajectory
    from robodance.robot.limits import enforce_limits
    from robodance.robot.safety import JointLimits, safe_command

    p = load_profile("sts_kit")
    beats = np.arange(0.5, 4.0, 0.5)
    traj, rep = enforce_limits(wave(p, seconds=4.0, amp_rad=0.6, freq_hz=2.0), p, beats_s=beats, rate_hz=RATE)
    assert any(c.kind == "shrink" for c in rep.changes)       # the dance was cut down to the limits
    rig = Rig(p, tmp_path=tmp_path)
    code, d = _play_with_player(rig, traj, _JitteryPlayer(rig.clock))
    assert code == 0
    song, motion, cmd, want = _dance_columns(d, traj, p)
    assert np.abs(cmd - want).max() < 2e-6                    # every command as planned (log rounding)
    # the poses lead the song: the robot starts dancing (from its first pose) before the music
    assert p.bus.command_lead_s > 0 and motion[0] == pytest.approx(traj.t0_s - p.bus.command_lead_s, abs=1e-6)
    assert np.all(song[motion < traj.t0_s - 1e-9] == 0.0)
    # on the song within a period (a stalled tick reads the song before the stall)
    assert np.abs(motion - song)[50:].max() < 0.012 and d["summary"]["motion_clock"]["resyncs"] == 0
    assert d["summary"]["missed_deadlines"] >= 5                # one per stall
    # the emulated servos move toward each goal at their speed: they trail by about a tick
    assert 0.0 <= d["summary"]["servo_lag_s"] < 0.03
    # the same song readings, sampled raw, are changed by the clamp: the test can fail
    lim = JointLimits.from_profile(p)
    goals = np.array([sample_trajectory(traj, s) for s in song])
    prev, pv, pg, worst = goals[0], np.zeros(p.n_joints), None, 0.0
    for g in goals[1:]:
        r = safe_command(g, previous_rad=prev, previous_velocity_rad_s=pv, dt_s=1 / RATE, limits=lim,
                         previous_goal_rad=pg)
        prev, pv, pg, worst = r.command_rad, r.velocity_rad_s, g, max(worst, r.max_change_rad)
    assert worst > 1e-3


def test_pseudo_terminals_are_recognised(tmp_path):
    """run_live streams at normal priority on a pseudo-terminal (robodance emulate): a
    real-time loop delays the kernel work that carries a pty's replies."""
    import os

    from robodance.hardware.live import is_pseudo_terminal

    master, slave = os.openpty()
    try:
        assert is_pseudo_terminal(os.ttyname(slave))
    finally:
        os.close(master)
        os.close(slave)
    f = tmp_path / "plain"
    f.write_text("x")
    assert not is_pseudo_terminal(str(f)) and not is_pseudo_terminal("/dev/null")
    assert not is_pseudo_terminal("/dev/ttyUSB-that-is-not-there")


def test_a_silent_servo_after_a_late_tick_mentions_the_host():
    """Under host load a servo 'stopped answering ... check its cable' when the replies were lost to a
    late tick (QA): the message now says the tick was late."""
    from robodance.hardware.live import LiveRun

    assert "6.0 ms late" in LiveRun._late_hint(SimpleNamespace(last_late_s=0.006, dt=0.01))
    assert LiveRun._late_hint(SimpleNamespace(last_late_s=0.0005, dt=0.01)) == ""


@pytest.mark.parametrize("rate", [5.0, 10.0, 100.0])
def test_a_jammed_servo_is_found_at_any_stream_rate(rate, tmp_path):
    """A servo that does not move must stop the dance at slow rates too (a tolerance widened by one
    velocity-limit step hid a 35 deg jam at 5 and 10 Hz; review)."""
    from robodance.robot.limits import enforce_limits

    p = load_profile("op3")
    rig = Rig(p, tmp_path=tmp_path)
    sv = rig.emu.servo(p.joint("l_sho_pitch").servo_id)
    sv.speed_ticks_s = lambda: 0.0                           # the horn is stuck where it is
    traj, _ = enforce_limits(wave(p, seconds=6.0, rate=rate, amp_rad=0.8, freq_hz=0.25), p,
                             beats_s=np.arange(0.5, 6.0, 0.5), rate_hz=rate)
    assert rig.play(traj, rate_hz=rate) == 3
    s = rig.runlog()["summary"]
    assert s["reason"] == "tracking_error" and "servo 2 (l_sho_pitch)" in s["message"]


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals (POSIX)")
def test_a_port_in_use_is_refused_and_the_dance_on_it_goes_on():
    """A second program opening the port mid-dance ('check --port' beside 'play') stole the servos'
    replies and ended the dance as "port failed", without the safe stop: the port is opened exclusively."""
    from robodance.hardware.bus import PortLostError
    from robodance.hardware.live import open_profile_bus

    p = load_profile("op3")
    master, slave = os.openpty()
    first = None
    try:
        name = os.ttyname(slave)
        first = open_profile_bus(p, name)
        first.open()
        with pytest.raises(PortLostError, match="in use by another program"):
            open_profile_bus(p, name).open()
        assert first.port.is_open
        # no TIOCEXCL on a pseudo-terminal: the flag is the kernel tty's and outlived the run while
        # the emulator held the other end (every later non-root run was "in use")
        import fcntl
        import struct
        import termios

        flag = fcntl.ioctl(slave, getattr(termios, "TIOCGEXCL", 0x80045440), struct.pack("i", 0))
        assert struct.unpack("i", flag)[0] == 0
    finally:
        if first is not None:
            first.close()
        os.close(master)
        os.close(slave)


def _overheating_bus(robot):
    """(an open bus of ``robot`` on the emulator, the id of its 4th servo, overheating from the start)."""
    from robodance.hardware.live import open_profile_bus

    p = load_profile(robot)
    clock = VirtualClock()
    sid = p.joints[3].servo_id
    emu = EmulatedBus.from_profile(p, clock=clock, faults=Fault.parse(f"alert:id={sid},error=overheat,after_writes=0"))
    ser = EmulatedSerial(emu)
    bus = open_profile_bus(p, "emulated", serial_factory=lambda *a: ser, clock=clock)
    bus.open()
    return bus, sid


@pytest.mark.parametrize("robot", ["op3", "sts_kit"])
def test_a_blocking_read_after_a_health_request_is_not_given_its_reply(robot):
    """The stream's health poll sends a status read and collects it a tick later; a hardware alert
    seen in between made a blocking status read take that pending reply for its own: an overheating
    servo was reported as "motor encoder, electrical shock, overload" (the voltage byte, 120)."""
    bus, sid = _overheating_bus(robot)
    try:
        alone = bus.read_status(sid)
        bus.request_status(sid)
        after = bus.read_status(sid)
        assert after.errors == alone.errors and "overheating" in " ".join(after.errors)
        bus.request_status(sid)
        bus.write_bytes(sid, bus.model_of(sid).reg("torque_enable").addr, [0])   # a write's reply too
        assert bus.read_status(sid).errors == alone.errors
    finally:
        bus.close()


def test_a_reply_later_than_its_wait_is_not_read_as_the_hardware_error():
    """A health reply that comes after the wait for it gave up (a loaded host: QA saw an overheat
    reported as "motor encoder, electrical shock, overload" in 2 of 4 runs) shifts every later
    reply of that servo by one: the Hardware Error Status read got the voltage byte."""
    bus, sid = _overheating_bus("op3")
    try:
        bus.request_status(sid)
        bus._status_pending = None                  # the wait for it gave up before the reply came
        assert bus.read_status(sid).errors == ("overheating",)
    finally:
        bus.close()
