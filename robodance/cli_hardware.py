"""CLI layer of the live hardware path: ``emulate``, ``calibrate``, ``play --port``, ``check --port``.

The lead's cli.py calls :func:`add_parsers`, :func:`play_on_port` and :func:`check_port`.
Heavy imports (SDKs, numpy-heavy modules) happen inside the handlers so
``robodance --help`` stays fast. This module prints; the libraries only log.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading


def _print(msg: str, stream) -> None:
    # a lost terminal (EIO) or a closed pipe must not turn a stop's message into a new error
    try:
        print(msg, file=stream, flush=True)
    except (OSError, ValueError):
        pass


def _err(msg: str) -> None:
    _print(f"robodance: error: {msg}", sys.stderr)


def _warn(msg: str) -> None:
    _print(f"robodance: warning: {msg}", sys.stderr)


def _say(msg: str) -> None:
    _print(msg, sys.stdout)


# ---------------------------------------------------------------------------
# parsers


def baud_rate(text: str) -> int:
    """argparse type of --baud: a whole number of bit/s in the range any servo bus uses."""
    import argparse

    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number of bit/s, got {text!r}") from None
    if not 1200 <= v <= 10_500_000:
        raise argparse.ArgumentTypeError(f"must be between 1200 and 10500000 bit/s, got {v}")
    return v


def add_parsers(subparsers) -> None:
    """Add the ``emulate`` and ``calibrate`` subcommands."""
    p = subparsers.add_parser(
        "emulate", help="serve an emulated servo bus on a pseudo-terminal (prints its path first)",
        description="Emulate the servo bus of a robot on a pseudo-terminal: the first line printed is the port "
                    "path to pass as --port; serves until Ctrl-C.")
    p.add_argument("--robot", type=os.path.expanduser, required=True, help="built-in robot name or profile .toml")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="inject a fault, e.g. 'silent:id=5,after=10', 'drop:id=3,count=2', "
                        "'alert:id=4,error=overheat,after=5', 'corrupt:id=2,after=5', 'vanish:after=20', "
                        "'latency:ms=40', 'junk:id=2' (repeatable; ';' separates several). after=SECONDS since "
                        "the emulator started, after_writes=N goal writes; count=N replies hit (drop, corrupt, "
                        "junk, alert, silent)")
    p.add_argument("--baud", type=baud_rate, default=None, help="bus baud rate (default: the profile's)")
    p.add_argument("--pose", choices=("stand", "zero"), default="stand",
                   help="where the emulated servos are at power-on (default: stand)")
    p.set_defaults(func=cmd_emulate)

    c = subparsers.add_parser(
        "calibrate", help="record each joint's zero offset into the robot's calibration file",
        description="Switch torque off, let you pose the robot in its zero pose (every joint at 0 in the MJCF "
                    "convention), and record the offsets that 'robodance play --port' then uses. An existing "
                    "calibration file is backed up first.")
    c.add_argument("--port", type=os.path.expanduser, required=True, help="serial port, e.g. /dev/ttyUSB0")
    c.add_argument("--robot", type=os.path.expanduser, required=True, help="built-in robot name or profile .toml")
    c.add_argument("--baud", type=baud_rate, default=None, help="bus baud rate (default: the profile's)")
    c.add_argument("--output", type=os.path.expanduser, default=None, help="calibration file (default: the per-robot file in the config dir)")
    c.add_argument("--yes", action="store_true", help="do not ask for confirmation (the robot is already posed)")
    c.set_defaults(func=cmd_calibrate)


# ---------------------------------------------------------------------------
# emulate


def cmd_emulate(args) -> int:
    from robodance.errors import RobodanceError
    from robodance.hardware.clock import MonotonicClock
    from robodance.hardware.emulator import EmulatedBus, Fault, serve_pty
    from robodance.robot.profile import load_profile

    try:
        profile = load_profile(args.robot)
        from robodance.hardware.live import check_bus_settings

        # a baud the SDK will not open: an emulator at it could only be reached by nothing (QA, session 12)
        check_bus_settings(profile, baud=args.baud, streaming=False)
        faults = [f for spec in args.fault for f in Fault.parse(spec)]
        pose = None if args.pose == "stand" else [0.0] * profile.n_joints
        bus = EmulatedBus.from_profile(profile, clock=MonotonicClock(), baud=args.baud, faults=faults, pose_rad=pose)
    except RobodanceError as e:
        _err(str(e))
        return e.exit_code
    stop = threading.Event()

    def handler(signum, frame):
        stop.set()

    # handlers only in the main thread (main() may run in another; then stop it by killing the process)
    main_thread = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)} if main_thread else {}
    try:
        serve_pty(bus, on_ready=lambda path: print(path, flush=True), stop=stop.is_set)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    if bus.vanished:
        print("emulated port vanished (fault)", file=sys.stderr, flush=True)
    return 0


# ---------------------------------------------------------------------------
# play


class _StopFlag:
    def __init__(self) -> None:
        self._ev = threading.Event()
        self.signum = None

    def set(self, signum: int) -> None:
        if self.signum is None:
            self.signum = signum
        self._ev.set()

    def is_set(self) -> bool:
        return self._ev.is_set()


def _install_signals(flag: _StopFlag):
    if threading.current_thread() is not threading.main_thread():
        return {}

    from robodance import terminal

    def handler(signum, frame):
        if signum == getattr(signal, "SIGHUP", None):
            terminal.hang_up()
        flag.set(signum)

    # SIGHUP too (not under nohup): a closed terminal or a dropped ssh session killed the stream at
    # once, no safe stop
    sigs = [signal.SIGINT, signal.SIGTERM] + ([signal.SIGHUP] if terminal.handles_hangup() else [])
    return {s: signal.signal(s, handler) for s in sigs}


def _restore_signals(old) -> None:
    for s, h in old.items():
        signal.signal(s, h)


def _calibration(args, profile):
    from robodance.hardware import calibration

    cal = calibration.load_for(profile, getattr(args, "calibration", None))
    if cal is None:
        _warn(f"no calibration for robot {profile.name!r} (run 'robodance calibrate --port PORT --robot "
              f"{profile.name}'); using the profile's offsets")
        return None
    _say(f"using calibration {cal.source}")
    return cal.offsets_rad


def run_inputs(args, profile, song) -> dict:
    """What a run reads (description -> file), which no output may replace: the song, the robot's
    profile and model, and its calibration (``--calibration``, else the robot's own file)."""
    from robodance.hardware import calibration

    return {"the song": song, "the robot profile": profile.source or None, "the robot's model": profile.mjcf_path(),
            "the robot's calibration file": (getattr(args, "calibration", None)
                                             or calibration.default_path(profile.name))}


def refuse_log_path(log_path, *, inputs: dict) -> None:
    """A run log never replaces what the run reads (``inputs``: description -> file) nor an existing
    file that is not a run log (QA: --log onto the calibration file play had just read replaced it);
    an earlier run log is kept as a backup when the new one is written."""
    from robodance.errors import InputError
    from robodance.fileio import refuse_inputs
    from robodance.hardware.live import is_run_log

    refuse_inputs(log_path, what="--log", inputs=inputs)
    if os.path.exists(log_path) and not is_run_log(log_path):
        raise InputError(f"--log {str(log_path)!r} exists and is not a robodance run log; give another path "
                         "(it would be replaced)")


def play_on_port(args, dance, *, serial_factory=None, clock=None, player=None, stop_flag=None) -> int:
    """Stream ``dance`` (``.trajectory``, ``.profile``, ``.audio_path``) to the servos on ``args.port``.

    Keyword arguments are for tests and the benchmark (an in-process emulated port, a
    virtual clock, a player); the CLI passes none. Returns the exit code: 0 done,
    1 unsafe command, 2 bad input, 3 hardware fault, 130 Ctrl-C, 143 SIGTERM.
    """
    from robodance.errors import RobodanceError
    from robodance.hardware.audio_out import open_player
    from robodance.hardware.clock import MonotonicClock
    from robodance.hardware.live import latency_timer_ms, open_profile_bus, run_live, stream_margin_ms

    profile = dance.profile
    clock = clock or MonotonicClock()
    flag = stop_flag or _StopFlag()
    old = _install_signals(flag) if stop_flag is None else {}
    try:
        cal = _calibration(args, profile)
        log_mtime = None
        if getattr(args, "log", None):
            from robodance.fileio import check_writable

            check_writable(args.log, what="--log")        # before anything moves
            refuse_log_path(args.log, inputs=run_inputs(args, profile, getattr(dance, "audio_path", None)))
            log_mtime = os.stat(args.log).st_mtime_ns if os.path.exists(args.log) else None
        if player is None:
            player, warning = open_player(getattr(dance, "audio_path", None),
                                          no_audio=bool(getattr(args, "no_audio", False)), clock=clock)
            if warning:
                _warn(warning)
        rate = getattr(args, "rate_hz", None) or profile.bus.rate_hz
        lt = latency_timer_ms(args.port)
        if lt is not None and lt > 0.5 * 1000.0 / rate:
            # the position replies of one tick must be back before the next one (the stream loop
            # pipelines them by one period); a slower adapter makes every read late
            from robodance.errors import HardwareError

            raise HardwareError(f"the USB latency timer of {args.port} is {lt} ms, too long for streaming at "
                                f"{rate:g} Hz (replies must arrive within half of the {1000.0 / rate:g} ms period); "
                                f"set it to 1 ms (echo 1 | sudo tee /sys/bus/usb-serial/devices/"
                                f"{os.path.basename(os.path.realpath(args.port))}/latency_timer, or a udev rule "
                                f"ATTR{{latency_timer}}=\"1\"), or stream at --rate-hz {int(500.0 / lt)} or less")
        if lt is not None and lt > 2:
            _warn(f"the USB latency timer of {args.port} is {lt} ms: reads are slow; set it to 1 ms "
                  "(udev rule ATTR{latency_timer}=\"1\")")
        bus = open_profile_bus(profile, args.port, baud=getattr(args, "baud", None), serial_factory=serial_factory,
                               clock=clock if getattr(clock, "virtual", False) else None,
                               stream_margin_ms=stream_margin_ms(args.port, rate))
        result = run_live(profile, dance.trajectory, bus=bus, clock=clock, audio=player,
                          rate_hz=getattr(args, "rate_hz", None), calibration_rad=cal,
                          log_path=getattr(args, "log", None), stop_flag=flag, on_progress=_say)
    except RobodanceError as e:
        _err(str(e))
        return e.exit_code
    finally:
        _restore_signals(old)
    if result.exit_code == 0:
        _say(f"dance completed: {result.dance_ticks} ticks, {result.missed_deadlines} missed deadlines"
             + (f", {result.missed_replies} replies missed and recovered on retry" if result.missed_replies else "")
             + f"; {result.torque}")
    else:
        _err(f"dance stopped: {result.message}; {result.torque}"
             + (f" ({result.missed_replies} replies missed and recovered on retry before)" if result.missed_replies
                else ""))
    if result.servo_lag_s is not None:
        # positions are read once a tick, right after a write: a servo that reaches each goal at once
        # and one that trails it by a whole tick read the same (QA: 143 ms at 7 Hz for a fast servo)
        half_ms = 500.0 / (getattr(args, "rate_hz", None) or profile.bus.rate_hz)
        _say(f"the servos trailed their commands by {1000 * result.servo_lag_s:.0f} ms, +- {half_ms:.0f} ms (median "
             f"over the moving joints; read once a control period); the profile commands "
             f"{1000 * profile.bus.command_lead_s:.0f} ms ahead (command_lead_ms)"
             + ("; stream at 100 Hz or more for a figure to set command_lead_ms by" if half_ms > 5.0 + 1e-9 else ""))
    if getattr(args, "log", None):
        if os.path.exists(args.log) and os.stat(args.log).st_mtime_ns != log_mtime:
            _say(f"run log: {args.log}")
        else:
            _err(f"no run log was written to {args.log} (see the warning above)")
            if result.exit_code == 0:
                return 2                  # the dance went well, but the log asked for is not there (QA: exit 0)
    return result.exit_code


# ---------------------------------------------------------------------------
# check


def check_port(args, profile, *, serial_factory=None, clock=None) -> int:
    """Verify the bus without moving anything. Exit 0 when ready, 3 when not."""
    from robodance.errors import RobodanceError
    from robodance.hardware.check import check_bus, format_report
    from robodance.hardware.live import check_bus_settings

    try:
        from robodance.sim.simulate import check_model

        check_model(profile)              # what play would refuse is refused here too, before the port
        baud = getattr(args, "baud", None)
        check_bus_settings(profile, baud=baud, streaming=False)      # a baud the SDK will not open
        cannot_stream = None
        try:
            for w in check_bus_settings(profile, baud=baud, rate_hz=getattr(args, "rate_hz", None)):
                _warn(w)
        except RobodanceError as e:
            # the bus is still checked (nothing moves; 57600 is the X series' factory baud): the
            # verdict says play would refuse this rate at this baud
            cannot_stream = e
        report = check_bus(profile, args.port, baud=baud, serial_factory=serial_factory,
                           clock=clock, calibration_path=getattr(args, "calibration", None))
    except RobodanceError as e:
        _err(str(e))
        return e.exit_code
    if getattr(args, "json", False):
        import json

        doc = report.to_json()
        if cannot_stream is not None:
            doc["ready"], doc["cannot_stream"] = False, str(cannot_stream)
        print(json.dumps(doc, default=str), flush=True)        # values may be numpy numbers
    else:
        text = format_report(report)
        if cannot_stream is not None and report.ok:
            # the servos' checks stand; the verdict is play's: it would refuse these bus settings
            text = text.rsplit("\n", 1)[0] + "\nNOT READY: the bus settings cannot stream (below)"
        print(text, flush=True)
    if cannot_stream is not None:
        _err(f"not ready to stream: {cannot_stream}")
    failed = {c.name for c in report.checks if c.status == "FAIL"}
    if failed - {"calibration"}:
        return 3
    if failed:
        return 2                          # the servos pass; the calibration file is what play would refuse
    return cannot_stream.exit_code if cannot_stream is not None else 0


# ---------------------------------------------------------------------------
# calibrate


def cmd_calibrate(args, *, serial_factory=None, clock=None, ask=input) -> int:
    from pathlib import Path

    from robodance.errors import InputError, RobodanceError
    from robodance.hardware import calibration
    from robodance.hardware.joint_map import JointMap
    from robodance.hardware.live import bus_check_message, check_bus_settings, open_profile_bus, verify_bus
    from robodance.robot.profile import load_profile

    limp = False                          # torque is off: every abort must say the robot is limp
    try:
        profile = load_profile(args.robot)
        from robodance.sim.simulate import check_model

        check_model(profile)              # a profile play refuses gets no calibration file
        check_bus_settings(profile, baud=args.baud, streaming=False)      # a baud the SDK will not open
        out = Path(args.output) if args.output else calibration.default_path(profile.name)
        from robodance.fileio import check_writable, json_keys

        check_writable(out, what="--output" if args.output else "the calibration file")   # before torque goes off
        if args.output and out.is_file() and not {"format", "robot", "joints"} <= (json_keys(out) or set()):
            # (QA: --output song.ogg replaced the song, "previous calibration backed up to song.ogg.bak-...");
            # the robot's own file may be broken (a full disk): replacing it, backed up, is the way out
            raise InputError(f"--output {str(out)!r} exists and is not a robodance calibration; give another "
                             "path (it would be replaced)")
        if not args.yes and ask is input and (sys.stdin is None or not sys.stdin.isatty()):
            # as play does: the two confirmations need a terminal (it opened the bus, scanned, then exit 130)
            _err("calibrate asks you to confirm twice and there is no terminal here: run it in a terminal, or "
                 "pose the robot in its zero pose first and use --yes")
            return 2
        jm = JointMap.from_profile(profile)
        bus = open_profile_bus(profile, args.port, baud=args.baud, serial_factory=serial_factory, clock=clock, jmap=jm)
        bus.open()
        try:
            chk = verify_bus(bus, profile)
            if not chk.ok:
                _err(bus_check_message(chk, profile, bus))
                return 3
            if not args.yes:
                print("Torque will be switched OFF on every servo: hold or support the robot now.", flush=True)
                if not _confirm(ask, "Press Enter to switch torque off (Ctrl-C to abort): "):
                    return 2
            limp = True
            failed = bus.set_torque(False)
            if failed:
                _err(f"servos {failed} did not acknowledge torque off")
                return 3
            if not args.yes:
                from robodance.paths import asset_dir

                mjcf = profile.mjcf_path()
                # the built-in models' zero pose (sim/README.md): arms out to the sides, not down
                looks = (" (arms straight out to the sides, level with the shoulders; legs straight down; "
                         "head facing forward)" if mjcf.parent.resolve() == asset_dir("sim").resolve() else "")
                print(f"Pose {profile.name} in its zero pose: every joint at 0 deg as in its model {mjcf.name}"
                      f"{looks}.", flush=True)
                if not _confirm(ask, "Press Enter to record the offsets: "):
                    _err("calibration aborted; nothing was written; torque is OFF on every servo (the robot is limp)")
                    return 2
            r = bus.read_positions_rad()
            if r.missing:
                _err(f"servos {list(r.missing)} did not report their position")
                return 3
            offsets = calibration.compute_offsets(profile, r.servo_rad)
            ticks = dict(zip(profile.joint_names, bus.rad_to_ticks(r.servo_rad).tolist()))
        finally:
            bus.close()
        out.parent.mkdir(parents=True, exist_ok=True)
        backup = calibration.save(out, profile, offsets, present_ticks=ticks, port=args.port)
    except RobodanceError as e:
        _err(str(e))
        return e.exit_code
    except KeyboardInterrupt:
        _err("calibration aborted; nothing was written"
             + ("; torque is OFF on every servo (the robot is limp)" if limp else ""))
        return 130
    if backup is not None:
        print(f"previous calibration backed up to {backup}")
    worst = max(offsets.items(), key=lambda kv: abs(kv[1]))
    print(f"calibration written to {out} ({len(offsets)} joints; largest offset {worst[0]} "
          f"{math.degrees(worst[1]):+.1f} deg); torque is OFF on every servo (the robot is limp)")
    return 0


def _confirm(ask, prompt: str) -> bool:
    try:
        ask(prompt)
        return True
    except EOFError:
        # Ctrl-D at the prompt, or input that ran out (a pipe): either way no one confirmed
        _err("no confirmation (end of input); pose the robot first and re-run, or pass --yes")
        return False
