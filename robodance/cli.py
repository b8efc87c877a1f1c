"""The ``robodance`` command line. The only place that prints, prompts or makes folders.

Heavy modules (librosa, mujoco, torch, serial SDKs) are imported inside the
command handlers, so ``robodance --help`` answers at once.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path

from robodance import __version__
from robodance.cli_hardware import _err  # one error printer (it survives a lost terminal); light module
from robodance.errors import InputError, RobodanceError
from robodance.paths import user_path

EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_HARDWARE, EXIT_INTERRUPT = 0, 1, 2, 3, 130


class _Parser(argparse.ArgumentParser):
    """argparse that exits 2 with one line (no usage dump) on bad usage."""

    def error(self, message: str) -> None:  # noqa: D401
        self.exit(EXIT_USAGE, f"robodance: error: {message} (see '{self.prog} --help')\n")


class _Progress:
    """Stage-by-stage progress on stderr (a spinner on a terminal, plain lines otherwise)."""

    def __init__(self, quiet: bool = False) -> None:
        self.quiet = quiet
        self._status = None
        if not quiet and sys.stderr.isatty():
            from rich.console import Console

            self._status = Console(stderr=True).status("starting")
            self._status.start()

    def __call__(self, stage: str) -> None:
        if self.quiet:
            return
        if self._status is not None:
            self._status.update(f"{stage} ...")
        else:
            print(f"... {stage}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self._status is not None:
            self._status.stop()
            self._status = None


def _baud_rate(text: str) -> int:
    from robodance.cli_hardware import baud_rate          # (light: the SDKs load only when a port opens)

    return baud_rate(text)


def _add_tracker_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tracker", choices=("auto", "dsp", "learned", "committee"), default="auto",
                   help="beat tracker: auto (dsp; the network where dsp finds no beat), dsp, learned (the opt-in network in models/), or committee "
                        "(of learned, dsp and librosa: the one the other two back)")


def _add_dance_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("song", type=os.path.expanduser, nargs="?", default=None,
                   help="audio file (wav, mp3, ogg, flac); default: the built-in demo song")
    p.add_argument("--robot", type=os.path.expanduser, default="op3", help="built-in robot name (see 'robodance robots') or a profile .toml")
    p.add_argument("--seed", type=int, default=0, help="choreography seed: same seed, same dance (default 0)")
    p.add_argument("--method", default=None, help="choreography method: rule (default), graph (seed 002 motion graph) or random (ablation control)")
    p.add_argument("--seam", default=None, help="seam treatment between segments: blend (default), srm (seed 000 abnormal-frame optimisation with the spatial refinement model) or none (ablation)")
    p.add_argument("--no-beat-align", action="store_true", help="ablation: do not align the dance to the beats")
    p.add_argument("--rate-hz", type=float, default=None, help="control/stream rate (default: the profile's, 100 Hz)")
    _add_tracker_option(p)


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="robodance", description="Robot choreography for servo humanoids: a song in, a safe dance out.")
    ap.add_argument("--version", action="version", version=f"robodance {__version__}")
    ap.add_argument("-v", "--verbose", action="store_true", help="log what each stage does")
    ap.add_argument("--debug", action="store_true", help="show tracebacks of unexpected errors")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser("analyze", help="beats, downbeats and tempo of a song")
    p.add_argument("song", type=os.path.expanduser, help="audio file (wav, mp3, ogg, flac)")
    p.add_argument("--json", action="store_true", help="print JSON")
    _add_tracker_option(p)
    p.set_defaults(func=cmd_analyze)

    p = sub.add_parser("play", help="generate a dance and run it in simulation (--sim) or on a robot (--port)")
    _add_dance_options(p)
    p.add_argument("--sim", action="store_true", help="run in the MuJoCo simulator (the default without --port)")
    p.add_argument("--out", type=user_path, default=None, help="write choreography.json, poses.npz and report.json here")
    p.add_argument("--video", type=user_path, default=None, help="render the simulated dance to this MP4, with the song")
    p.add_argument("--port", type=os.path.expanduser, default=None, help="serial port of the robot's servo bus, e.g. /dev/ttyUSB0")
    p.add_argument("--baud", type=_baud_rate, default=None, help="bus baud rate (default: the profile's)")
    p.add_argument("--no-audio", action="store_true",
                   help="do not play the song on the sound device (live, and in the simulator's viewer)")
    p.add_argument("--log", type=user_path, default=None, help="live: write the run log here")
    p.add_argument("--yes", action="store_true", help="live: do not ask for confirmation before moving the robot")
    p.add_argument("--calibration", type=user_path, default=None,
                   help="live: calibration file (default: the robot's file written by 'robodance calibrate')")
    p.set_defaults(func=cmd_play)

    p = sub.add_parser("check", help="safety dry run: whole pipeline + simulation, no hardware (or --port: verify the bus)")
    _add_dance_options(p)
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--port", type=os.path.expanduser, default=None, help="verify this servo bus instead (moves nothing)")
    p.add_argument("--baud", type=_baud_rate, default=None, help="bus baud rate (default: the profile's)")
    p.add_argument("--calibration", type=user_path, default=None,
                   help="calibration file to check (default: the robot's, with --port)")
    p.set_defaults(func=cmd_check)

    p = sub.add_parser("robots", help="list the built-in robot profiles")
    p.set_defaults(func=cmd_robots)

    for mod in ("robodance.cli_hardware", "robodance.cli_eval"):
        try:
            m = __import__(mod, fromlist=["x"])
        except ImportError as e:  # a missing optional CLI module must not break the others
            logging.getLogger(__name__).debug("CLI module %s unavailable: %s", mod, e)
            continue
        adder = getattr(m, "add_parsers", None) or getattr(m, "add_parser", None)
        if adder is not None:
            adder(sub)
    return ap


# ---------------------------------------------------------------- commands

def cmd_robots(args) -> int:
    from robodance.robot.profile import builtin_profiles, load_profile

    for name in builtin_profiles():
        p = load_profile(name)
        print(f"{p.name}\t{p.n_joints} joints\t{p.bus.kind}\t{p.description}")
    return EXIT_OK


def cmd_analyze(args) -> int:
    from robodance.pipeline import analyze_song

    _, _, a = analyze_song(args.song, tracker=args.tracker)
    out = {
        "duration_s": round(float(a.duration_s), 4),
        # no beat, no tempo: the estimate of a beatless sound is nothing to dance to
        "tempo_bpm": round(float(a.tempo_bpm), 3) if len(a.beats_s) >= 2 else None,
        "beats_s": [round(float(b), 4) for b in a.beats_s],
        "downbeats_s": [round(float(b), 4) for b in a.downbeats_s],
        "beats_per_bar": int(a.beats_per_bar),
        "sample_rate_hz": int(a.sample_rate_hz),
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(f"duration  {out['duration_s']:.2f} s")
        if out["tempo_bpm"] is None:
            print("tempo     none: no steady beat found")
        else:
            print(f"tempo     {out['tempo_bpm']:.1f} bpm, {out['beats_per_bar']} beats per bar")
        print(f"beats     {len(out['beats_s'])}" + (f", first at {out['beats_s'][0]} s" if out['beats_s'] else ""))
        print(f"downbeats {len(out['downbeats_s'])}")
    return EXIT_OK


def _options(args):
    from robodance.pipeline import choreography_options

    return choreography_options(method=args.method, seam=args.seam, beat_align=not args.no_beat_align)


def _dance(args, progress):
    from robodance.pipeline import make_dance

    return make_dance(args.song, robot=args.robot, seed=args.seed, rate_hz=getattr(args, "rate_hz", None),
                      options=_options(args), tracker=args.tracker, progress=progress)


def _limit_text(c) -> str:
    """The limit column: which side of a numeric limit passes (fall 0.99 against 0.85 passes,
    velocity 0.97 against 1.0 too; the bare numbers did not say so)."""
    if isinstance(c.limit, (int, float)) and not isinstance(c.limit, bool):
        return f"{'>=' if c.bound == 'min' else '<='} {c.limit}"
    return "" if c.limit is None else str(c.limit)


def _print_report(rep) -> None:
    from rich.console import Console
    from rich.table import Table

    colour = {"PASS": "green", "WARN": "yellow", "FAIL": "red"}
    t = Table(title=f"safety check: {rep.extra.get('robot')} - {rep.extra.get('song')}")
    for col in ("check", "status", "value", "limit"):
        t.add_column(col)
    for c in rep.checks:
        t.add_row(c.name, f"[{colour.get(c.status, 'white')}]{c.status}[/]", str(c.value), _limit_text(c))
    con = Console()
    con.print(t)
    from robodance.paths import asset_dir

    prof = rep.extra.get("profile")
    if prof and Path(prof).parent.resolve() != asset_dir("hardware").resolve():
        # a user's profile: say which model was simulated (a relative mjcf not found beside the
        # profile falls back to the built-in of that name)
        con.print(f"robot model simulated: {rep.extra.get('model')}", highlight=False)
    from robodance.choreography import ChoreographyOptions

    how = dict(rep.extra.get("choreography") or {})
    srm_said = how.pop("srm", None)
    if how and how != ChoreographyOptions().ablation():
        con.print(f"ablation: method {how['method']}, seam {how['seam']}, beat alignment "
                  f"{'on' if how['beat_align'] else 'off'}", highlight=False)
    if srm_said:
        con.print(f"seam srm: {srm_said}", highlight=False)
    if rep.extra.get("torque_limits"):
        con.print(f"servo torque: {rep.extra['torque_limits']}", highlight=False)
    mr = ", ".join(f"{k} {v:.0%}" for k, v in rep.motion_range.items())
    con.print(f"motion range swept: {mr}")
    con.print("timings: " + ", ".join(f"{k} {v:.2f} s" for k, v in rep.timings_s.items())
              + f" (song {rep.duration_s:.1f} s)")
    for c in rep.checks:
        if c.status != "PASS" and c.detail:
            con.print(f"[{colour.get(c.status, 'white')}]{c.status}[/] {c.name}: {c.detail}", highlight=False)
    con.print(f"verdict: [{colour[rep.verdict]}]{rep.verdict}[/]")


def _write_outputs(out: Path, dance, rep) -> None:
    from dataclasses import asdict

    import io
    import json

    import numpy as np

    from robodance.fileio import atomic_write_files, json_bytes, poses_digest

    tr = dance.trajectory
    p = dance.poses
    # ties the three files to one dance: a folder mixed by a kill between the renames is refused
    # by eval --dance (QA), as the set write cannot be one step
    tie = poses_digest(p.positions_m)
    choreography = json.dumps({
        "poses_sha256": tie,
        "robot": dance.profile.name,
        "joint_names": list(tr.joint_names),
        "rate_hz": tr.rate_hz,
        "times_s": [round(float(t), 6) for t in tr.times_s],
        "positions_rad": [[round(float(x), 6) for x in row] for row in tr.positions_rad],
        # the grid the dance was built on (the choreography's: includes its no-beat fallback)
        "beats_s": [round(float(b), 6) for b in dance.choreography.beats_s],
        "downbeats_s": [round(float(b), 6) for b in dance.choreography.downbeats_s],
        "seed": dance.seed,
        "draw": dance.choreography.draw,        # with the seed and the song: the seeded choices made
        "song": str(dance.song_path) if dance.song_path is not None else "built-in demo song",
        "options": dance.choreography.options.ablation(),     # how it was made (the ablation switches)
        "segments": [asdict(s) for s in dance.choreography.segments],
    }, indent=1) + "\n"
    poses = io.BytesIO()
    np.savez_compressed(poses, positions_m=p.positions_m.astype(np.float32), fps=np.float64(p.fps),
                        joint_names=np.array(p.joint_names), parents=np.array(p.parents, dtype=np.int64))
    # the three files are one dance: all replaced, or (a write fails) none
    atomic_write_files({out / "choreography.json": choreography.encode(), out / "poses.npz": poses.getvalue(),
                        out / "report.json": json_bytes({**rep.to_json(), "poses_sha256": tie})})


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def cmd_play(args) -> int:
    from robodance.pipeline import simulate_dance
    from robodance.report import build_report

    if args.port is not None and args.video is not None:
        raise InputError("--video renders the simulation; use it without --port")
    if args.port is not None and args.sim:
        raise InputError("--sim and --port exclude each other: --sim only simulates, --port moves the robot "
                         "(after simulating it)")
    from robodance.fileio import check_writable

    if args.out is not None:
        from robodance.fileio import refuse_foreign_files

        check_writable(args.out, what="--out", folder=True)
        # an eval report's report.json, or the user's own files of these names, are not replaced
        refuse_foreign_files(args.out, what="--out", ours={
            "report.json": {"verdict", "checks"}, "choreography.json": {"joint_names", "positions_rad"},
            "poses.npz": {"positions_m", "fps"}})
    if args.video is not None:
        if args.video.suffix.lower() != ".mp4":
            raise InputError(f"--video {str(args.video)!r}: the video is an MP4; give a path ending in .mp4")
        check_writable(args.video, what="--video")
    if getattr(args, "log", None):
        if args.port is None:
            raise InputError("--log records a live run; use it with --port")
        check_writable(args.log, what="--log")
    _refuse_outputs_onto_inputs(args)
    if args.port is not None and not args.yes and (sys.stdin is None or not sys.stdin.isatty()):
        raise InputError("refusing to move the robot without confirmation: run on a terminal or pass --yes")
    if args.port is not None:
        _check_live_inputs(args)
    if args.video is not None and "MUJOCO_GL" not in os.environ and not _has_display():
        # headless rendering needs OSMesa chosen before mujoco is first imported
        os.environ["MUJOCO_GL"] = "osmesa"
    prog = _Progress()
    try:
        dance = _dance(args, prog)
        sim = simulate_dance(dance, progress=prog)
        rep = build_report(dance, sim)
        if args.out is not None:
            _write_outputs(args.out, dance, rep)      # before the long video render: a stop there keeps them
        if args.video is not None:
            prog("video")
            from robodance.sim.video import render_video

            if args.video.parent and not args.video.parent.exists():
                args.video.parent.mkdir(parents=True, exist_ok=True)
            # rendered beside the target, then renamed: an interrupted render never leaves a torn MP4
            tmp = args.video.with_name(f".{args.video.stem}.partial{args.video.suffix or '.mp4'}")
            try:
                render_video(sim, dance.profile, out_path=tmp, fps=30, audio_path=dance.audio_path)
                os.replace(tmp, args.video)
            finally:
                if tmp.exists():
                    tmp.unlink()
    finally:
        prog.close()
    _print_report(rep)
    if args.out is not None:
        print(f"wrote {args.out}/choreography.json, poses.npz, report.json")
    if args.video is not None:
        print(f"wrote {args.video}")
    if args.port is not None:
        if rep.verdict == "FAIL":
            _err("the simulation check FAILED; refusing to stream this dance to the robot")
            return EXIT_FAIL
        if not args.yes:
            try:
                ans = input(f"Stream this dance to {dance.profile.name} on {args.port}? Keep clear of the robot. "
                            "[y/N] ")
            except EOFError:                    # Ctrl-D: no answer is a no (it was "unexpected EOFError")
                ans = ""
                print()
            if ans.strip().lower() not in ("y", "yes"):
                print("not streamed")
                return EXIT_OK
        from robodance.cli_hardware import play_on_port

        return play_on_port(args, dance)
    if _has_display():
        from robodance.sim.viewer import view_live

        view_live(sim, dance.profile, audio_path=None if args.no_audio else dance.audio_path)
    elif args.video is None:
        print("no display here: the dance was simulated headless. To watch it, render a video: "
              "robodance play --sim --video dance.mp4")
    return EXIT_FAIL if rep.verdict == "FAIL" else EXIT_OK


def _refuse_outputs_onto_inputs(args) -> None:
    """--log and --video never replace what the run reads (the song, the robot's profile, model or
    calibration), and --log replaces only an earlier run log (which live keeps as a backup)."""
    from robodance.cli_hardware import refuse_log_path, run_inputs
    from robodance.fileio import refuse_inputs
    from robodance.robot.profile import load_profile

    if not (getattr(args, "log", None) or args.video):
        return
    try:
        inputs = run_inputs(args, load_profile(args.robot), args.song)
    except RobodanceError:
        inputs = {"the song": args.song, "the robot profile": args.robot}   # the profile is refused later
    if args.video:
        refuse_inputs(args.video, what="--video", inputs=inputs)
    if getattr(args, "log", None):
        refuse_log_path(args.log, inputs=inputs)


def _check_live_inputs(args) -> None:
    """What the live run would refuse, refused before any work (the dry run must not pass it): bus
    settings that cannot stream (a baud the SDK will not open, a rate too fast for the baud) and a
    calibration file that does not fit the robot (--calibration, else the robot's own when it has one)."""
    from robodance.hardware import calibration
    from robodance.hardware.live import check_bus_settings
    from robodance.robot.profile import load_profile

    rate = getattr(args, "rate_hz", None)
    if rate is not None and not 1.0 <= rate <= 1000.0:
        # before the bus settings: a rate of 2000 Hz was called "too fast for the baud"
        raise InputError(f"--rate-hz must be between 1 and 1000 Hz, got {rate:g}")
    profile = load_profile(args.robot)
    warnings = check_bus_settings(profile, baud=getattr(args, "baud", None), rate_hz=rate)
    if getattr(args, "port", None) is not None:
        from robodance.cli_hardware import _warn
        from robodance.hardware.bus import check_port_exists

        check_port_exists(args.port)           # before the pipeline's minutes, not after
        for w in warnings:
            _warn(w)
    # the robot's own calibration file too, when there is one: the dry run passed one that play --port
    # then refused (another wiring, a changed offset)
    calibration.load_for(profile, getattr(args, "calibration", None))


def cmd_check(args) -> int:
    if args.port is not None:
        # the bus check alone printed READY and the user took the dance as checked (QA, session 12)
        given = (["a song"] if args.song is not None else []) + [
            flag for flag, on in (("--seed", args.seed != 0), ("--method", args.method is not None),
                                  ("--seam", args.seam is not None), ("--no-beat-align", args.no_beat_align),
                                  ("--tracker", args.tracker != "auto")) if on]
        if given:
            raise InputError(f"check --port verifies the servo bus and takes no dance ({', '.join(given)} given); "
                             "run 'robodance check SONG' for the dance's dry run ('robodance play SONG --port "
                             "PORT' runs both before it moves)")
    if args.port is not None:
        from robodance.cli_hardware import check_port
        from robodance.robot.profile import load_profile

        return check_port(args, load_profile(args.robot))
    _check_live_inputs(args)
    from robodance.pipeline import simulate_dance
    from robodance.report import build_report

    prog = _Progress(quiet=False)
    try:
        dance = _dance(args, prog)
        sim = simulate_dance(dance, progress=prog)
        rep = build_report(dance, sim)
    finally:
        prog.close()
    if args.json:
        print(json.dumps(rep.to_json()))
    else:
        _print_report(rep)
    return EXIT_FAIL if rep.verdict == "FAIL" else EXIT_OK


# ---------------------------------------------------------------- entry point


class _Terminated(BaseException):
    """SIGTERM or SIGHUP, raised from its handler (a BaseException like KeyboardInterrupt, so no
    ``except Exception`` on the way swallows it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    import signal

    from robodance import terminal

    terminal.record()

    def _terminate(signum, frame):
        if signum == getattr(signal, "SIGHUP", None):
            terminal.hang_up()
        raise _Terminated(signum)

    # SIGTERM and SIGHUP (the terminal closed) unwind like Ctrl-C (partial files removed, nothing
    # half-written), then exit 128 + the signal; the live stream installs its own handlers for its
    # safe stop and restores these after
    import threading

    # (signal handlers can only be set in the main thread: main() called from another runs without)
    in_main = threading.current_thread() is threading.main_thread()
    term_sigs = [signal.SIGTERM] + ([signal.SIGHUP] if terminal.handles_hangup() else [])
    old_term = {s: signal.signal(s, _terminate) for s in term_sigs} if in_main else {}
    try:
        return int(args.func(args) or 0)
    except RobodanceError as e:
        _err(str(e))
        return e.exit_code
    except KeyboardInterrupt:
        _err("interrupted")
        return EXIT_INTERRUPT
    except _Terminated as t:
        _err("the terminal closed (SIGHUP)" if t.signum == getattr(signal, "SIGHUP", None) else "terminated")
        return 128 + int(t.signum)
    except BrokenPipeError:  # the reader of our output went away (e.g. `| head`)
        return EXIT_OK
    except OSError as e:  # a file or device the user named cannot be read or written
        where = f" {e.filename}" if getattr(e, "filename", None) else ""
        _err(f"cannot read or write{where}: {e.strerror or e}")
        return EXIT_USAGE
    except Exception as e:  # never a traceback for the user; --debug shows it
        if args.debug:
            raise
        _err(f"unexpected {type(e).__name__}: {e} (this is a bug in robodance; rerun with --debug and report it)")
        return EXIT_FAIL
    finally:
        for sig, handler in old_term.items():
            signal.signal(sig, handler)


if __name__ == "__main__":
    raise SystemExit(main())
