"""The command line as a user meets it: help, listings, and one clear line for bad input."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

ROOT = Path(__file__).resolve().parents[1]

from robodance.cli import main
from tests.conftest import REPO, click_song


def run(*args: str, timeout: float = 600, cwd=REPO) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "robodance", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


def assert_one_line_error(r: subprocess.CompletedProcess, code: int, *needles: str) -> None:
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("robodance: error")]
    assert len(lines) == 1, r.stderr
    for n in needles:
        assert n in lines[0], lines[0]


def test_help_is_fast_and_lists_commands():
    t0 = time.perf_counter()
    r = run("--help")
    assert r.returncode == 0
    for cmd in ("analyze", "play", "check", "robots"):
        assert cmd in r.stdout
    # the import of robodance.cli must not pull heavy modules
    code = ("import sys, robodance.cli; heavy = [m for m in ('librosa', 'mujoco', 'torch', 'serial', "
            "'dynamixel_sdk', 'scservo_sdk', 'scipy') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO).stdout.strip()
    assert out == "[]", out
    del t0


@pytest.mark.parametrize("cmd", ["analyze", "play", "check", "robots"])
def test_each_command_has_help(cmd):
    r = run(cmd, "--help")
    assert r.returncode == 0 and "usage" in r.stdout


def test_robots_lists_builtin_profiles_name_first(capsys):
    assert main(["robots"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    names = [ln.split()[0] for ln in lines]
    assert "op3" in names and "sts_kit" in names


def test_unknown_robot():
    assert_one_line_error(run("check", "--robot", "no_such_robot"), 2, "unknown robot", "op3")


def test_profile_with_inverted_limits(tmp_path):
    src = (REPO / "hardware" / "op3.toml").read_text()
    bad = src.replace("min_deg = -80\nmax_deg = 80", "min_deg = 80\nmax_deg = -80", 1)
    assert bad != src
    p = tmp_path / "bad.toml"
    p.write_text(bad)
    assert_one_line_error(run("check", "--robot", str(p)), 2, "inverted")


def test_missing_song():
    assert_one_line_error(run("check", "/nonexistent/song.wav"), 2, "does not exist")


def test_bad_usage_exits_2():
    r = run("check", "--seed", "abc")
    assert r.returncode == 2 and "Traceback" not in r.stderr


@pytest.mark.parametrize("kind", ["text", "empty", "short", "silence"])
def test_bad_audio_files(tmp_path, kind):
    p = tmp_path / f"{kind}.wav"
    if kind == "text":
        p.write_text("this is not audio\n" * 20)
    elif kind == "empty":
        p.write_bytes(b"")
    elif kind == "short":
        sf.write(p, (0.3 * np.sin(np.arange(2205) * 0.1)).astype(np.float32), 22050)
    else:
        sf.write(p, np.zeros(22050 * 5, dtype=np.float32), 22050)
    r = run("analyze", str(p), "--json")
    assert_one_line_error(r, 2, p.name)


def test_analyze_json_on_six_channel_96k(tmp_path):
    y, beats = click_song(12.0, tempo_bpm=120.0, sample_rate_hz=96000, channels=6)
    p = tmp_path / "six.wav"
    sf.write(p, y, 96000)
    r = run("analyze", str(p), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert set(out) >= {"duration_s", "tempo_bpm", "beats_s", "downbeats_s"}
    assert abs(out["duration_s"] - 12.0) < 0.05
    assert abs(out["tempo_bpm"] - 120.0) < 3.0
    assert len(out["beats_s"]) >= 15


def test_out_pointing_at_a_file_is_refused_before_any_work(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    r = run("play", "--sim", "--out", str(f))
    assert_one_line_error(r, 2, "is a file")
    assert "... audio" not in r.stderr  # refused before the pipeline ran


@pytest.mark.parametrize("flag,make,needle", [
    ("--video", lambda d: d / "v.txt", "ending in .mp4"),
    ("--video", lambda d: (d / "dir.mp4").mkdir() or d / "dir.mp4", "is a folder"),
    ("--video", lambda d: (d / "f").write_text("x") and d / "f" / "v.mp4", "cannot write --video"),
    ("--out", lambda d: (d / "f").write_text("x") and d / "f" / "sub", "cannot write --out"),
])
def test_output_paths_that_cannot_be_written_are_refused_before_any_work(tmp_path, flag, make, needle):
    r = run("play", "--sim", flag, str(make(tmp_path)))
    assert_one_line_error(r, 2, needle)
    assert "... audio" not in r.stderr


@pytest.mark.parametrize("flag,value", [("--clip-s", "nan"), ("--clip-s", "inf"), ("--hit-tolerance-s", "nan"),
                                        ("--hit-tolerance-s", "inf")])
def test_eval_refuses_non_finite_times(flag, value, tmp_path):
    song = tmp_path / "s.wav"
    y, _ = click_song(3.0, tempo_bpm=120.0, sample_rate_hz=22050)
    sf.write(song, y, 22050)
    assert_one_line_error(run("eval", str(song), flag, value), 2, flag, "finite")


def test_eval_refuses_an_unbounded_number_of_seeds(tmp_path):
    song = tmp_path / "s.wav"
    y, _ = click_song(3.0, tempo_bpm=120.0, sample_rate_hz=22050)
    sf.write(song, y, 22050)
    assert_one_line_error(run("eval", str(song), "--seeds", "100000000000"), 2, "--seeds must be 1-1000")


def test_sim_and_port_exclude_each_other():
    assert_one_line_error(run("play", "--sim", "--port", "/dev/null"), 2, "exclude")


def test_bad_rate_and_seed_are_refused_before_the_audio_stage():
    for args, needle in ((["--rate-hz", "0"], "between 1 and 1000 Hz"), (["--seed", "-1"], "seed")):
        r = run("check", *args)
        assert_one_line_error(r, 2, needle)
        assert "... audio" not in r.stderr


def test_analyze_with_the_learned_tracker(short_song):
    r = run("analyze", str(short_song), "--json", "--tracker", "learned")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert abs(out["tempo_bpm"] - 120.0) < 3.0 and len(out["beats_s"]) >= 20


def test_eval_control_choices_match_the_metrics_code():
    from robodance.cli_eval import CONTROL_NAMES
    from robodance.eval.run import CONTROL_ALIASES, CONTROLS

    assert set(CONTROL_NAMES) == set(CONTROLS) | set(CONTROL_ALIASES)


def test_log_without_a_port_is_refused():
    assert_one_line_error(run("play", "--sim", "--log", "x.json"), 2, "--log records a live run")


def test_a_refused_run_creates_no_output_folders(tmp_path, capsys):
    from robodance.cli import main

    out, log = tmp_path / "new" / "dance", tmp_path / "logs" / "run.json"
    # --out and --log are checked (writable), then the run is refused: nothing may be left behind
    assert main(["play", "--sim", "--out", str(out), "--log", str(log)]) == 2
    assert "--log records a live run" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("target", ["calibration", "song", "profile", "other file"])
def test_a_run_log_never_replaces_an_input_or_a_file_that_is_not_a_run_log(target, tmp_path, monkeypatch, capsys):
    """QA: --log onto the calibration file play had just read replaced it with the run log."""
    from robodance.cli import main

    monkeypatch.setenv("ROBODANCE_CALIBRATION_DIR", str(tmp_path / "cal"))
    (tmp_path / "cal").mkdir()
    files = {"calibration": tmp_path / "cal" / "op3.json", "song": tmp_path / "song.wav",
             "profile": tmp_path / "my.toml", "other file": tmp_path / "notes.json"}
    for f in files.values():
        f.write_bytes(b"the user's")
    shutil.copy(ROOT / "hardware" / "op3.toml", files["profile"])
    before = {k: f.read_bytes() for k, f in files.items()}
    code = main(["play", str(files["song"]), "--port", str(tmp_path / "tty"), "--yes", "--robot",
                 str(files["profile"]), "--log", str(files[target])])
    err = capsys.readouterr().err
    assert code == 2 and "--log" in err, err
    assert ("is not a robodance run log" if target == "other file" else "give another path") in err
    assert {k: f.read_bytes() for k, f in files.items()} == before


@pytest.mark.parametrize("command,name,content", [
    ("play", "report.json", '{"my": "notes"}'),
    ("play", "report.json", '{"config": {}, "rows": {}, "dances": []}'),      # an eval report's
    ("play", "choreography.json", "not json"),
    ("play", "poses.npz", "my own archive"),
    ("eval", "report.md", "# My notes"),
    ("eval", "report.json", '{"verdict": "PASS", "checks": []}'),            # a play report's
])
def test_an_out_folder_file_the_command_did_not_write_is_not_replaced(command, name, content, tmp_path, capsys):
    """QA: eval --out replaced the user's own report.md; play --out an eval report's report.json."""
    from robodance.cli import main

    out = tmp_path / "out"
    out.mkdir()
    (out / name).write_text(content)
    args = ["play", "--sim", "--out", str(out)] if command == "play" else ["eval", "--out", str(out), "x.wav"]
    assert main(args) == 2
    assert "did not write" in capsys.readouterr().err
    assert (out / name).read_text() == content and sorted(p.name for p in out.iterdir()) == [name]


def test_an_output_that_is_a_dangling_link_is_refused_up_front(tmp_path, capsys):
    from robodance.cli import main

    (tmp_path / "out").symlink_to(tmp_path / "gone")
    for out in (tmp_path / "out", tmp_path / "out" / "sub"):     # the folder, or a folder it is in
        assert main(["play", "--sim", "--out", str(out)]) == 2
        assert "which does not exist" in capsys.readouterr().err


def test_output_in_a_folder_that_is_a_file_is_refused(tmp_path):
    from robodance.errors import InputError
    from robodance.fileio import check_writable

    (tmp_path / "f").write_text("mine")
    with pytest.raises(InputError, match="is a file, not a folder"):
        check_writable(tmp_path / "f" / "sub" / "run.json", what="--log")
    assert (tmp_path / "f").read_text() == "mine"


def test_a_tilde_after_an_equals_sign_is_the_home_folder(tmp_path, monkeypatch):
    from robodance.cli import build_parser

    monkeypatch.setenv("HOME", str(tmp_path))
    args = build_parser().parse_args(["play", "~/song.wav", "--out=~/dance", "--log=~/run.json",
                                      "--port=~/tty", "--robot=~/my.toml"])
    assert args.song == str(tmp_path / "song.wav") and args.out == tmp_path / "dance"
    assert args.log == tmp_path / "run.json" and args.port == str(tmp_path / "tty")
    assert args.robot == str(tmp_path / "my.toml")


def test_a_device_is_not_an_output_file():
    from robodance.errors import InputError
    from robodance.fileio import check_writable

    with pytest.raises(InputError, match="not a regular file"):
        check_writable("/dev/null", what="--log")


def test_a_port_that_is_a_file_or_a_folder_is_not_a_serial_port(tmp_path):
    f = tmp_path / "ttyUSB0"
    f.write_text("")
    for port in (f, tmp_path):
        assert_one_line_error(run("check", "--port", str(port)), 2, "is not a serial port")
    # and play says so before the pipeline's minutes (QA), a relative path too
    assert_one_line_error(run("play", "--port", str(f), "--yes"), 2, "is not a serial port")
    assert_one_line_error(run("play", "--port", "ttyUSB0", "--yes", cwd=tmp_path), 2, "is not a serial port")


def test_a_port_that_does_not_exist_is_named_with_the_ports_that_do(tmp_path):
    """A missing device node said "cannot open ...: [Errno 2] ...; check the cable, ... permission"."""
    r = run("check", "--port", str(tmp_path / "ttyUSB9"))
    assert_one_line_error(r, 3, "does not exist", "plugged in")
    assert "Serial ports present" in r.stderr or "No serial port" in r.stderr


def test_check_without_a_port_still_checks_the_calibration_it_is_given(tmp_path, capsys):
    """check SONG --calibration FILE ignored FILE (missing or corrupt: exit 0); play refuses it."""
    from robodance.cli import main

    bad = tmp_path / "cal.json"
    bad.write_text("{ not json")
    for cal in (bad, tmp_path / "missing.json"):
        assert main(["check", str(tmp_path / "song.wav"), "--calibration", str(cal)]) == 2
        assert f"calibration file {cal}" in capsys.readouterr().err


def test_output_files_are_replaced_as_a_set_or_not_at_all(tmp_path, monkeypatch):
    """A write that fails half way left the --out folder half old, half new (QA: choreography.json
    and poses.npz new, report.json old); now the old files are put back and new ones removed."""
    from robodance import fileio

    a, b, c = tmp_path / "choreography.json", tmp_path / "poses.npz", tmp_path / "report.json"
    a.write_text("old a")
    c.write_text("old c")
    real = os.replace

    def failing(src, dst):
        if str(dst) == str(c):
            raise PermissionError(1, "Operation not permitted")
        return real(src, dst)

    monkeypatch.setattr(fileio.os, "replace", failing)
    with pytest.raises(OSError) as e:
        fileio.atomic_write_files({a: b"new a", b: b"new b", c: b"new c"})
    assert e.value.filename == str(c)                       # the target, not a temporary file
    monkeypatch.setattr(fileio.os, "replace", real)
    assert a.read_text() == "old a" and c.read_text() == "old c" and not b.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["choreography.json", "report.json"]
    fileio.atomic_write_files({a: b"new a", b: b"new b", c: b"new c"})
    assert [p.read_text() for p in (a, b, c)] == ["new a", "new b", "new c"]


def test_an_empty_output_path_is_refused(capsys):
    from robodance.cli import build_parser

    with pytest.raises(SystemExit):
        build_parser().parse_args(["play", "--out", ""])
    assert "empty path" in capsys.readouterr().err


def test_sigterm_during_the_video_keeps_the_dance_and_leaves_no_partial_video(tmp_path, monkeypatch, capsys):
    import signal

    from robodance.cli import main
    from robodance.sim import video

    def render(sim, profile, *, out_path, **kw):
        Path(out_path).write_bytes(b"half an mp4")
        os.kill(os.getpid(), signal.SIGTERM)                # as `kill PID` during the render

    monkeypatch.setattr(video, "render_video", render)
    out, mp4 = tmp_path / "dance", tmp_path / "dance.mp4"
    before = signal.getsignal(signal.SIGTERM)
    assert main(["play", "--sim", "--out", str(out), "--video", str(mp4)]) == 143
    assert "terminated" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == ["choreography.json", "poses.npz", "report.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dance"]
    assert signal.getsignal(signal.SIGTERM) is before                     # restored (review)


@pytest.mark.skipif(not hasattr(__import__("signal"), "SIGHUP"), reason="POSIX signal")
def test_sighup_unwinds_like_sigterm(tmp_path, monkeypatch, capsys):
    """A closed terminal (SIGHUP) killed robodance at once: files half-written, no message."""
    import signal

    from robodance.cli import main
    from robodance.sim import video

    def render(sim, profile, *, out_path, **kw):
        Path(out_path).write_bytes(b"half an mp4")
        os.kill(os.getpid(), signal.SIGHUP)

    monkeypatch.setattr(video, "render_video", render)
    # the pytest process gets this SIGHUP: under 'pytest -s' on a terminal hang_up() would point the
    # session's own output at /dev/null (the real hang-up is tested in a child process below)
    monkeypatch.setattr("robodance.terminal.hang_up", lambda: None)
    mp4 = tmp_path / "dance.mp4"
    runner = signal.getsignal(signal.SIGHUP)        # SIG_IGN when the tests themselves run under nohup
    signal.signal(signal.SIGHUP, signal.SIG_DFL)
    try:
        assert main(["play", "--sim", "--video", str(mp4)]) == 129
        assert "the terminal closed (SIGHUP)" in capsys.readouterr().err
        assert not mp4.exists()
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_DFL
        # under nohup (SIGHUP ignored) the run goes on, as it did before robodance caught SIGHUP
        monkeypatch.setattr(video, "render_video", lambda sim, profile, *, out_path, **kw: (
            Path(out_path).write_bytes(b"an mp4"), os.kill(os.getpid(), signal.SIGHUP)))
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        assert main(["play", "--sim", "--video", str(mp4)]) == 0
        assert mp4.exists() and signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, runner)


def test_main_runs_outside_the_main_thread(capsys):
    import threading

    codes = []
    t = threading.Thread(target=lambda: codes.append(main(["robots"])))
    t.start()
    t.join()
    assert codes == [0] and "op3" in capsys.readouterr().out


def test_a_song_without_beats_has_no_tempo_either(tmp_path):
    """White noise: 0 beats, and analyze printed a tempo of 151.8 bpm beside them."""
    path = tmp_path / "noise.wav"
    sf.write(path, (0.3 * np.random.default_rng(1).standard_normal(22050 * 12)).astype(np.float32), 22050)
    r = run("analyze", str(path), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["beats_s"] == [] and out["tempo_bpm"] is None
    r = run("analyze", str(path))
    assert "no steady beat" in r.stdout


@pytest.mark.parametrize("fail_at", [None, "report.json"])
def test_output_files_as_a_set_without_hard_links(fail_at, tmp_path, monkeypatch):
    """FAT, exFAT and many network mounts refuse hard links (review: rewriting an --out folder
    there failed): the old files are renamed aside instead, and put back when a rename fails."""
    from robodance import fileio

    files = [tmp_path / n for n in ("choreography.json", "poses.npz", "report.json")]
    for f in files:
        f.write_text(f"old {f.name}")

    def no_link(src, dst):
        raise PermissionError(1, "Operation not permitted")

    real = os.replace

    def replace(src, dst):
        if fail_at and str(dst).endswith(fail_at) and not str(src).endswith(".old"):
            raise PermissionError(1, "Operation not permitted")
        return real(src, dst)

    monkeypatch.setattr(fileio.os, "link", no_link)
    monkeypatch.setattr(fileio.os, "replace", replace)
    new = {f: f"new {f.name}".encode() for f in files}
    if fail_at:
        with pytest.raises(OSError):
            fileio.atomic_write_files(new)
        assert [f.read_text() for f in files] == [f"old {f.name}" for f in files]
    else:
        fileio.atomic_write_files(new)
        assert [f.read_text() for f in files] == [f"new {f.name}" for f in files]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f.name for f in files)


def test_a_ctrl_c_during_the_clean_up_leaves_no_hidden_files(tmp_path, monkeypatch):
    """QA: a signal while the backups of the old set were removed left .tmp.old files for good.
    The new set is in place; the clean-up finishes, then the Ctrl-C goes on."""
    from robodance import fileio

    files = [tmp_path / n for n in ("choreography.json", "poses.npz", "report.json")]
    for f in files:
        f.write_text(f"old {f.name}")
    real = os.unlink
    calls = []

    def unlink_interrupted(path, *a, **k):
        calls.append(path)
        if len(calls) == 1:
            raise KeyboardInterrupt
        return real(path, *a, **k)

    monkeypatch.setattr(fileio.os, "unlink", unlink_interrupted)
    with pytest.raises(KeyboardInterrupt):
        fileio.atomic_write_files({f: b"new" for f in files})
    monkeypatch.setattr(fileio.os, "unlink", real)
    assert [f.read_text() for f in files] == ["new"] * 3
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f.name for f in files)


def test_output_files_survive_a_ctrl_c_right_after_a_rename_and_a_failed_put_back(tmp_path, monkeypatch):
    """Review: a Ctrl-C just after a rename left the folder mixed; a failed put-back deleted the
    only copy of an old file. Now the rename is undone too, and a backup that could not be put back
    is left on disk."""
    from robodance import fileio

    files = [tmp_path / n for n in ("choreography.json", "poses.npz", "report.json")]
    for f in files:
        f.write_text(f"old {f.name}")
    real = os.replace

    def replace_then_interrupt(src, dst):
        real(src, dst)
        if str(dst).endswith("poses.npz") and not str(src).endswith(".old"):
            raise KeyboardInterrupt

    monkeypatch.setattr(fileio.os, "replace", replace_then_interrupt)
    with pytest.raises(KeyboardInterrupt):
        fileio.atomic_write_files({f: b"new" for f in files})
    monkeypatch.setattr(fileio.os, "replace", real)
    assert [f.read_text() for f in files] == [f"old {f.name}" for f in files]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f.name for f in files)

    def fail_new_report_and_one_put_back(src, dst):
        if str(dst).endswith("report.json") and not str(src).endswith(".old"):
            raise PermissionError(1, "Operation not permitted")
        if str(dst).endswith("choreography.json") and str(src).endswith(".old"):
            raise PermissionError(1, "Operation not permitted")
        return real(src, dst)

    monkeypatch.setattr(fileio.os, "replace", fail_new_report_and_one_put_back)
    with pytest.raises(OSError):
        fileio.atomic_write_files({f: b"new" for f in files})
    monkeypatch.setattr(fileio.os, "replace", real)
    left = [p for p in tmp_path.iterdir() if p.name.endswith(".old")]
    assert len(left) == 1 and left[0].read_text() == "old choreography.json"     # not lost
    assert files[1].read_text() == "old poses.npz" and files[2].read_text() == "old report.json"


def test_live_inputs_are_refused_before_the_pipeline(tmp_path, short_song):
    """A missing --port was found after the whole analysis and simulation; --rate-hz 2000 was
    called too fast for the baud instead of out of range."""
    r = run("play", str(short_song), "--port", str(tmp_path / "ttyUSB9"), "--yes")
    assert_one_line_error(r, 3, "does not exist")
    assert "... audio" not in r.stderr                              # no stage ran
    for rate in ("2000", "0.5"):
        r = run("check", str(short_song), "--rate-hz", rate)
        assert_one_line_error(r, 2, "--rate-hz must be between 1 and 1000 Hz")


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs a pseudo-terminal (POSIX)")
def test_ctrl_d_at_the_stream_prompt_is_a_no(short_song, monkeypatch, capsys):
    """Ctrl-D at "Stream this dance ...? [y/N]" was "unexpected EOFError ... a bug", exit 1."""
    import robodance.cli_hardware as H
    from robodance.cli import main

    def eof(prompt=""):
        raise EOFError

    monkeypatch.setattr("sys.stdin.isatty", lambda: True)
    monkeypatch.setattr("builtins.input", eof)
    monkeypatch.setattr(H, "play_on_port", lambda *a, **k: pytest.fail("streamed without a yes"))
    master, slave = os.openpty()                              # a port that exists (nothing is sent to it)
    try:
        assert main(["play", str(short_song), "--port", os.ttyname(slave)]) == 0
    finally:
        os.close(master)
        os.close(slave)
    assert "not streamed" in capsys.readouterr().out


@pytest.mark.skipif(not hasattr(os, "openpty") or not hasattr(__import__("signal"), "SIGHUP"), reason="POSIX pty")
def test_a_real_terminal_hangup_ends_with_129(tmp_path):
    """On a real hang-up Linux disables the terminal's files before SIGHUP: isatty() is then False
    and writes fail (EIO), so the first fix missed it and the stop's message made the exit 1."""
    import pty
    import select
    import sys as _sys

    import signal
    import soundfile as sf

    # a song long enough that the check is still running when the terminal goes away (with the
    # 16 s song the child finished first on a loaded machine: exit 0, session 12)
    y, _ = click_song(90.0, tempo_bpm=120.0, sample_rate_hz=22050)
    short_song = tmp_path / "click90.wav"
    sf.write(short_song, y, 22050)

    pid, master = pty.fork()
    if pid == 0:                                              # the child: robodance on the pty
        signal.signal(signal.SIGHUP, signal.SIG_DFL)          # not ignored, even if the tests run under nohup
        os.execv(_sys.executable, [_sys.executable, "-m", "robodance", "check", str(short_song)])
    out, t0 = b"", time.monotonic()
    try:
        while b"audio" not in out and time.monotonic() - t0 < 60:
            r, _, _ = select.select([master], [], [], 0.2)
            if r:
                out += os.read(master, 4096)
    finally:
        os.close(master)                                      # the terminal goes away: SIGHUP
    _, status = os.waitpid(pid, 0)
    assert b"audio" in out
    assert os.waitstatus_to_exitcode(status) == 129


def test_the_dry_run_checks_the_robots_own_calibration_file(tmp_path, monkeypatch, short_song):
    """check SONG passed with a calibration file of another wiring that play --port then refused."""
    import json as _json

    from robodance.hardware import calibration
    from robodance.robot.profile import load_profile

    p = load_profile("op3")
    path = calibration.default_path("op3")
    path.parent.mkdir(parents=True, exist_ok=True)
    calibration.save(path, p, {n: 0.0 for n in p.joint_names})
    doc = _json.loads(path.read_text())
    doc["joints"]["head_tilt"]["servo_id"] = 7
    path.write_text(_json.dumps(doc))
    r = run("check", str(short_song))
    assert_one_line_error(r, 2, "calibrated as servo 7")
