"""The evaluation's controls and seam-ablation variants (robodance.eval.run)."""

from __future__ import annotations

import pytest

from robodance.choreography import ChoreographyOptions
from robodance.errors import InputError
from robodance.eval.run import CONTROLS, VARIANTS, control_options, run_eval


def test_random_controls_are_what_their_names_say():
    aligned = control_options("random_aligned")
    assert aligned.method == "random" and aligned.beat_align is True
    assert control_options("random") == aligned          # the older name
    lit = control_options("random_unaligned")
    assert lit.method == "random" and lit.beat_align is False   # chosen at random AND not aligned
    # everything else is the pipeline's
    base = ChoreographyOptions(seam="none", temperature=0.3)
    assert control_options("random_unaligned", base).seam == "none"
    assert control_options("random_unaligned", base).temperature == 0.3


def test_seam_ablation_variants():
    for seam in ("none", "blend", "srm"):
        o = control_options(f"seam_{seam}")
        assert o.seam == seam and o.srm_all_seams is False and o.method == ChoreographyOptions().method
    o = control_options("seam_srm_all")
    assert o.seam == "srm" and o.srm_all_seams is True
    assert control_options("half_beat") is None
    assert set(VARIANTS) == {"pipeline", *CONTROLS}


def test_unknown_or_impossible_controls(tmp_path):
    with pytest.raises(InputError, match="unknown control"):
        control_options("shuffled")
    with pytest.raises(InputError, match="unknown control"):
        run_eval(["song.wav"], controls=["shuffled"])
    with pytest.raises(InputError, match="give songs"):
        run_eval(dance_dirs=[tmp_path], controls=["random_unaligned"])


# ------------------------------------------------------------------ sensitivity controls

import numpy as np

from robodance.eval import controls as C
from robodance.eval import distribution as D
from robodance.eval import evaluate as E
from robodance.eval import physics as P
from robodance.eval.ssim import skeleton_ssim
from tests.test_eval_metrics import REST, J, on_beat_motion

FPS = 50.0
PERIOD = 0.5
BEATS = np.arange(0.5, 7.6, PERIOD) + 0.5 / FPS


def _dance(amp: float = 1.0) -> np.ndarray:
    """On-beat arm sway (speed minima on BEATS), the left arm also lifting sideways
    (asymmetric, so a mirror shows), feet planted."""
    m = on_beat_motion(fps=FPS, period_s=PERIOD, duration_s=8.0, phase_s=0.5 / FPS)
    p = REST + amp * (m - REST)
    t = np.arange(p.shape[0]) / FPS
    lift = 0.25 * amp * (1 - np.cos(2 * np.pi * t / (2 * PERIOD)))
    p[:, J["l_wrist"], 1] += lift
    p[:, J["l_elbow"], 1] += 0.5 * lift
    return p


def _apply(name, human, robot=None, *, seed=0, song="s"):
    return C.apply_control(name, human_m=human, human_fps=FPS, robot_m=robot, robot_fps=FPS if robot is not None
                           else None, beats_s=BEATS, song=song, seed=seed)


def test_control_names_and_repeatability():
    for name in C.TRANSFORM_CONTROLS:
        assert name in CONTROLS and control_options(name) is None
        d = _dance()
        a, ra = _apply(name, d, 0.28 * d)
        b, rb = _apply(name, d, 0.28 * d)
        np.testing.assert_array_equal(a, b)                   # seeded by (song, seed, control)
        np.testing.assert_array_equal(ra, rb)
        assert a.shape == d.shape and ra.shape == d.shape
    with pytest.raises(InputError, match="unknown transform control"):
        _apply("shuffled", _dance())


def test_jitter_raises_pfc_foot_skating_and_kinetic_fid():
    d = _dance()
    j, _ = _apply("jitter", d)
    assert np.std(j - d) == pytest.approx(C.JITTER_STD_M, rel=0.05)
    assert P.pfc(d, fps=FPS) < 1e-9 < P.pfc(j, fps=FPS)          # still feet: PFC 0 before
    assert P.foot_skating(d, fps=FPS).ratio == 0.0
    assert P.foot_skating(j, fps=FPS).ratio > 0.2
    cfg = E.EvalConfig(clip_s=None)
    clean = [E.evaluate_motion(_dance(a), fps=FPS, beats_s=BEATS, config=cfg).features for a in (0.8, 0.9, 1.0, 1.1)]
    shaky = [E.evaluate_motion(_apply("jitter", _dance(a), seed=k)[0], fps=FPS, beats_s=BEATS, config=cfg).features
             for k, a in enumerate((0.8, 0.9, 1.0, 1.1))]
    ref = np.stack([f.kinetic for f in clean]).astype(np.float64)
    near = np.stack([_f.kinetic for _f in clean[:3]]).astype(np.float64)
    far = np.stack([f.kinetic for f in shaky[:3]]).astype(np.float64)
    assert D.fid(far, ref, shrinkage=True, floor_degenerate=True) > D.fid(near, ref, shrinkage=True,
                                                                          floor_degenerate=True) + 10


def test_still_lowers_diversity_bas_and_beat_hits():
    cfg = E.EvalConfig(clip_s=None)
    dances = [_dance(a) for a in (0.5, 0.8, 1.1, 1.4)]
    ref = np.stack([E.evaluate_motion(d, fps=FPS, beats_s=BEATS, config=cfg).features.kinetic
                    for d in dances]).astype(np.float64)
    ms = [E.evaluate_motion(d, fps=FPS, beats_s=BEATS, config=cfg) for d in dances]
    ss = [E.evaluate_motion(_apply("still", d, seed=k)[0], fps=FPS, beats_s=BEATS, config=cfg)
          for k, d in enumerate(dances)]
    s0 = _apply("still", dances[0])[0]
    assert np.sqrt(np.mean((s0 - dances[0][:1]) ** 2)) == pytest.approx(C.STILL_SWAY_RMS_M, rel=1e-6)
    # (joints the synthetic reference never moves: the std floor, as the report uses)
    div = D.diversity(np.stack([m.features.kinetic for m in ms]).astype(np.float64), ref, floor_degenerate=True)
    div_still = D.diversity(np.stack([m.features.kinetic for m in ss]).astype(np.float64), ref,
                            floor_degenerate=True)
    assert div_still < 0.2 * div
    assert np.mean([m.bas_bailando for m in ss]) < np.mean([m.bas_bailando for m in ms]) - 0.3
    assert np.mean([m.beat_hit.hit_rate for m in ss]) < np.mean([m.beat_hit.hit_rate for m in ms]) - 0.3


def test_foot_slide_raises_the_foot_skating_ratio():
    d = _dance()
    s, _ = _apply("foot_slide", d)
    # the glide: 0.6 m/s along the floor diagonal, ±0.15 m, same for every joint
    step = np.linalg.norm(np.diff(s[:, J["pelvis"], :2] - d[:, J["pelvis"], :2], axis=0), axis=1) * FPS
    assert np.median(step) == pytest.approx(C.SLIDE_SPEED_M_S, rel=1e-6)
    peak = np.abs(s[:, :, :2] - d[:, :, :2]).max()
    assert 0.95 * C.SLIDE_AMPLITUDE_M / np.sqrt(2) < peak <= C.SLIDE_AMPLITUDE_M / np.sqrt(2) + 1e-12
    for legacy in (True, False):
        before = P.foot_skating(d, fps=FPS, legacy=legacy)
        after = P.foot_skating(s, fps=FPS, legacy=legacy)
        assert before.ratio == 0.0 and after.ratio > 0.8
        assert after.left_contact_frames == before.left_contact_frames    # the feet are still "planted"


def test_robot_mirror_and_delay_lower_ssim():
    d = _dance()
    robot = 0.28 * d
    base = skeleton_ssim(d, robot, fps_a=FPS, fps_b=FPS, sample_hz=10.0, size_px=64)
    _, mir = _apply("robot_mirror", d, robot)
    _, late = _apply("robot_delay", d, robot)
    h, _ = _apply("robot_delay", d, robot)
    np.testing.assert_array_equal(h, d)                       # robot controls leave the human alone
    # half a beat late: 0.25 s at 50 fps = 12.5 -> 12 frames, first pose held
    np.testing.assert_allclose(late[12:], robot[:-12])
    assert C.beat_delay_s(BEATS) == pytest.approx(0.25)
    m = skeleton_ssim(d, mir, fps_a=FPS, fps_b=FPS, sample_hz=10.0, size_px=64)
    la = skeleton_ssim(d, late, fps_a=FPS, fps_b=FPS, sample_hz=10.0, size_px=64)
    assert base["front"] > 0.99
    assert m["front"] < base["front"] - 0.02                  # the lifted hand is on the wrong side
    assert la["front"] < base["front"] - 0.01 and la["side"] < base["side"] - 0.01
    cfg = E.EvalConfig(clip_s=None)
    on = E.evaluate_motion(robot, fps=FPS, beats_s=BEATS, config=cfg)
    off = E.evaluate_motion(late, fps=FPS, beats_s=BEATS, config=cfg)
    assert off.bas_bailando < on.bas_bailando - 0.5


def test_transform_controls_in_a_report():
    from robodance.eval.run import MotionPair, evaluate_control

    pairs = [MotionPair(song=f"s{k}", seed=s, beats_s=BEATS, human_m=_dance(0.7 + 0.1 * k + 0.05 * s), human_fps=FPS,
                        robot_m=0.28 * _dance(0.7 + 0.1 * k + 0.05 * s), robot_fps=FPS, robot_source="trajectory")
             for k in range(3) for s in range(2)]
    cfg = E.EvalConfig(clip_s=4.0)
    from robodance.eval.report import build_report
    from robodance.eval.run import evaluate_pairs

    evals = evaluate_pairs(pairs, variant="pipeline", config=cfg)
    for c in ("foot_slide", "robot_delay"):
        evals += evaluate_control(pairs, c, config=cfg)
    rep = build_report(evals, reference=None, config=cfg)
    assert rep.separation["foot_slide"]["human"]["foot_skating"]["separated"] is True
    assert rep.separation["robot_delay"]["robot"]["bas_bailando"]["separated"] is True
    assert rep.separation["robot_delay"]["human"]["bas_bailando"]["separated"] is False
