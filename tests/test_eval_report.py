"""Evaluation pipeline above the metrics: per-dance/set evaluation, robot FK, report, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from robodance.errors import InputError, SimulationError
from robodance.eval import evaluate as E
from robodance.eval import report as R
from robodance.eval import robot_fk as K
from tests.test_eval_metrics import REST, on_beat_motion, still

PERIOD = 0.5
BEATS = np.arange(0.5, 7.6, PERIOD) + 0.5 / 50.0


def _dance(phase=0.0, amp=1.0):
    m = on_beat_motion(fps=50.0, period_s=PERIOD, duration_s=8.0, phase_s=0.5 / 50.0 + phase)
    return REST + amp * (m - REST)


def _reference():
    return E.reference_features(_reference_motions(), config=E.EvalConfig(clip_s=4.0))


def test_evaluate_dance_human_and_robot():
    ref = _reference()
    cfg = E.EvalConfig(clip_s=4.0)
    robot = 0.28 * _dance()                      # a robot-sized copy of the same motion
    d = E.evaluate_dance(human_m=_dance(), human_fps=50.0, beats_s=BEATS, song="s", robot_m=robot,
                         robot_fps=50.0, robot_source="trajectory", config=cfg)
    assert d.human.bas_bailando > 0.94 and d.human.beat_hit.hit_rate == 1.0
    # scaled back to human height, the robot copy has the same scale-free and scaled metrics
    assert d.robot.bas_bailando == pytest.approx(d.human.bas_bailando, abs=1e-6)
    assert d.ssim["mean"] > 0.99
    late = E.evaluate_dance(human_m=_dance(phase=PERIOD / 2), human_fps=50.0, beats_s=BEATS, song="s", config=cfg)
    assert late.human.bas_bailando < 0.05 and late.robot is None
    rows = E.set_metrics([d, late], side="human", reference=ref, config=cfg)
    assert rows["n_dances"] == 2
    assert math.isfinite(rows["fid_k"]) and math.isfinite(rows["div_g"])
    assert rows["multimodality"] > 0                  # two dances of song "s"
    rrow = E.set_metrics([d], side="robot", reference=ref, config=cfg)
    assert rrow["ssim_front"] > 0.99


def _reference_motions():
    rng = np.random.default_rng(0)
    motions = []
    for k in range(6):
        m = still(400)
        t = np.arange(400) / 50.0
        for j in range(m.shape[1]):
            m[:, j, :] += 0.05 * rng.standard_normal(3) * np.sin(2 * np.pi * (0.5 + k * 0.3) * t)[:, None]
        motions.append((f"ref{k}", m, 50.0))
    return motions


def test_reference_windows():
    # public-code setting: 8 s clips, 4 s windows, half-window (2 s) hop: starts 0, 2, 4 -> 3 windows each
    ref = E.reference_features(_reference_motions(), config=E.EvalConfig(clip_s=4.0, fid_public=True))
    assert ref.n == 18 and ref.kinetic.shape == (18, 72) and ref.geometric.shape == (18, 32)
    # default: 1 s hop (starts 0..4 -> 5 windows) and every window mirrored -> 10 per clip
    ref = _reference()
    assert ref.n == 60 and sum(n.endswith("~mirror") for n in ref.names) == 30
    # split halves: start 0 lies in the first 4 s, start 4 in the last 4 s, the rest straddle the middle
    assert list(ref.half[:10]) == [0, 0, -1, -1, -1, -1, -1, -1, 1, 1]
    floor = E.reference_floor(ref, E.EvalConfig(clip_s=4.0))
    assert floor["n_half0"] == floor["n_half1"] == 12 and floor["fid_k"] > 0 and math.isfinite(floor["fid_g"])
    row = E.reference_row(ref, E.EvalConfig(clip_s=4.0))
    assert row["fid_k"] == floor["fid_k"]
    with pytest.raises(InputError):
        E.reference_features([("tiny", still(2), 50.0)])


def test_report_markdown_json_and_plots(tmp_path):
    cfg = E.EvalConfig(clip_s=4.0)
    ds = [E.evaluate_dance(human_m=_dance(amp=a), human_fps=50.0, beats_s=BEATS, song=f"song{k}", seed=0,
                           robot_m=0.3 * _dance(amp=a), robot_fps=50.0, robot_source="trajectory", config=cfg)
          for k, a in enumerate((1.0, 0.7))]
    ds += [E.evaluate_dance(human_m=_dance(amp=1.0), human_fps=50.0, beats_s=BEATS + PERIOD / 2, song="song0",
                            variant="half_beat", config=cfg)]
    rep = R.build_report(ds, reference=_reference(), config=cfg, notes=["a note"])
    md = R.to_markdown(rep)
    assert "BAS (Bailando)" in md and "BAS (FACT)" in md and "NOT comparable" in md
    assert "| pipeline | robot | 2 |" in md and "| half_beat | human | 1 |" in md
    js = rep.to_json()
    json.dumps(js)                                    # strictly serialisable (NaN -> None)
    assert js["rows"]["pipeline"]["human"]["bas_bailando"] > 0.9
    assert js["rows"]["half_beat"]["human"]["bas_bailando"] < 0.1
    assert js["config"]["legacy"] is True
    pytest.importorskip("matplotlib")
    f1 = R.plot_beat_grid(human_m=_dance(), human_fps=50.0, beats_s=BEATS,
                          robot_m=_dance(), robot_fps=50.0, title="t", window_s=8.0)
    f2 = R.plot_metrics_per_song(rep)
    for f in (f1, f2):
        assert f[:8] == b"\x89PNG\r\n\x1a\n"
    md_path, js_path = R.write_report(tmp_path, rep, figures={"b.png": f1, "m.png": f2})
    assert "![b](b.png)" in md_path.read_text()
    assert (tmp_path / "m.png").read_bytes() == f2
    assert json.loads(js_path.read_text())["reference_clips"]
    # a second report into the folder: the plot of a song it does not have goes with the old report;
    # files the old report did not list stay
    (tmp_path / "mine.png").write_bytes(b"user's")
    R.write_report(tmp_path, rep, figures={"m.png": f2})
    assert not (tmp_path / "b.png").exists() and (tmp_path / "m.png").exists()
    assert (tmp_path / "mine.png").read_bytes() == b"user's"
    assert "b.png" not in md_path.read_text()


def test_robot_fk_stand_pose_both_robots():
    from robodance.robot.profile import load_profile
    from robodance.types import JointTrajectory

    for name in ("op3", "sts_kit"):
        prof = load_profile(name)
        st = np.asarray(prof.stand_pose_rad)
        tr = JointTrajectory(prof.joint_names, 50.0, np.repeat(st[None], 4, axis=0))
        rp = K.robot_poses_from_trajectory(tr, prof)
        p = rp.positions_m[0]
        assert rp.positions_m.shape == (4, 19, 3)
        h = K.standing_height_m(rp.positions_m)
        assert 0.3 < h < 0.7                                  # a small humanoid
        # left is +Y, head above chest above pelvis above knees above ankles, toes forward
        idx = {n: i for i, n in enumerate(K.JOINT_NAMES)}
        assert p[idx["l_hip"], 1] > 0 > p[idx["r_hip"], 1]
        assert p[idx["head"], 2] > p[idx["chest"], 2] > p[idx["pelvis"], 2] > p[idx["l_knee"], 2] > p[idx["l_ankle"], 2]
        assert p[idx["l_toe"], 0] > p[idx["l_ankle"], 0]
        assert p[:, 2].min() == pytest.approx(0.0, abs=1e-6)
        # bending the left knee moves the left ankle and nothing on the right
        q = np.repeat(st[None], 2, axis=0)
        q[1, prof.joint_names.index("l_knee")] += 0.5
        rp2 = K.robot_poses_from_trajectory(JointTrajectory(prof.joint_names, 50.0, q), prof)
        moved = np.linalg.norm(rp2.positions_m[1] - rp2.positions_m[0], axis=1) > 1e-4
        assert moved[idx["l_ankle"]] and moved[idx["l_toe"]] and not moved[idx["r_ankle"]]


def test_robot_fk_rejects_wrong_qpos(tmp_path):
    from robodance.robot.profile import load_profile

    with pytest.raises(SimulationError, match="qpos history"):
        K.robot_poses_from_qpos(np.zeros((3, 2)), mjcf_path=load_profile("op3").mjcf_path(), fps=50.0)


def test_scale_to_height():
    s = K.scale_to_height(0.3 * REST[None], height_m=1.7)
    assert K.standing_height_m(s) == pytest.approx(1.7)


def _write_dance_dir(path, human, beats, robot_name="op3"):
    from robodance.fileio import atomic_write_json, atomic_write_npz
    from robodance.motion.skeleton import JOINT_NAMES, PARENTS
    from robodance.robot.profile import load_profile

    prof = load_profile(robot_name)
    path.mkdir(parents=True)
    atomic_write_npz(path / "poses.npz", positions_m=human.astype(np.float32), fps=np.float64(50.0),
                     joint_names=np.array(JOINT_NAMES), parents=np.array(PARENTS, dtype=np.int64))
    n = 100
    q = np.repeat(np.asarray(prof.stand_pose_rad)[None], n, axis=0)
    q[:, prof.joint_names.index("l_el")] += 0.3 * np.sin(np.arange(n) / 50.0 * 2 * np.pi)
    atomic_write_json(path / "choreography.json", {
        "robot": robot_name, "joint_names": list(prof.joint_names), "rate_hz": 50.0,
        "times_s": list(np.arange(n) / 50.0), "positions_rad": q.tolist(), "beats_s": list(beats), "seed": 3})


def test_cli_eval_on_saved_dances(tmp_path, capsys):
    from robodance.cli import main

    _write_dance_dir(tmp_path / "d1", _dance(), BEATS)
    _write_dance_dir(tmp_path / "d2", _dance(amp=0.5), BEATS)
    out = tmp_path / "out"
    rc = main(["eval", "--dance", str(tmp_path / "d1"), "--dance", str(tmp_path / "d2"), "--out", str(out),
               "--json", "--controls", "half_beat", "--clip-s", "4"])
    assert rc == 0
    js = json.loads(capsys.readouterr().out)
    assert js["rows"]["pipeline"]["human"]["n_dances"] == 2
    assert js["rows"]["pipeline"]["human"]["bas_bailando"] > js["rows"]["half_beat"]["human"]["bas_bailando"]
    # without --no-sim a saved dance is simulated, as 'eval SONG' does
    assert js["dances"][0]["seed"] == 3 and js["dances"][0]["robot_source"] == "sim"
    assert (out / "report.md").is_file() and (out / "report.json").is_file()


def test_cli_eval_errors(tmp_path, capsys):
    from robodance.cli import main

    assert main(["eval"]) != 0
    assert "nothing to evaluate" in capsys.readouterr().err
    assert main(["eval", str(tmp_path / "missing.wav")]) != 0
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["eval", "--dance", str(tmp_path / "empty")]) != 0
    assert "poses.npz" in capsys.readouterr().err


def test_spread_and_separation_against_the_pipeline():
    cfg = E.EvalConfig(clip_s=4.0)
    ref = _reference()
    ds, hb = [], []
    for seed, a in enumerate((1.0, 0.8, 0.9)):
        for k in range(3):
            d = E.evaluate_dance(human_m=_dance(amp=a + 0.05 * k), human_fps=50.0, beats_s=BEATS, song=f"s{k}",
                                 seed=seed, config=cfg)
            ds.append(d)
            hb.append(E.evaluate_dance(human_m=_dance(amp=a + 0.05 * k), human_fps=50.0, beats_s=BEATS + PERIOD / 2,
                                       song=f"s{k}", seed=seed, variant="half_beat", config=cfg))
    rep = R.build_report(ds + hb, reference=ref, config=cfg)
    sp = rep.spread["pipeline"]["human"]
    assert rep.spread_method["pipeline"]["human"]["bas_bailando"] == "seeds"
    assert rep.spread_method["pipeline"]["human"]["multimodality"] == "songs-bootstrap"
    assert sp["fid_k"] > 0 and math.isfinite(sp["multimodality"])
    sep = rep.separation["half_beat"]["human"]
    # the beats moved by half a beat: the beat metrics separate, the motion-only ones cannot
    assert sep["bas_bailando"]["separated"] is True and sep["beat_hit_rate"]["separated"] is True
    assert sep["fid_k"]["separated"] is False and sep["fid_k"]["delta"] == pytest.approx(0.0)
    assert sep["div_g"]["separated"] is False
    md = R.to_markdown(rep)
    assert "## Separation from the pipeline" in md and "✓" in md
    assert "half_beat / human: BAS (Bailando)" in md
    js = rep.to_json()
    json.dumps(js)
    assert js["separation"]["half_beat"]["human"]["bas_fact"]["separated"] is True


def test_one_seed_spread_is_a_bootstrap_over_songs():
    cfg = E.EvalConfig(clip_s=4.0)
    ds = [E.evaluate_dance(human_m=_dance(amp=0.6 + 0.1 * k), human_fps=50.0, beats_s=BEATS, song=f"s{k}",
                           config=cfg) for k in range(4)]
    sp, meth = E.set_spread(ds, side="human", reference=_reference(), config=cfg)
    assert set(meth.values()) == {"songs-bootstrap"} and sp["div_k"] > 0
    # one song, one seed: nothing to estimate a spread from
    sp1, _ = E.set_spread(ds[:1], side="human", reference=None, config=cfg)
    assert all(not math.isfinite(v) for v in sp1.values())


def test_cli_eval_sensitivity_controls_on_saved_dances(tmp_path, capsys):
    from robodance.cli import main

    _write_dance_dir(tmp_path / "d1", _dance(), BEATS)
    _write_dance_dir(tmp_path / "d2", _dance(amp=0.5), BEATS)
    rc = main(["eval", "--dance", str(tmp_path / "d1"), "--dance", str(tmp_path / "d2"), "--json",
               "--controls", "still", "foot_slide", "robot_delay", "--clip-s", "4"])
    assert rc == 0
    js = json.loads(capsys.readouterr().out)
    assert set(js["rows"]) == {"pipeline", "still", "foot_slide", "robot_delay"}
    assert js["rows"]["foot_slide"]["human"]["foot_skating"] > js["rows"]["pipeline"]["human"]["foot_skating"] + 0.5
    assert js["rows"]["still"]["human"]["bas_bailando"] < js["rows"]["pipeline"]["human"]["bas_bailando"]
    # the robot controls leave the human side alone
    assert js["rows"]["robot_delay"]["human"]["bas_bailando"] == js["rows"]["pipeline"]["human"]["bas_bailando"]
    assert "separation" in js and "foot_slide" in js["separation"]


def test_a_spread_at_float_noise_level_counts_as_zero():
    """A metric that never varies (foot skating 0 on every seed) has a spread of float noise;
    a control that moves it is separated with ratio inf, not a ratio of 1e16."""
    sep = E.separation({"foot_skating": 0.0, "fid_k": 100.0}, {"foot_skating": 0.9, "fid_k": 100.0},
                       {"foot_skating": 3e-17, "fid_k": 1e-15}, {"foot_skating": 0.0, "fid_k": 0.0})
    assert sep["foot_skating"]["ratio"] == math.inf and sep["foot_skating"]["separated"] is True
    assert sep["fid_k"]["ratio"] == 0.0 and sep["fid_k"]["separated"] is False
    noisy = E.separation({"fid_k": 100.0}, {"fid_k": 100.0 + 1.4e-14}, {"fid_k": 1e-15}, {"fid_k": 0.0})
    assert noisy["fid_k"]["separated"] is False and noisy["fid_k"]["delta"] == 0.0


# ------------------------------------------------------------------ saved dance folders (QA round 9a)

@pytest.fixture(scope="module")
def played(short_song, tmp_path_factory):
    """A real dance folder: 'robodance play SONG --sim --out DIR'."""
    from robodance.cli import main

    out = tmp_path_factory.mktemp("played") / "dance"
    assert main(["play", str(short_song), "--sim", "--out", str(out)]) == 0
    return out


def _copy_dance(src, dst, edit=None):
    """A copy of the dance folder ``src`` with ``edit(choreography dict)`` applied (in place, or
    the value it returns when not None)."""
    import shutil

    shutil.copytree(src, dst)
    if edit is not None:
        cj = dst / "choreography.json"
        chor = json.loads(cj.read_text())
        new = edit(chor)
        cj.write_text(json.dumps(chor if new is None else new))          # allow_nan: NaN is written as NaN, as json does
    return dst


def _cut_rows(c):
    c["positions_rad"] = [r[:5] for r in c["positions_rad"]]


def _set(key, value):
    return lambda c: c.__setitem__(key, value)


def _nan_angle(c):
    c["positions_rad"][3][2] = float("nan")


def _times_back(c):
    c["times_s"][5] = c["times_s"][2]


BROKEN_CHOREOGRAPHY = {
    "wrongshape": (_cut_rows, "positions_rad must be T >= 2 rows of 20 angles"),
    "ratestr": (_set("rate_hz", "fast"), "rate_hz must be a finite number > 0"),
    "rate0": (_set("rate_hz", 0), "rate_hz must be a finite number > 0"),
    "posempty": (lambda c: c.update(positions_rad=[], times_s=[]), "positions_rad must be a list of rows"),
    "jointnames_wrong": (lambda c: c.update(joint_names=["a"] * len(c["joint_names"])), "joint_names do not match"),
    "nanpos": (_nan_angle, "positions_rad holds 1 NaN"),
    "times_back": (_times_back, "times_s must start at >= 0 s and increase"),
    "beats_text": (_set("beats_s", ["one", "two"]), "beats_s must hold only numbers"),
    "beats_unsorted": (lambda c: c.update(beats_s=c["beats_s"][::-1]), "beats_s must be in increasing order"),
    "robotbad": (_set("robot", "nosuch"), "unknown robot 'nosuch'"),
    "seedstr": (_set("seed", "x"), "seed must be an integer"),
    "nokeys": (lambda c: c.clear(), "no joint_names, rate_hz, positions_rad"),
    "notobject": (lambda c: [1, 2], "must be a JSON object, found list"),
}


@pytest.mark.parametrize("case", sorted(BROKEN_CHOREOGRAPHY))
def test_a_broken_choreography_is_an_input_error_naming_the_file(case, played, tmp_path, capsys):
    """Every fault of choreography.json is exit 2 with '<file>: <what is wrong>', never
    'unexpected ... this is a bug' (exit 1) or a robot-model message about the MJCF."""
    from robodance.cli import main

    edit, needle = BROKEN_CHOREOGRAPHY[case]
    d = _copy_dance(played, tmp_path / case, edit)
    rc = main(["eval", "--dance", str(d), "--no-sim"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert f"{d / 'choreography.json'}: " in err and needle in err, err
    assert "bug" not in err


def test_the_played_folder_itself_passes_the_checks(played):
    from robodance.eval.run import load_dance_dir

    p = load_dance_dir(played)
    assert p.robot_source == "trajectory" and p.beats_s.size > 4 and p.robot_m.shape[1:] == (19, 3)


def test_a_poses_file_that_is_not_npz_is_called_so(played, tmp_path, capsys):
    from robodance.cli import main

    d = _copy_dance(played, tmp_path / "badnpz")
    (d / "poses.npz").write_text("garbage")
    assert main(["eval", "--dance", str(d)]) == 2
    err = capsys.readouterr().err
    assert f"{d / 'poses.npz'}: not a valid .npz file" in err
    assert "pickle" not in err                        # numpy's advice to load it unsafely


def test_missing_and_repeated_dance_folders(played, tmp_path, capsys):
    from robodance.cli import main

    assert main(["eval", "--dance", str(tmp_path / "nonexist")]) == 2
    assert f"dance folder {tmp_path / 'nonexist'} does not exist" in capsys.readouterr().err
    # the same folder twice (spelt differently) would count one dance twice
    assert main(["eval", "--dance", str(played), "--dance", str(played) + "/", "--no-sim"]) == 2
    assert "is given twice" in capsys.readouterr().err


def test_sources_with_one_name_get_unique_report_names(tmp_path):
    from robodance.eval.run import source_names

    a, b = tmp_path / "a", tmp_path / "b"
    assert source_names([a / "mono16.wav", b / "mono16.wav", a / "other.wav"], []) == \
        ["a/mono16", "b/mono16", "other"]
    # a dance folder named like a song, and two folders "x" under parents of one name
    assert source_names([a / "d.wav"], [b / "d", a / "x" / "p" / "x", b / "p" / "x"]) == \
        ["a/d", "b/d", "p/x", "p/x #2"]
    with pytest.raises(InputError, match="given twice"):
        source_names([a / "s.wav", tmp_path / "b" / ".." / "a" / "s.wav"], [])


@pytest.mark.parametrize("swapped", ["poses.npz", "report.json", "old report.json"])
def test_a_folder_mixed_from_two_dances_is_refused(played, swapped, short_song, tmp_path, capsys):
    """A kill between the renames of 'play --out' can leave the files of two dances in one folder
    (QA: seed 7's choreography beside seed 0's poses was scored as one dance)."""
    from robodance.cli import main

    other = tmp_path / "other"
    assert main(["play", str(short_song), "--sim", "--seed", "7", "--out", str(other)]) == 0
    mixed = tmp_path / "mixed"
    _copy_dance(played, mixed)
    if swapped == "old report.json":              # one from before the key: an older dance's
        rep = json.loads((mixed / "report.json").read_text())
        del rep["poses_sha256"]
        (mixed / "report.json").write_text(json.dumps(rep))
    else:
        (mixed / swapped).write_bytes((other / swapped).read_bytes())
    capsys.readouterr()
    assert main(["eval", "--dance", str(mixed), "--no-sim"]) == 2
    assert "are of different dances" in capsys.readouterr().err
    assert main(["eval", "--dance", str(played), "--no-sim"]) == 0


def test_a_reference_folder_without_motions_is_an_error(played, tmp_path, capsys):
    """QA: --reference EMPTYDIR was a warning and exit 0, FID silently missing."""
    from robodance.cli import main

    (tmp_path / "empty").mkdir()
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x.bvh").write_text("not a bvh")
    for ref in ("empty", "junk"):
        assert main(["eval", "--dance", str(played), "--no-sim", "--reference", str(tmp_path / ref)]) == 2
        assert "--reference" in capsys.readouterr().err
    # before any dance is made (second review: after minutes of them)
    from robodance.eval import run as R

    made = []
    real = R.generate_variants
    R.generate_variants = lambda *a, **k: made.append(1) or real(*a, **k)
    try:
        with pytest.raises(InputError, match="--reference"):
            R.run_eval(["x.wav"], reference_paths=[tmp_path / "empty"])
    finally:
        R.generate_variants = real
    assert not made


def test_two_dance_folders_of_one_name_make_two_rows_and_two_plots(played, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from robodance.cli import main

    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    _copy_dance(played, tmp_path / "a" / "d")
    _copy_dance(played, tmp_path / "b" / "d")
    out = tmp_path / "out"
    assert main(["eval", "--dance", str(tmp_path / "a" / "d"), "--dance", str(tmp_path / "b" / "d"),
                 "--no-sim", "--json", "--out", str(out)]) == 0
    js = json.loads(capsys.readouterr().out)
    assert [d["song"] for d in js["dances"]] == ["a/d", "b/d"]
    assert (out / "beats_a_d.png").is_file() and (out / "beats_b_d.png").is_file()


def test_eval_out_into_a_dance_folder_is_refused_before_any_work(played, tmp_path, capsys, monkeypatch):
    from robodance.cli import main
    from robodance.eval import run

    d = _copy_dance(played, tmp_path / "d")
    before = (d / "report.json").read_bytes()

    def no_work(*a, **k):
        raise AssertionError("run_eval must not start")

    monkeypatch.setattr(run, "run_eval", no_work)
    assert main(["eval", "--dance", str(d), "--out", str(d)]) == 2
    err = capsys.readouterr().err
    assert "is a dance folder" in err and "give another folder" in err
    assert (d / "report.json").read_bytes() == before and not (d / "report.md").exists()


def test_no_beats_means_no_beat_hit_rate(played, tmp_path, capsys):
    """beats_s null: nothing to hit, so Beat Hit Rate is '–' / null, not 0.0 %."""
    from robodance.cli import main

    d = _copy_dance(played, tmp_path / "beatsnull", _set("beats_s", None))
    assert main(["eval", "--dance", str(d), "--no-sim", "--json"]) == 0
    js = json.loads(capsys.readouterr().out)
    for side in ("human", "robot"):
        assert js["rows"]["pipeline"][side]["beat_hit_rate"] is None
        assert js["dances"][0][side]["beat_hit_rate"] is None
    # the same in the tables (console and report.md)
    cfg = E.EvalConfig(clip_s=4.0)
    ds = [E.evaluate_dance(human_m=_dance(), human_fps=50.0, beats_s=np.zeros(0), song="s", robot_m=0.3 * _dance(),
                           robot_fps=50.0, robot_source="trajectory", config=cfg)]
    rep = R.build_report(ds, reference=None, config=cfg)
    k = 3 + [c[0] for c in R.COLUMNS].index("beat_hit_rate")
    for line in R.markdown_table(rep).splitlines()[2:]:
        assert line.split(" | ")[k] == "–", line
    per_dance = R.to_markdown(rep).split("## Per dance")[1]
    assert "0.0%" not in per_dance and "– / –" in per_dance


def test_the_console_says_where_the_robot_side_comes_from(played, tmp_path, capsys):
    """eval --dance simulates the saved trajectory like eval SONG, unless --no-sim; the console
    table says which robot motion was scored (not only report.md)."""
    from robodance.cli import main

    assert main(["eval", "--dance", str(played), "--clip-s", "4"]) == 0
    assert "robot side from MuJoCo simulation" in capsys.readouterr().out
    assert main(["eval", "--dance", str(played), "--clip-s", "4", "--no-sim"]) == 0
    assert "robot side from FK of the commanded joint trajectory" in capsys.readouterr().out


def test_eval_out_is_written_as_one_set(played, tmp_path, monkeypatch):
    """A Ctrl-C while eval --out wrote its plots left a truncated PNG beside the old report.md and
    report.json (the plots were saved straight onto their targets, the reports one by one)."""
    from robodance import fileio
    from robodance.cli import main

    out = tmp_path / "ev"
    assert main(["eval", "--dance", str(played), "--no-sim", "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert {"report.md", "report.json", "metrics_per_song.png"} <= set(before)
    assert any(n.startswith("beats_") for n in before)
    real = fileio._write_temp

    def interrupted(path, data):
        if path.name == "report.json":        # the last of the set: every plot is already on disk
            raise KeyboardInterrupt
        return real(path, data)

    monkeypatch.setattr(fileio, "_write_temp", interrupted)
    assert main(["eval", "--dance", str(played), "--no-sim", "--clip-s", "3", "--out", str(out)]) == 130
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_how_a_dance_was_made_is_recorded_and_reported(played, tmp_path, capsys):
    """The ablation switches and the robot were recorded nowhere: not in choreography.json,
    report.json, check --json or the eval report; --method with --dance was silently ignored."""
    from robodance.cli import main

    chor = json.loads((played / "choreography.json").read_text())
    assert chor["options"] == {"method": "rule", "seam": "blend", "beat_align": True}
    assert chor["song"].endswith("click120.wav")
    assert json.loads((played / "report.json").read_text())["choreography"]["method"] == "rule"
    assert main(["eval", "--dance", str(played), "--no-sim", "--json"]) == 0
    notes = json.loads(capsys.readouterr().out)["notes"]
    assert "pipeline dances (1): robot op3; choreography beat_align=True, method=rule, seam=blend." in notes
    # a folder written before the options were recorded
    old = _copy_dance(played, tmp_path / "old", lambda c: c.pop("options") and None)
    assert main(["eval", "--dance", str(old), "--no-sim", "--json"]) == 0
    assert any("choreography not recorded" in n for n in json.loads(capsys.readouterr().out)["notes"])
    for opt in (["--method", "random"], ["--seam", "none"], ["--no-beat-align"], ["--robot", "sts_kit"]):
        assert main(["eval", "--dance", str(played), "--no-sim", *opt]) == 2
        assert "the --dance folders hold dances made already" in capsys.readouterr().err
    assert main(["eval", str(played), "--no-sim"]) == 2
    assert "is a folder, not a song" in capsys.readouterr().err


def test_dances_made_differently_are_not_averaged_into_one_row(played, short_song, tmp_path, capsys, monkeypatch):
    """A default dance and a --no-beat-align one were averaged into one "pipeline" row, and neither
    the table nor the JSON said which dance was made how (QA, session 12)."""
    from robodance.cli import main

    nba = _copy_dance(played, tmp_path / "nba", lambda c: c["options"].update(beat_align=False))
    assert main(["eval", "--dance", str(played), "--dance", str(nba), "--no-sim"]) == 2
    err = capsys.readouterr().err
    assert "made differently and would be averaged into one row" in err and "beat_align=False" in err
    # one setting: each dance in the JSON says how it was made, and a saved FAIL verdict is noted
    fail = _copy_dance(played, tmp_path / "fail")
    rep = json.loads((fail / "report.json").read_text())
    rep["verdict"] = "FAIL"
    (fail / "report.json").write_text(json.dumps(rep))
    assert main(["eval", "--dance", str(played), "--dance", str(fail), "--no-sim", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["dances"][0]["choreography"] == {"method": "rule", "seam": "blend", "beat_align": True}
    assert out["dances"][0]["robot_name"] == "op3"
    assert any(n.startswith("dance folder fail: its play report says FAIL") for n in out["notes"])
    # refused before any dance is made (review: it generated every dance first), and a folder whose
    # options are not a choreography's is refused, not a crash (a list value was unhashable)
    import robodance.pipeline as P

    def no_dance(*a, **k):
        raise AssertionError("a dance was generated before the refusal")

    monkeypatch.setattr(P, "make_dance", no_dance)
    assert main(["eval", str(short_song), "--method", "random", "--dance", str(played), "--no-sim"]) == 2
    assert "made differently" in capsys.readouterr().err
    odd = _copy_dance(played, tmp_path / "odd", lambda c: c["options"].update(method=["rule"]))
    assert main(["eval", "--dance", str(odd), "--no-sim"]) == 2
    assert "are not a robodance choreography's" in capsys.readouterr().err


def test_the_reference_caveat_describes_the_set_given(played, shared_data, capsys):
    """The caveat described the built-in clips whatever --reference gave, and one short clip got no
    warning (QA, session 12)."""
    from robodance.cli import main

    clip = shared_data / "motion" / "cmu" / "01_01.bvh"
    assert main(["eval", "--dance", str(played), "--no-sim", "--reference", str(clip), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["caveats"][1].startswith("Reference set: the motions given with --reference")
    assert any("feature windows (fewer than" in n for n in out["notes"])
    assert main(["eval", "--dance", str(played), "--no-sim", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["caveats"][1].startswith("Reference set: the real clips listed below")


def test_a_bad_song_fails_before_any_dance_is_made(short_song, tmp_path, monkeypatch):
    """One unreadable song among several was found only after the songs before it were danced and
    simulated (minutes), and nothing was written."""
    import robodance.pipeline as P
    from robodance.errors import RobodanceError
    from robodance.eval.run import run_eval

    bad = tmp_path / "bad.wav"
    bad.write_bytes(b"not audio at all" * 100)
    made = []
    real = P.make_dance
    monkeypatch.setattr(P, "make_dance", lambda *a, **k: made.append(a) or real(*a, **k))
    with pytest.raises(RobodanceError, match="bad.wav"):
        run_eval([short_song, bad], simulate=False)
    assert made == []


def test_report_says_what_its_rows_average_and_what_could_not_be_computed():
    """n counted every dance while BAS averaged only those with music beats; "nothing separated" was
    said where nothing could be computed; no reference was only a stderr warning."""
    cfg = E.EvalConfig(clip_s=4.0)
    with_beats = E.evaluate_dance(human_m=_dance(), human_fps=50.0, beats_s=BEATS, song="a", config=cfg)
    without = E.evaluate_dance(human_m=_dance(), human_fps=50.0, beats_s=np.zeros(0), song="b", config=cfg)
    half = E.evaluate_dance(human_m=_dance(), human_fps=50.0, beats_s=BEATS + 0.25, song="a", variant="half_beat",
                            config=cfg)
    rep = R.build_report([with_beats, without, half], reference=None, config=cfg)
    assert any(n.startswith("pipeline: 1 of its 2 dances have no music beat in their span")
               and "average the other 1" in n for n in rep.notes)
    assert not any(n.startswith("half_beat:") for n in rep.notes)
    assert any(n.startswith("no reference motions") for n in rep.notes)
    assert rep.to_json()["rows"]["pipeline"]["human"]["n_dances"] == 2
    one = R.build_report([with_beats, half], reference=None, config=cfg)          # one song, one seed
    assert R.separated_summary(one) == ["half_beat / human: not computable (no spread: it needs 2+ seeds or 2+ songs)"]


def test_the_reference_clips_are_found_from_an_installed_package(shared_data, tmp_path, monkeypatch):
    """After the README's 'pip install .' the package lives in site-packages and '../shared/data'
    from it is nowhere: eval found no reference motions (FID and Div missing)."""
    from robodance.eval import reference as REF

    monkeypatch.setattr(REF, "__file__", str(tmp_path / "venv" / "lib" / "python3.11" / "site-packages"
                                          / "robodance" / "eval" / "reference.py"))
    monkeypatch.delenv("ROBODANCE_SHARED_DATA", raising=False)
    monkeypatch.chdir(shared_data.parents[1])                 # where 'shared/' is, as beside the repository
    assert REF.shared_data_dir().resolve() == shared_data.resolve()
    monkeypatch.setenv("ROBODANCE_SHARED_DATA", str(tmp_path / "mine"))
    assert REF.shared_data_dir() == tmp_path / "mine"
