"""CLI layer of the hardware path: `robodance emulate` on a pseudo-terminal (the whole live
path over a real OS serial port), `check --port`, `calibrate` (atomic write + backup)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from robodance.cli_hardware import check_port, cmd_calibrate, play_on_port
from robodance.hardware import calibration
from robodance.hardware.clock import VirtualClock
from robodance.hardware.emulator import EmulatedBus, EmulatedSerial, Fault
from robodance.hardware.joint_map import JointMap
from robodance.robot.profile import load_profile
from robodance.types import JointTrajectory

ROOT = Path(__file__).resolve().parents[1]
posix_only = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs pseudo-terminals (POSIX)")


@pytest.fixture(autouse=True)
def _calibration_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBODANCE_CALIBRATION_DIR", str(tmp_path / "cal"))


class Emulator:
    """`robodance emulate` in a subprocess; ended by its own pid."""

    def __init__(self, robot, *faults):
        cmd = [sys.executable, "-c", "import sys; from robodance.cli import main; sys.exit(main())",
               "emulate", "--robot", robot] + [x for f in faults for x in ("--fault", f)]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
        self.port = self.proc.stdout.readline().strip()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            return self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()


def short_dance(profile, seconds=1.0, rate=100.0):
    t = np.arange(int(seconds * rate)) / rate
    pos = np.array(profile.stand_pose_rad)[None] + 0.05 * np.sin(2 * math.pi * t)[:, None]
    return SimpleNamespace(profile=profile, audio_path=None,
                           trajectory=JointTrajectory(profile.joint_names, rate, pos))


@posix_only
def test_emulate_prints_the_port_first_and_the_live_path_runs_over_it(tmp_path, capsys):
    emu = Emulator("sts_kit")
    try:
        assert emu.port.startswith("/dev/"), emu.port
        p = load_profile("sts_kit")
        # 25 Hz: a real-time emulator in another process on a shared, loaded CI machine
        args = SimpleNamespace(port=emu.port, baud=None, rate_hz=25.0, no_audio=True, robot="sts_kit",
                               log=str(tmp_path / "logs" / "run.json"))
        assert check_port(args, p) == 0
        assert "READY" in capsys.readouterr().out
        assert play_on_port(args, short_dance(p, rate=25.0)) == 0
        log = json.loads((tmp_path / "logs" / "run.json").read_text())
        assert log["summary"]["reason"] == "completed"
        assert log["summary"]["dance_ticks"] >= 25
    finally:
        assert emu.stop() == 0                             # SIGTERM ends the emulator cleanly


@posix_only
def test_a_vanishing_port_ends_the_run_with_exit_3(tmp_path, capsys):
    emu = Emulator("sts_kit", "vanish:after_writes=60")
    try:
        p = load_profile("sts_kit")
        args = SimpleNamespace(port=emu.port, baud=None, rate_hz=25.0, no_audio=True, robot="sts_kit",
                               log=str(tmp_path / "run.json"))
        assert play_on_port(args, short_dance(p, seconds=6.0, rate=25.0)) == 3
        assert "disappeared" in capsys.readouterr().err
        assert json.loads((tmp_path / "run.json").read_text())["summary"]["reason"] == "port_lost"
    finally:
        emu.stop()


def _inproc(profile, faults="", pose=None):
    clock = VirtualClock()
    emu = EmulatedBus.from_profile(profile, clock=clock, faults=Fault.parse(faults), pose_rad=pose)
    ser = EmulatedSerial(emu)
    return emu, (lambda *a: ser), clock


def test_check_port_fails_on_narrow_stored_limits_and_hardware_errors(capsys):
    p = load_profile("op3")
    emu, factory, clock = _inproc(p, faults="alert:id=3,error=overheat")
    s = emu.servo(p.joint("l_knee").servo_id)
    s.mem[48:52] = (2500).to_bytes(4, "little")            # Max Position Limit below the knee's range
    args = SimpleNamespace(port="emulated", baud=None)
    assert check_port(args, p, serial_factory=factory, clock=clock) == 3
    out = capsys.readouterr().out
    assert "FAIL  servo 14 l_knee limits: 0..2500" in out and "cut into" in out
    assert "FAIL  servo 3 r_sho_roll errors: overheating" in out
    assert "NOT READY" in out
    assert not any(sv.torque for sv in emu.servos.values())
    assert all(sv.get("goal_position") == round(sv.present) for sv in emu.servos.values())   # nothing written
    # --json gives the same report as JSON (it printed the text)
    import json

    emu, factory, clock = _inproc(p, faults="alert:id=3,error=overheat")
    assert check_port(SimpleNamespace(port="emulated", baud=None, json=True), p, serial_factory=factory,
                      clock=clock) == 3
    doc = json.loads(capsys.readouterr().out)
    assert doc["ready"] is False and doc["robot"] == "op3"
    assert any(c["status"] == "FAIL" and "r_sho_roll errors" in c["name"] for c in doc["checks"])


def test_check_port_names_a_missing_servo(capsys):
    p = load_profile("sts_kit")
    emu, factory, clock = _inproc(p, faults="silent:id=11")
    assert check_port(SimpleNamespace(port="emulated", baud=None), p, serial_factory=factory, clock=clock) == 3
    out = capsys.readouterr().out
    assert "servo 11 (l_knee) did not answer" in out and "found IDs 1-10, 12-18" in out


def _calibrate(profile, pose_err_deg, *, yes=True, answers=None, out=None):
    pose = np.zeros(profile.n_joints)
    emu, factory, clock = _inproc(profile, pose=pose)
    jm = JointMap.from_profile(profile)
    for k, j in enumerate(profile.joints):          # the user holds the robot in zero pose, servos off by err
        emu.servo(j.servo_id).set_present_ticks(float(jm.to_ticks(pose)[k]) + pose_err_deg[k] / 360 * 4096)
    args = SimpleNamespace(port="emulated", robot=profile.name, baud=None, output=out, yes=yes)
    ask = (lambda prompt: answers.pop(0)) if answers is not None else input
    code = cmd_calibrate(args, serial_factory=factory, clock=clock, ask=ask)
    return code, emu


def test_calibrate_writes_backs_up_and_play_uses_it(tmp_path, capsys):
    p = load_profile("sts_kit")
    err = np.zeros(p.n_joints)
    err[p.joint_names.index("l_knee")] = 3.0
    code, emu = _calibrate(p, err, yes=False, answers=["", ""])
    assert code == 0
    assert not any(sv.torque for sv in emu.servos.values())           # torque off while posing
    assert "torque is OFF on every servo" in capsys.readouterr().out  # and after: said so
    path = calibration.default_path("sts_kit")
    cal = calibration.load(path, p)
    assert cal.offsets_rad["l_knee"] == pytest.approx(math.radians(3.0), abs=2 * math.pi / 4096)
    assert abs(cal.offsets_rad["head_pan"]) < 1e-9
    first = path.read_text()
    # a second calibration keeps the first one as a backup
    err[p.joint_names.index("l_knee")] = -2.0
    assert _calibrate(p, err)[0] == 0
    backups = sorted(path.parent.glob("sts_kit.json.bak-*"))
    assert len(backups) == 1 and backups[0].read_text() == first
    assert calibration.load(path, p).offsets_rad["l_knee"] == pytest.approx(math.radians(-2.0), abs=1e-3)
    assert "backed up" in capsys.readouterr().out
    assert not list(path.parent.glob("*.tmp"))


def test_calibrate_refuses_implausible_offsets_and_keeps_the_file(tmp_path, capsys):
    p = load_profile("sts_kit")
    assert _calibrate(p, np.zeros(p.n_joints))[0] == 0
    path = calibration.default_path("sts_kit")
    before = path.read_bytes()
    err = np.zeros(p.n_joints)
    err[0] = 45.0
    assert _calibrate(p, err)[0] == 3
    assert "above 30 deg" in capsys.readouterr().err
    assert path.read_bytes() == before and not list(path.parent.glob("*.bak-*"))


def test_calibrate_without_a_terminal_asks_for_yes(capsys):
    p = load_profile("sts_kit")

    def no_tty(prompt):
        raise EOFError

    emu, factory, clock = _inproc(p)
    args = SimpleNamespace(port="emulated", robot="sts_kit", baud=None, output=None, yes=False)
    assert cmd_calibrate(args, serial_factory=factory, clock=clock, ask=no_tty) == 2     # was 130, the Ctrl-C code
    assert "--yes" in capsys.readouterr().err
    assert not calibration.default_path("sts_kit").exists()
    assert not any(sv.torque for sv in emu.servos.values())


def test_a_broken_calibration_file_is_reported_not_ignored(tmp_path, capsys):
    p = load_profile("sts_kit")
    path = calibration.default_path("sts_kit")
    path.parent.mkdir(parents=True)
    path.write_text('{"format": 1, "robot": "sts_kit", "joints": {"l_knee": {"offset_rad": "x"')
    emu, factory, clock = _inproc(p)
    args = SimpleNamespace(port="emulated", baud=None, rate_hz=None, no_audio=True, robot="sts_kit", log=None)
    assert play_on_port(args, short_dance(p), serial_factory=factory, clock=clock) == 2
    assert "cannot be read" in capsys.readouterr().err
    assert not any(sv.torque for sv in emu.servos.values())
    # check --port still checks the bus (QA: it printed only the error), and ends NOT READY
    args.json = True
    assert check_port(args, p, serial_factory=factory, clock=clock) == 2
    doc = json.loads(capsys.readouterr().out)
    cal = next(c for c in doc["checks"] if c["name"] == "calibration")
    assert doc["ready"] is False and cal["status"] == "FAIL" and "cannot be read" in cal["detail"]
    assert next(c for c in doc["checks"] if c["name"] == "servos")["status"] == "PASS"


def test_emulate_refuses_a_baud_the_sdk_cannot_open(capsys):
    """emulate --baud 12345 served a bus nothing could open (check and play refuse that baud; QA)."""
    from robodance.cli import main

    assert main(["emulate", "--robot", "op3", "--baud", "12345"]) == 2
    assert "the dynamixel-sdk opens only" in capsys.readouterr().err


def test_emulate_and_calibrate_parsers_register():
    import argparse

    from robodance.cli_hardware import add_parsers

    ap = argparse.ArgumentParser()
    add_parsers(ap.add_subparsers(dest="command"))
    a = ap.parse_args(["emulate", "--robot", "op3", "--fault", "silent:id=3", "--fault", "drop:id=2,count=1"])
    assert a.func.__name__ == "cmd_emulate" and len(a.fault) == 2
    c = ap.parse_args(["calibrate", "--port", "/dev/ttyUSB0", "--robot", "op3"])
    assert c.func.__name__ == "cmd_calibrate" and not c.yes


@pytest.mark.parametrize("edit,needle", [
    (lambda j: j.pop("l_knee"), "no offset for joints ['l_knee']"),
    (lambda j: j["l_knee"].update(servo_id=99), "calibrated as servo 99"),
    (lambda j: j["l_knee"].update(offset_rad="0.1"), "no valid offset_rad"),
    (lambda j: j["l_knee"].update(offset_rad=True), "no valid offset_rad"),
    # hand edits that were accepted or gave "calibrated as servo '14' ... servo 14" / "sign 1 ... 1"
    (lambda j: j["l_knee"].pop("servo_id"), "no valid servo_id"),
    (lambda j: j["l_knee"].update(servo_id=str(j["l_knee"]["servo_id"])), "no valid servo_id"),
    (lambda j: j["l_knee"].update(sign="1"), "must be 1 or -1 and a number of radians"),
    (lambda j: j["l_knee"].update(profile_offset_rad="0"), "must be 1 or -1 and a number of radians"),
    (lambda j: j["l_knee"].update(profile_offset_rad=10 ** 400), "must be 1 or -1 and a number of radians"),
])
def test_a_calibration_that_does_not_fit_the_robot_is_refused(tmp_path, edit, needle):
    """A joint without its offset, or with another servo's, would be driven off by its horn's error."""
    import json

    from robodance.errors import ProfileError

    p = load_profile("sts_kit")
    path = tmp_path / "cal.json"
    calibration.save(path, p, {n: 0.01 for n in p.joint_names})
    doc = json.loads(path.read_text())
    edit(doc["joints"])
    path.write_text(json.dumps(doc))
    with pytest.raises(ProfileError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        calibration.load(path, p)


@pytest.mark.parametrize("spec,needle", [("silent:id=99", "has no servo 99"), ("latency:ms=-5", "ms must be"),
                                         ("latency:ms=nan", "ms must be"), ("drop:count=-1", "count must be 1"),
                                         ("drop:count=0", "count must be 1"), ("vanish:id=3", "takes no id"),
                                         ("silent:after=-2", "must be >= 0"), ("latency:id=3", "needs ms="),
                                         ("drop:id=3,error=overheat", "error does nothing for drop"),
                                         ("silent:id=3,ms=5", "ms does nothing for silent"),
                                         ("latency:ms=5,count=2", "count does nothing for latency")])
def test_emulator_faults_that_could_never_fire_are_refused(spec, needle):
    from robodance.errors import InputError
    from robodance.hardware.emulator import EmulatedBus, Fault

    with pytest.raises(InputError, match=needle):
        EmulatedBus.from_profile(load_profile("op3"), faults=Fault.parse(spec))


@pytest.mark.parametrize("value", ["0", "-1", "abc", "99999999999"])
def test_a_bad_baud_rate_is_refused_by_the_parser(value, capsys):
    from robodance.cli import main

    with pytest.raises(SystemExit) as e:
        main(["check", "--port", "/dev/null", "--baud", value])
    assert e.value.code == 2
    assert "--baud" in capsys.readouterr().err


def test_check_with_a_song_and_a_port_is_refused_not_half_done(short_song, capsys):
    """check --port verifies only the bus; given a song too, it printed READY and exit 0 without
    the dance's dry run, and the user took the dance as checked (QA, session 12)."""
    from robodance.cli import main

    assert main(["check", str(short_song), "--port", "/dev/null"]) == 2
    err = capsys.readouterr().err
    assert "takes no dance (a song given)" in err and "robodance check SONG" in err
    # the dance options were dropped without a word too (review, session 12)
    assert main(["check", "--port", "/dev/null", "--seed", "3", "--no-beat-align"]) == 2
    assert "(--seed, --no-beat-align given)" in capsys.readouterr().err


def test_a_calibration_offset_too_large_for_a_float_is_refused(tmp_path):
    from robodance.errors import ProfileError

    p = load_profile("sts_kit")
    path = tmp_path / "cal.json"
    calibration.save(path, p, {n: 0.0 for n in p.joint_names})
    path.write_text(path.read_text().replace('"offset_rad": 0.0', '"offset_rad": 1' + "0" * 400, 1))
    with pytest.raises(ProfileError, match="not plausible"):
        calibration.load(path, p)


def test_bus_settings_that_cannot_work_are_found_without_hardware():
    from robodance.errors import ProfileError
    from robodance.hardware.live import check_bus_settings

    op3, sts = load_profile("op3"), load_profile("sts_kit")
    check_bus_settings(op3)
    check_bus_settings(op3, rate_hz=250.0)
    check_bus_settings(op3, baud=115200, rate_hz=20.0)
    # the SDK's own PortHandler refuses these rates when the port opens
    with pytest.raises(ProfileError, match=r"--baud 1234567: the dynamixel-sdk opens only .*1000000"):
        check_bus_settings(op3, baud=1234567)
    with pytest.raises(ProfileError, match="feetech-servo-sdk opens only"):
        check_bus_settings(sts, baud=2000000)
    # 20 goals at 115200 baud take longer than a 10 ms period
    with pytest.raises(ProfileError, match=r"too slow for streaming at 100 Hz \(the profile's rate_hz\): the goal write .* stream at --rate-hz 55"):
        check_bus_settings(op3, baud=115200)
    # the rate it names is the fastest that works (it named 400 where 450 passed)
    check_bus_settings(op3, baud=115200, rate_hz=55)
    with pytest.raises(ProfileError, match="rate-hz 55 or less"):
        check_bus_settings(op3, baud=115200, rate_hz=56)
    # fits, but each servo is read only every 180 ms (one or two replies per tick): a warning
    assert "read only every 180 ms" in check_bus_settings(sts, baud=115200)[0]
    assert check_bus_settings(op3, rate_hz=5.0)[0].startswith("each servo is read only every 200 ms")
    assert check_bus_settings(op3) == [] and check_bus_settings(op3, rate_hz=250.0) == []
    check_bus_settings(op3, baud=9600, streaming=False)      # calibrate: the SDK opens 9600
    # one read per tick on Protocol 1.0: 20 AX-12A stream at 100 Hz (with the warning), as the emulator shows
    import dataclasses

    ax = dataclasses.replace(op3, bus=dataclasses.replace(op3.bus, protocol=1.0),
                             joints=tuple(dataclasses.replace(j, servo_model="AX-12A",
                                                              max_velocity_rad_s=min(j.max_velocity_rad_s, 5.0))
                                          for j in op3.joints))
    w = check_bus_settings(ax)
    assert w and "one servo's position can be read per tick" in w[0]
    # the profile's Return Delay Time counts: 500 us per reply does not fit at 400 Hz
    slow = dataclasses.replace(op3, bus=dataclasses.replace(op3.bus, return_delay_us=500))
    check_bus_settings(op3, rate_hz=400.0)
    with pytest.raises(ProfileError, match="too slow for streaming at 400 Hz"):
        check_bus_settings(slow, rate_hz=400.0)


@pytest.mark.parametrize("command", ["check", "play"])
def test_a_profile_baud_too_slow_for_its_rate_is_refused_before_any_work(command, tmp_path, capsys):
    from robodance.cli import main

    text = (Path(__file__).resolve().parents[1] / "hardware" / "op3.toml").read_text()
    prof = tmp_path / "slow.toml"
    prof.write_text(text.replace("baud = 1000000", "baud = 115200"))
    args = [command, "--robot", str(prof)] + (["--port", str(tmp_path / "tty"), "--yes"] if command == "play" else [])
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "baud 115200 is too slow for streaming at 100 Hz" in err and "Traceback" not in err


@pytest.mark.parametrize("command", ["check-song", "check-port", "calibrate"])
def test_a_profile_whose_model_is_broken_is_refused_by_every_command(command, tmp_path, capsys):
    """check --port said READY and calibrate wrote a file for profiles that play refuses; a broken
    MJCF was exit 1 (a FAIL verdict) instead of bad input."""
    from robodance.cli import main

    text = (Path(__file__).resolve().parents[1] / "hardware" / "op3.toml").read_text()
    (tmp_path / "broken.xml").write_text("<mujoco><worldbody><nonsense/></worldbody></mujoco>")
    prof = tmp_path / "mine.toml"
    prof.write_text(text.replace('mjcf = "op3.xml"', 'mjcf = "broken.xml"'))
    assert 'mjcf = "broken.xml"' in prof.read_text()
    port = str(tmp_path / "no-such-port")         # never opened: the profile is refused first
    args = {"check-song": ["check", str(tmp_path / "no-song.wav"), "--robot", str(prof)],
            "check-port": ["check", "--port", port, "--robot", str(prof)],
            "calibrate": ["calibrate", "--port", port, "--robot", str(prof), "--yes",
                          "--output", str(tmp_path / "cal.json")]}[command]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "could not load the robot model" in err and "broken.xml" in err
    assert not (tmp_path / "cal.json").exists()


def test_calibrate_describes_the_zero_pose_of_the_model(tmp_path, capsys):
    """The built-in models' zero pose has the arms out to the sides (sim/README.md; forward
    kinematics puts the elbow level with the shoulder): the prompt said 'arms straight down', and a
    user who followed it was refused for offsets above 30 deg."""
    import mujoco

    from robodance.sim.simulate import load_model

    p = load_profile("op3")
    m = load_model(p)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    sho = d.body("l_sho_pitch_link").xpos
    el = d.body("l_el_link").xpos
    assert abs(el[2] - sho[2]) < 0.03 and abs(el[1] - sho[1]) > 0.08       # out to the side, level
    code, _ = _calibrate(p, np.zeros(p.n_joints), yes=False, answers=["", ""], out=str(tmp_path / "c.json"))
    assert code == 0
    out = capsys.readouterr().out
    assert "arms straight out to the sides" in out and "straight down" not in out.split("legs")[0]


@pytest.mark.parametrize("change,needle", [("offset", "was calibrated with offset_deg 0 and sign 1"),
                                           ("sign", "and sign 1; the profile now has 0 and -1")])
def test_a_calibration_made_before_the_profile_offset_or_sign_changed_is_refused(change, needle, tmp_path):
    """The offset is measured against the profile's offset_deg and sign: applied on top of edited
    ones it moved the joint's zero by the edit, and check --port still said 'PASS calibration'."""
    import dataclasses

    from robodance.errors import ProfileError

    p = load_profile("sts_kit")
    path = tmp_path / "cal.json"
    calibration.save(path, p, {n: 0.01 for n in p.joint_names})
    calibration.load(path, p)                                       # unchanged: fine
    k = next(i for i, j in enumerate(p.joints) if j.offset_rad == 0.0 and j.sign == 1)
    j = p.joints[k]
    j2 = dataclasses.replace(j, offset_rad=math.radians(25.0)) if change == "offset" else dataclasses.replace(j, sign=-1)
    q = dataclasses.replace(p, joints=p.joints[:k] + (j2,) + p.joints[k + 1:])
    with pytest.raises(ProfileError, match=needle):
        calibration.load(path, q)


def test_the_calibration_file_of_any_robot_name_stays_in_the_calibration_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("ROBODANCE_CALIBRATION_DIR", str(tmp_path / "cal"))
    for name in ("../escaped", "", "lab/bot1", ".hidden", "ü-bot"):
        path = calibration.default_path(name)
        assert path.parent == tmp_path / "cal" and not path.name.startswith("."), (name, path)
    # names that worked before keep their file (review: 'OP3 lab.json' was looked up as 'OP3_lab.json')
    for name in ("ü-bot", "op3", "OP3 lab", "bot (v2)"):
        assert calibration.default_path(name).name == f"{name}.json"


def test_a_calibration_written_under_an_old_file_name_is_still_found(tmp_path, monkeypatch):
    import dataclasses

    monkeypatch.setenv("ROBODANCE_CALIBRATION_DIR", str(tmp_path / "cal"))
    p = dataclasses.replace(load_profile("sts_kit"), name="lab/bot1")
    old = tmp_path / "cal" / "lab" / "bot1.json"                # where the subfolder name put it
    old.parent.mkdir(parents=True)
    calibration.save(old, p, {n: 0.01 for n in p.joint_names})
    cal = calibration.load_for(p)
    assert cal is not None and cal.source == str(old.resolve())


def test_the_emulated_servos_do_not_answer_at_another_baud(capsys):
    """The emulator answered at any baud, so a profile whose baud differs from the robot's could not
    be caught against it; like real servos it now hears only garbage at another rate."""
    p = load_profile("op3")
    emu, factory, clock = _inproc(p)
    assert check_port(SimpleNamespace(port="emulated", baud=2000000), p, serial_factory=factory, clock=clock) == 3
    assert "no servo answered" in capsys.readouterr().out
    emu, factory, clock = _inproc(p)
    assert check_port(SimpleNamespace(port="emulated", baud=None), p, serial_factory=factory, clock=clock) == 0


def test_the_pseudo_terminal_knows_the_baud_the_host_set():
    import os
    import termios

    from robodance.hardware.emulator import _pty_baud

    master, slave = os.openpty()
    try:
        attrs = termios.tcgetattr(slave)
        attrs[4] = attrs[5] = termios.B115200
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        assert _pty_baud(slave) == 115200 and _pty_baud(master) == 115200
    finally:
        os.close(master)
        os.close(slave)


@pytest.mark.parametrize("then,code", [(EOFError, 2), (KeyboardInterrupt, 130)])
def test_calibrate_aborted_after_torque_off_says_the_robot_is_limp(then, code, capsys):
    """Enter once, then the input ends (EOF) or Ctrl-C: the robot is limp and the user is told so
    (the Ctrl-C said only "nothing was written")."""
    p = load_profile("sts_kit")
    answers = iter([""])

    def ask(prompt):
        try:
            return next(answers)
        except StopIteration:
            raise then from None

    emu, factory, clock = _inproc(p)
    args = SimpleNamespace(port="emulated", robot="sts_kit", baud=None, output=None, yes=False)
    assert cmd_calibrate(args, serial_factory=factory, clock=clock, ask=ask) == code
    assert "torque is OFF on every servo" in capsys.readouterr().err
    assert not calibration.default_path("sts_kit").exists()


def test_calibrate_checks_its_output_before_the_robot_goes_limp(tmp_path, capsys):
    """A bad --output failed only at the write, after torque off and the posing (review)."""
    (tmp_path / "f").write_text("")
    p = load_profile("sts_kit")
    code, emu = _calibrate(p, np.zeros(p.n_joints), out=str(tmp_path / "f" / "cal.json"))
    assert code == 2 and "is a file, not a folder" in capsys.readouterr().err
    assert all(sv.last_rx_s is None for sv in emu.servos.values())       # the bus was never opened


def test_calibrate_refuses_up_front_without_a_terminal(capsys, monkeypatch):
    """With stdin closed it opened the bus, scanned, printed the prompt, then exited 130."""
    import io

    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    opened = []
    args = SimpleNamespace(port="emulated", robot="sts_kit", baud=None, output=None, yes=False)
    assert cmd_calibrate(args, serial_factory=lambda *a: opened.append(a)) == 2
    assert "no terminal here" in capsys.readouterr().err and not opened


def test_calibrate_never_replaces_a_file_that_is_not_a_calibration(tmp_path, capsys, monkeypatch):
    """QA: calibrate --output song.ogg replaced the song ('previous calibration backed up to ...');
    and an unknown robot is named before the missing terminal."""
    import io

    song = tmp_path / "song.ogg"
    song.write_bytes(b"OggS the user's song")
    args = SimpleNamespace(port="emulated", robot="sts_kit", baud=None, output=str(song), yes=True)
    opened = []
    assert cmd_calibrate(args, serial_factory=lambda *a: opened.append(a)) == 2
    assert "is not a robodance calibration" in capsys.readouterr().err and not opened   # before the bus
    assert song.read_bytes() == b"OggS the user's song" and not list(tmp_path.glob("song.ogg.bak-*"))
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    bad = SimpleNamespace(port="emulated", robot="nobot", baud=None, output=None, yes=False)
    assert cmd_calibrate(bad) == 2
    err = capsys.readouterr().err
    assert "nobot" in err and "no terminal" not in err


def test_check_port_at_a_baud_too_slow_to_stream_still_checks_the_bus(tmp_path, capsys):
    """check --port --baud 57600 (the X series' factory baud) was refused before looking at the bus."""
    text = (Path(__file__).resolve().parents[1] / "hardware" / "op3.toml").read_text()
    prof = tmp_path / "slow.toml"
    prof.write_text(text.replace("baud = 1000000", "baud = 115200").replace('mjcf = "op3.xml"',
                    f'mjcf = "{Path(__file__).resolve().parents[1] / "sim" / "op3.xml"}"'))
    p = load_profile(prof)
    emu, factory, clock = _inproc(p)
    assert check_port(SimpleNamespace(port="emulated", baud=None), p, serial_factory=factory, clock=clock) == 2
    io = capsys.readouterr()
    assert "servo 20" in io.out and "NOT READY: the bus settings cannot stream" in io.out
    assert "not ready to stream" in io.err and "too slow for streaming at 100 Hz" in io.err


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs resource limits (POSIX)")
def test_a_backup_that_does_not_fit_on_the_disk_leaves_no_broken_copy(tmp_path):
    """QA: on a full disk calibrate left a 0-byte or truncated '.bak-...' that later messages told the
    user to restore. A file-size limit stands in for the full disk (in a child process)."""
    cal = tmp_path / "op3.json"
    cal.write_bytes(b"x" * 20000)
    code = ("import os, resource, signal, sys\n"
            "from robodance.hardware.files import backup_existing\n"
            "def no_link(*a):\n"
            "    raise OSError(18, 'Invalid cross-device link')\n"
            "os.link = no_link\n"                      # a filesystem without hard links: the copy is made

            "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
            "resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192))\n"
            "try:\n"
            f"    backup_existing({str(cal)!r})\n"
            "except OSError as e:\n"
            "    print(e.filename, e.strerror); sys.exit(7)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 7, r.stderr
    assert ".bak-" in r.stdout and "op3.json, which is unchanged" in r.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["op3.json"]
    assert cal.read_bytes() == b"x" * 20000
    # a run log's backup is a hard link where it can be: complete, whatever the space left
    from robodance.hardware.files import backup_existing

    bak = backup_existing(cal, link=True)
    assert bak.read_bytes() == cal.read_bytes() and os.stat(bak).st_ino == os.stat(cal).st_ino


def test_calibrate_replaces_a_broken_calibration_file_of_the_robot(tmp_path, capsys):
    """The robot's own file, truncated by a full disk, is what 'calibrate' is run to fix (second
    review: the check for --output refused it too, a dead end)."""
    p = load_profile("sts_kit")
    path = calibration.default_path("sts_kit")
    path.parent.mkdir(parents=True)
    path.write_text('{"format": 1, "robot": "sts_ki')
    assert _calibrate(p, np.zeros(p.n_joints))[0] == 0
    assert calibration.load(path, p).robot == "sts_kit"
    assert [b.read_text() for b in path.parent.glob("sts_kit.json.bak-*")] == ['{"format": 1, "robot": "sts_ki']


def test_a_backup_keeps_the_content_of_a_linked_file_and_never_replaces_a_backup(tmp_path, monkeypatch):
    """Review: a symlinked calibration got a link to the link as its 'backup' (it followed later edits
    of the target), and a name another run took meanwhile was replaced."""
    from robodance.hardware import files

    target = tmp_path / "dotfiles" / "op3.json"
    target.parent.mkdir()
    target.write_text("old content")
    link = tmp_path / "op3.json"
    link.symlink_to(target)
    bak = files.backup_existing(link)
    target.write_text("changed later")
    assert not bak.is_symlink() and bak.read_text() == "old content"
    # another run takes the name between the check and the link: the next name is used
    real = os.link
    taken = []

    def racing_link(src, dst, **kw):
        if not taken:
            taken.append(dst)
            Path(dst).write_text("the other run's backup")
        return real(src, dst, **kw)

    monkeypatch.setattr(files.os, "link", racing_link)
    bak2 = files.backup_existing(link, link=True)
    assert Path(taken[0]).read_text() == "the other run's backup" and bak2 != Path(taken[0])
    assert bak2.read_text() == "changed later"
