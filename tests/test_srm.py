"""Seed 000 §3.2 abnormal frame optimisation (AFOA) and the shipped spatial refinement model (SRM)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robodance.choreography import srm as S
from robodance.choreography import srm_eval as E
from robodance.motion.skeleton import N_JOINTS

NOWHERE = Path("/nonexistent-shared-data")


def _held_out_library() -> list[np.ndarray]:
    """The held-out built-in moves (every fifth), at MODEL_FPS: available on a fresh clone."""
    from robodance.choreography.train_srm import load_clips, split_clips

    _, test = split_clips(load_clips(shared_motion=NOWHERE))
    assert test and all(c.source == "library" for c in test)
    return [c.positions_m for c in test]


def test_pose_difference_is_eq3():
    x = np.zeros((3, N_JOINTS, 3))
    x[1, 0] = (0.1, -0.2, 0.0)      # |0.1| + |0.2|
    x[1, 5] = (0.0, 0.0, 0.3)       # + |0.3|
    x[2] = x[1]
    x[2, 7, 1] = 0.05
    assert S.pose_difference(x) == pytest.approx([0.6, 0.05])
    # abnormal frame n: dP(n-1, n) * fps above the threshold
    assert S.abnormal_frames(x, fps=50.0, threshold_m_s=10.0).tolist() == [1]
    assert S.abnormal_frames(x, fps=50.0, threshold_m_s=40.0).tolist() == []


def test_keyframes_either_side_and_merging():
    # one abnormal frame: k1 = n - m, k2 = n + m
    assert S.keyframe_regions(np.array([20]), n_frames=100, m=6) == [(14, 26)]
    # an abnormal keyframe moves outwards until it is normal
    assert S.keyframe_regions(np.array([20, 26]), n_frames=100, m=6) == [(14, 32)]
    # two nearby abnormal frames share one region; far apart ones do not
    assert S.keyframe_regions(np.array([20, 30]), n_frames=100, m=6) == [(14, 36)]
    assert S.keyframe_regions(np.array([20, 60]), n_frames=100, m=6) == [(14, 26), (54, 66)]
    # clipped at the ends of the sequence
    assert S.keyframe_regions(np.array([2]), n_frames=100, m=6) == [(0, 8)]


def test_default_threshold_is_above_every_built_in_move():
    """The threshold rule of §3.2.1: no normal frame of the library is abnormal at the fastest warp."""
    from robodance.choreography.train_srm import resample
    from robodance.motion.library import load_library

    worst = 0.0
    for mv in load_library():
        x = resample(np.asarray(mv.positions_m, np.float64), mv.fps * 1.5, 50.0)
        worst = max(worst, float((S.pose_difference(x) * 50.0).max()))
    assert worst < S.DEFAULT_THRESHOLD_M_S < 1.25 * worst


def test_numpy_inference_matches_torch():
    torch = pytest.importorskip("torch")
    from robodance.choreography import train_srm as T

    torch.manual_seed(0)
    net = T.build_net(enc=16, hidden=24)
    rng = np.random.default_rng(0)
    seqs = [c for c in _held_out_library()]
    b = T.sample_batch(seqs, rng, batch=3, n_gap=7)
    with torch.no_grad():
        ref = T.rollout(net, *(torch.as_tensor(b[k], dtype=torch.float32) for k in ("hist", "target", "vf"))).numpy()
    model = S.SRM({k: v.numpy() for k, v in net.state_dict().items()})
    got = model.infill(b["hist"], b["target"], n_gap=7, velocity_factor_m_s=b["vf"])
    assert np.abs(got - ref).max() < 1e-4


def test_shipped_srm_beats_blend_on_held_out_gaps():
    """Ground-truth seams cut in held-out moves: the SRM must be clearly closer to the real
    frames than the blend cross-fade (a broken or untrained model is far worse than blend)."""
    model = S.load_model()
    rng = np.random.default_rng(7)
    cases = E.gap_cases(_held_out_library(), n_cases=150, rng=rng)
    sc = {s.method: s for s in E.score_gaps(cases, model=model)}
    assert sc["srm"].mpjpe_m < 0.8 * sc["blend"].mpjpe_m, (sc["srm"], sc["blend"])
    assert sc["srm"].mpjpe_m < sc["linear"].mpjpe_m
    # bone lengths are kept (the model rebuilds the pose along the keyframes' bones)
    assert sc["srm"].bone_error_m < 1e-4 < sc["blend"].bone_error_m
    # and the regenerated frames are not jittery (a from-scratch model trained as briefly was 3x blend's jerk)
    assert sc["srm"].jerk_m_s3 < 1.5 * sc["blend"].jerk_m_s3


def test_shipped_srm_smooths_jump_seams():
    """Seams joining two different held-out moves with a pose jump: the SRM removes the jump
    (residual dP * fps far below the untreated seam) without stretching bones."""
    model = S.load_model()
    rng = np.random.default_rng(3)
    cases = E.jump_cases(_held_out_library(), n_cases=60, rng=rng)
    sc = {s.method: s for s in E.score_jumps(cases, model=model)}
    assert sc["srm"].max_dp_m_s < 0.5 * sc["none"].max_dp_m_s
    assert sc["srm"].jerk_m_s3 < 0.5 * sc["none"].jerk_m_s3
    assert sc["srm"].bone_error_m <= sc["blend"].bone_error_m + 1e-4


def test_afoa_repairs_an_injected_jump_and_leaves_the_rest():
    x = np.concatenate(_held_out_library()[:2])[:200].astype(np.float32)
    y = x.copy()
    y[100:] += np.float32(0.08)  # every joint jumps 8 cm on all axes at frame 100
    res = S.afoa(y, fps=50.0)
    assert 100 in res.abnormal.tolist()
    k1, k2 = next(r for r in res.regions if r[0] < 100 < r[1])
    assert (k1, k2) == (94, 106) or (k2 - k1) > 12
    fixed = res.positions_m
    assert (S.pose_difference(fixed[k1 - 1:k2 + 2]) * 50.0).max() < S.DEFAULT_THRESHOLD_M_S
    untouched = np.ones(200, bool)
    for a, b in res.regions:
        untouched[a + 1:b] = False
    assert np.array_equal(fixed[untouched], y[untouched])


@pytest.mark.parametrize("fps", [25.0, 100.0])
def test_refine_region_at_other_frame_rates(fps):
    from robodance.choreography.train_srm import resample

    x = resample(np.concatenate(_held_out_library()[:2]), 50.0, fps)[: int(4 * fps)]
    k1, k2 = int(1.5 * fps), int(1.5 * fps) + 2 * int(round(0.125 * fps))
    new = S.refine_region(x, k1, k2, fps=fps, model=S.load_model())
    assert new.shape == (k2 - k1 - 1, N_JOINTS, 3)
    truth = x[k1 + 1:k2]
    assert np.linalg.norm(new - truth, axis=-1).mean() < 0.05


def test_import_robodance_does_not_import_torch():
    code = ("import sys, robodance, robodance.choreography, robodance.choreography.srm, "
            "robodance.choreography.seams; assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_missing_weights_is_a_clear_error(monkeypatch):
    from robodance.errors import MotionError

    S.load_model.cache_clear()
    monkeypatch.setattr(S, "model_path", lambda: None)
    try:
        with pytest.raises(MotionError, match="train_srm"):
            S.load_model()
    finally:
        S.load_model.cache_clear()
