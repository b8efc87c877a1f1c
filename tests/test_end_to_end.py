"""The user's path, end to end, on real stages: check and play --sim for both robots."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robodance.cli import main
from robodance.robot.profile import builtin_profiles, load_profile


@pytest.mark.parametrize("robot", builtin_profiles())
def test_check_json_on_a_short_song_passes(robot, short_song, capsys):
    code = main(["check", str(short_song), "--robot", robot, "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert rep["verdict"] in ("PASS", "WARN"), rep
    assert code == 0
    names = {c["name"] for c in rep["checks"]}
    assert {"fall", "self_collision", "torque_saturation", "position_limits", "velocity_limits",
            "arm_range_fraction", "bars_without_motion", "beat_accents_kept"} <= names
    assert "beats_found" not in names                        # its beats are the song's
    kept = next(c for c in rep["checks"] if c["name"] == "beat_accents_kept")
    assert kept["status"] == "PASS" and kept["value"] >= 0.5   # the limits keep the dance's stops on its beats
    for c in rep["checks"]:
        assert set(c) >= {"name", "status", "value", "limit", "bound"}
        assert c["status"] in ("PASS", "WARN", "FAIL")
        num = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in (c["value"], c["limit"]))
        if c["status"] == "PASS" and num:   # the bound says which side of the limit passes
            assert (c["value"] <= c["limit"]) if c["bound"] == "max" else (c["value"] >= c["limit"]), c
    bounds = {c["name"]: c["bound"] for c in rep["checks"]}
    assert bounds["fall"] == bounds["arm_range_fraction"] == bounds["joint_limit"] == "min"
    assert bounds["velocity_limits"] == bounds["self_collision"] == "max"
    assert {"audio", "choreography", "retarget", "limits", "simulation"} <= set(rep["timings_s"])
    assert rep["duration_s"] == pytest.approx(16.0, abs=0.1)


def test_play_sim_writes_outputs(short_song, tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["play", str(short_song), "--sim", "--seed", "3", "--out", str(out)])
    assert code == 0, capsys.readouterr()
    chor = json.loads((out / "choreography.json").read_text())
    prof = load_profile("op3")
    assert chor["joint_names"] == list(prof.joint_names)
    q = np.array(chor["positions_rad"])
    t = np.array(chor["times_s"])
    assert q.shape == (len(t), prof.n_joints)
    assert np.allclose(np.diff(t), 1.0 / chor["rate_hz"], atol=1e-5)
    poses = np.load(out / "poses.npz")
    assert poses["positions_m"].ndim == 3 and poses["positions_m"].shape[2] == 3
    assert poses["positions_m"].shape[1] == len(poses["joint_names"]) == len(poses["parents"])
    assert float(poses["fps"]) > 0
    rep = json.loads((out / "report.json").read_text())
    assert rep["verdict"] in ("PASS", "WARN")


def test_seeds_make_the_same_and_different_dances(short_song):
    from robodance.pipeline import analyze_song, make_dance

    _, _, a = analyze_song(short_song)
    d1 = make_dance(short_song, seed=1, analysis=a)
    d1b = make_dance(short_song, seed=1, analysis=a)
    d2 = make_dance(short_song, seed=2, analysis=a)
    np.testing.assert_array_equal(d1.trajectory.positions_rad, d1b.trajectory.positions_rad)
    n = min(d1.trajectory.n_frames, d2.trajectory.n_frames)  # the limits may append a braking tail
    diff = np.abs(d1.trajectory.positions_rad[:n] - d2.trajectory.positions_rad[:n]).mean()
    assert diff > 0.05, f"seeds 1 and 2 give nearly the same dance (mean |dq| {diff:.3f} rad)"



def test_a_dance_whose_arms_sweep_too_little_is_drawn_again(short_song, monkeypatch):
    """The pipeline tries MAX_REDRAWS other draws of the seeded move choice when the arms
    sweep less than the report requires, and keeps the widest (here the bar is set out of
    reach, so every draw is tried)."""
    import robodance.choreography as chor_pkg
    import robodance.report as report
    from robodance import pipeline
    from robodance.robot.limits import joint_groups_range

    draws = []
    real = chor_pkg.choreograph

    def spy(*a, draw=0, **k):
        draws.append(draw)
        return real(*a, draw=draw, **k)

    monkeypatch.setattr(chor_pkg, "choreograph", spy)
    first = pipeline.make_dance(short_song, seed=1)
    assert draws == [0]                                   # the default bar is met: one draw
    monkeypatch.setattr(report, "MIN_ARM_RANGE_FRACTION", 1.01)
    draws.clear()
    widest = pipeline.make_dance(short_song, seed=1)
    assert draws == list(range(pipeline.MAX_REDRAWS + 1))
    p = first.profile
    assert joint_groups_range(widest.trajectory, p)["arms"] >= joint_groups_range(first.trajectory, p)["arms"]


def test_a_song_without_a_beat_says_so_in_the_report(tmp_path, capsys):
    """A constant hum danced a full routine on a made-up grid with every check PASS; the only sign
    was a log line. The report now carries it (WARN), and on a song with beats it is absent."""
    import soundfile as sf

    path = tmp_path / "hum.wav"
    t = np.arange(22050 * 10) / 22050
    sf.write(path, (0.3 * np.sin(2 * np.pi * 110 * t)).astype(np.float32), 22050)
    assert main(["check", str(path), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    found = [c for c in rep["checks"] if c["name"] == "beats_found"]
    assert found and found[0]["status"] == "WARN" and "no steady beat" in found[0]["detail"]
    assert "the robot only sways" in found[0]["detail"]          # no routine on a grid the hum does not keep
    arms = [c for c in rep["checks"] if c["name"] == "arm_range_fraction"]
    assert arms and arms[0]["status"] == "WARN" and "only sways" in arms[0]["detail"]   # a sway is not a failure
    assert rep["verdict"] == "WARN"


def test_a_users_profile_is_told_which_model_was_simulated(short_song, tmp_path, capsys):
    """A copied profile whose mjcf is not beside it simulates the built-in model of that name; the
    report said nothing of it (QA: an edited op3.xml in the working folder was silently ignored)."""
    from tests.conftest import REPO

    mine = tmp_path / "my.toml"
    mine.write_text((REPO / "hardware" / "op3.toml").read_text())
    assert main(["check", str(short_song), "--robot", str(mine)]) in (0, 1)
    out = capsys.readouterr().out
    assert "robot model simulated:" in out and "sim/op3.xml" in out
    assert main(["check", str(short_song)]) in (0, 1)
    assert "robot model simulated" not in capsys.readouterr().out          # the built-in profile
