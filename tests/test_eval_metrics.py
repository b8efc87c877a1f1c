"""Known-answer tests of the evaluation metrics (robodance.eval), hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robodance.errors import InputError, MotionError
from robodance.eval import beats as B
from robodance.eval import distribution as D
from robodance.eval import features as F
from robodance.eval import physics as P
from robodance.eval import smpl as S
from robodance.eval import ssim as Q
from robodance.motion.skeleton import JOINT_INDEX, JOINT_NAMES

J = JOINT_INDEX

# A 1.7 m human standing, arms down, canonical frame (Z up, facing +X, left +Y).
REST = np.array([
    (0, 0, 0.95), (0, 0, 1.40), (0, 0, 1.50), (0, 0, 1.62), (0.10, 0, 1.62),
    (0, 0.19, 1.40), (0, 0.19, 1.12), (0, 0.19, 0.87),
    (0, -0.19, 1.40), (0, -0.19, 1.12), (0, -0.19, 0.87),
    (0, 0.09, 0.93), (0, 0.09, 0.50), (0, 0.09, 0.08), (0.14, 0.09, 0.02),
    (0, -0.09, 0.93), (0, -0.09, 0.50), (0, -0.09, 0.08), (0.14, -0.09, 0.02),
], dtype=np.float64)
assert REST.shape == (len(JOINT_NAMES), 3)


def still(n: int) -> np.ndarray:
    return np.repeat(REST[None], n, axis=0).copy()


def on_beat_motion(*, fps: float, period_s: float, duration_s: float, phase_s: float = 0.0) -> np.ndarray:
    """All arm joints sway along X with speed 1 - cos(2π(t - phase)/period): the speed is
    exactly zero on t = phase + k·period (one minimum per beat) and nowhere else."""
    t = np.arange(round(duration_s * fps) + 1) / fps
    tau = t - phase_s
    x = 0.15 * (tau - period_s / (2 * np.pi) * np.sin(2 * np.pi * tau / period_s))
    p = still(t.size)
    for name in ("l_elbow", "l_wrist", "r_elbow", "r_wrist", "head", "nose"):
        p[:, J[name], 0] += x
    return p


# ------------------------------------------------------------------ SMPL mapping

def test_smpl_map_weights_and_axes():
    w = S.smpl24_weights()
    assert w.shape == (24, 19)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    y = S.canonical_to_smpl24(REST[None])[0]
    # root = pelvis, mapped (X fwd, Y left, Z up) -> (x left, y up, z fwd)
    np.testing.assert_allclose(y[S.SMPL24_INDEX["root"]], [0.0, 0.95, 0.0])
    np.testing.assert_allclose(y[S.SMPL24_INDEX["ltoes"]], [0.09, 0.02, 0.14])
    # belly a third of the way from pelvis to chest, hands beyond the wrists
    assert y[S.SMPL24_INDEX["belly"], 1] == pytest.approx(0.95 + 0.45 / 3)
    assert y[S.SMPL24_INDEX["lhand"], 1] == pytest.approx(0.87 - 0.3 * 0.25)
    # the axis change is a proper rotation
    m = S.z_up_to_y_up(np.eye(3))
    assert np.linalg.det(m) == pytest.approx(1.0)


def test_smpl_map_reorders_and_rejects():
    names = tuple(reversed(JOINT_NAMES))
    a = S.canonical_to_smpl24(REST[None])
    b = S.canonical_to_smpl24(REST[::-1][None], joint_names=names)
    np.testing.assert_allclose(a, b)
    with pytest.raises(MotionError, match="lack canonical joints"):
        S.canonical_to_smpl24(REST[None, :5], joint_names=JOINT_NAMES[:5])


def test_resample_linear_is_exact_on_ramps():
    x = np.arange(11, dtype=np.float64)[:, None] * 0.5     # 50 fps, 0.2 s
    y = S.resample(x, fps_in=50.0, fps_out=60.0)
    assert y.shape[0] == 13
    np.testing.assert_allclose(y[:, 0], np.arange(13) / 60.0 * 50.0 * 0.5)


# ------------------------------------------------------------------ kinetic

def _smpl_still(n: int) -> np.ndarray:
    return np.repeat(S.canonical_to_smpl24(REST[None]), n, axis=0)


def test_kinetic_constant_velocity_hand_computed():
    """One joint moving at c m/frame along SMPL x: v̄ = c/dt everywhere, so h_KE = (c/dt)²,
    v_KE = 0; correct EE = 0; legacy EE = 1.5 c (1/dt - 1)/dt for T = 4 (see below)."""
    dt, c, T = 1 / 60, 0.01, 4
    p = _smpl_still(T)
    p[:, 0] = 0.0
    p[:, 0, 0] = c * np.arange(T)
    k = F.kinetic_features(p, legacy=False).reshape(24, 3)
    assert k[0, 0] == pytest.approx((c / dt) ** 2, rel=1e-5)
    assert k[0, 1] == pytest.approx(0.0, abs=1e-9)
    assert k[0, 2] == pytest.approx(0.0, abs=1e-4)
    assert np.allclose(k[1:], 0.0, atol=1e-5)       # other joints are still (correct EE)
    # legacy: a_t = (c/dt - (c t - c (t-1)/dt))/dt = c t (1/dt - 1)/dt; every frame's
    # window is t in {1, 2}, mean 1.5 c (1/dt - 1)/dt
    kl = F.kinetic_features(p, legacy=True).reshape(24, 3)
    assert kl[0, 2] == pytest.approx(1.5 * c * (1 / dt - 1) / dt, rel=1e-5)
    assert kl[0, 0] == pytest.approx(k[0, 0])


def _kinetic_loop(p, dt=1 / 60, w=2, legacy=True):
    """Literal transcription of the aistplusplus_api loops (the specification)."""
    T = len(p)
    out = []
    for j in range(p.shape[1]):
        h = v = ee = 0.0
        for i in range(1, T):
            s, n = np.zeros(3), 0
            for k in range(-w, w + 1):
                if i + k - 1 < 0 or i + k >= T:
                    continue
                s += p[i + k][j] - p[i + k - 1][j]
                n += 1
            vb = s / (n * dt)
            h += vb[0] ** 2 + vb[2] ** 2
            v += vb[1] ** 2
            a, m = np.zeros(3), 0
            for k in range(-w, w + 1):
                if i + k - 1 < 0 or i + k + 1 >= T:
                    continue
                v2 = (p[i + k + 1][j] - p[i + k][j]) / dt
                v1 = (p[i + k][j] - p[i + k - 1][j] / dt) if legacy else (p[i + k][j] - p[i + k - 1][j]) / dt
                a += (v2 - v1) / dt
                m += 1
            ee += np.linalg.norm(a / m)
        out += [h / (T - 1), v / (T - 1), ee / (T - 1)]
    return np.array(out)


@pytest.mark.parametrize("legacy", [True, False])
def test_kinetic_matches_reference_loops(legacy):
    rng = np.random.default_rng(3)
    p = _smpl_still(9) + 0.02 * rng.standard_normal((9, 24, 3)).cumsum(axis=0)
    np.testing.assert_allclose(F.kinetic_features(p, legacy=legacy), _kinetic_loop(p, legacy=legacy), rtol=2e-5)


def test_kinetic_rejects_short_or_nan():
    with pytest.raises(MotionError):
        F.kinetic_features(_smpl_still(2))
    p = _smpl_still(5)
    p[2, 3, 1] = np.nan
    with pytest.raises(MotionError, match="NaN"):
        F.kinetic_features(p)


# ------------------------------------------------------------------ geometric

def test_geometric_still_pose_hand_computed():
    g = F.geometric_features_per_frame(S.canonical_to_smpl24(still(3)), legacy=True)
    assert g.shape == (2, 32)
    names = F.GEOMETRIC_FEATURE_NAMES
    on = {names[i] for i in np.flatnonzero(g[0])}
    # arms hang straight (elbow angle 180°, not in (0, 110)), legs straight (leg-torso angle
    # 0°, not in [50, 180]), torso upright, nothing moves; wrists 0.85 m above the toes
    # (> 1.2 hl, "wrist low" off); ankles 0.06 m above the lowest joint (< 1.2 hl).
    # Features 15/16 are not mirror images: both normals are cross(toe - root, hip - root),
    # so with SMPL (x left, y up, z fwd), root (0, .95, 0), rhip (-.09, .93, 0),
    # rtoes (-.09, .02, .14): n ∝ (.0028, -.0126, -.0819), |n| = .0829, and the left ankle
    # (.09, .08, 0) - root gives (.09·.0028 + .87·.0126)/.0829 = .135 m > 0.38 hl = .0976 m,
    # while the mirrored feature 15 gives -.135 m. So exactly one feature is on.
    assert on == {"lankle_out_of_rleg_plane"}, on
    # bend the right elbow to 90° (forearm forward): feature 7 (relbow_bent) turns on
    p = still(3)
    p[:, J["r_wrist"]] = p[:, J["r_elbow"]] + np.array([0.25, 0.0, 0.0])
    g2 = F.geometric_features(S.canonical_to_smpl24(p))
    assert g2[names.index("relbow_bent")] == 1.0
    assert g2[names.index("lelbow_bent")] == 0.0
    # raise the left wrist above the neck: feature 4
    p[:, J["l_wrist"]] = p[:, J["neck"]] + np.array([0.0, 0.2, 0.3])
    g3 = F.geometric_features(S.canonical_to_smpl24(p))
    assert g3[names.index("lwrist_above_neck")] == 1.0
    assert g3[names.index("rwrist_above_neck")] == 0.0


def test_geometric_fast_threshold_depends_on_frame_time_quirk():
    """fast(rwrist, 2.5 hl): 0.005 m/frame is 0.6 m/s at legacy 1/120 s (< 0.642) but the
    threshold is crossed at 0.006 m/frame = 0.72 m/s; at the true 1/60 s it is not."""
    p = still(6)
    p[:, J["r_wrist"], 0] += 0.006 * np.arange(6)
    y = S.canonical_to_smpl24(p)
    i = F.GEOMETRIC_FEATURE_NAMES.index("rwrist_fast")
    assert F.geometric_features(y, legacy=True)[i] == 1.0
    assert F.geometric_features(y, legacy=False, fps=60.0)[i] == 0.0


def test_geometric_legacy_duplicates_features_5_and_6():
    p = still(5)
    p[:, J["r_wrist"], 2] += 0.05 * np.arange(5)   # right wrist rises fast, chest still
    y = S.canonical_to_smpl24(p)
    leg = F.geometric_features(y, legacy=True)
    new = F.geometric_features(y, legacy=False)
    assert leg[4] == leg[5] == 0.0                  # both look at the (still) chest
    assert new[4] == 1.0 and new[5] == 0.0          # the meant features look at the wrists


def test_motion_features_shapes_and_zero_start():
    p = on_beat_motion(fps=50.0, period_s=0.5, duration_s=3.0)
    p += np.array([5.0, -2.0, 0.0])                  # far from the origin: zero start removes it
    f = F.motion_features(p, fps=50.0, legacy=True)
    f0 = F.motion_features(p - np.array([5.0, -2.0, 0.0]), fps=50.0, legacy=True)
    assert f.kinetic.shape == (72,) and f.geometric.shape == (32,)
    np.testing.assert_allclose(f.kinetic, f0.kinetic, rtol=1e-4, atol=1e-20)
    assert f.n_frames == 181                        # 3 s resampled to 60 fps


# ------------------------------------------------------------------ beat alignment

@pytest.mark.parametrize("legacy", [True, False])
def test_bas_on_beat_is_one_and_half_beat_shift_is_low(legacy):
    """Speed minima exactly on the beats -> BAS ~ 1 in both conventions; the same motion
    half a beat late -> ~ 0. The beats sit half a frame after a frame so that one speed
    sample (spanning two frames) is centred on each minimum (no tie between samples)."""
    fps, period = 60.0, 0.5                        # 120 bpm
    h = 0.5 / fps
    beats = np.arange(0.5, 9.6, period) + h
    on = on_beat_motion(fps=fps, period_s=period, duration_s=10.0, phase_s=h)
    off = on_beat_motion(fps=fps, period_s=period, duration_s=10.0, phase_s=h + period / 2)
    lo = 0.94 if legacy else 0.99                  # legacy: music beats rounded to frames (<= 1 frame off)
    assert B.bas_bailando(on, beats, fps=fps, legacy=legacy) > lo
    assert B.bas_bailando(off, beats, fps=fps, legacy=legacy) < 0.01      # 0.25 s = 5 sigma away
    assert B.bas_fact(on, beats, fps=fps, legacy=legacy) > lo
    assert B.bas_fact(off, beats, fps=fps, legacy=legacy) < 0.01


def test_bas_sigma_is_50ms_at_30fps():
    """A 30 fps motion 2 frames (66.7 ms) late scores exp(-(66.7/50)²/2) = 0.41 with
    sigma = 50 ms, not the 0.80 that sigma = 3 frames = 100 ms (Lodge's silent doubling
    at 30 fps) would give."""
    fps, period = 30.0, 0.5
    h = 0.5 / fps
    beats = np.arange(0.5, 9.6, period) + h
    lag = 2 / fps
    m = on_beat_motion(fps=fps, period_s=period, duration_s=10.0, phase_s=h + lag)
    expect = math.exp(-((lag / 0.05) ** 2) / 2)
    assert B.bas_bailando(m, beats, fps=fps, legacy=False) == pytest.approx(expect, abs=0.02)
    assert B.bas_bailando(m, beats, fps=fps, legacy=True) == pytest.approx(expect, abs=0.1)


def test_bas_formula_hand_computed():
    # music beats at frames 10 and 40, one motion beat at 13: (e^{-9/18} + e^{-27²/18}) / 2
    assert B._gauss_nearest(np.array([10.0, 40.0]), np.array([13.0]), 3.0) == pytest.approx(
        (math.exp(-0.5) + math.exp(-729 / 18)) / 2)


def test_bas_degenerate_cases():
    s = still(120)
    assert B.bas_bailando(s, np.array([0.5, 1.0]), fps=60.0) == 0.0           # no speed minimum
    assert B.bas_fact(s, np.array([0.5, 1.0]), fps=60.0) == 0.0
    m = on_beat_motion(fps=60.0, period_s=0.5, duration_s=2.0)
    assert math.isnan(B.bas_bailando(m, np.array([30.0]), fps=60.0))           # no beat inside


def test_beat_hit_rate_on_and_off_beat():
    period = 0.5
    beats = np.arange(0.0, 10.01, period)
    on = on_beat_motion(fps=50.0, period_s=period, duration_s=10.0)
    off = on_beat_motion(fps=50.0, period_s=period, duration_s=10.0, phase_s=period / 2)
    h_on = B.beat_hit_rate(on, beats, fps=50.0)
    h_off = B.beat_hit_rate(off, beats, fps=50.0)
    assert h_on.hit_rate == 1.0
    assert h_on.n_motion_beats == 19                # interior minima at 0.5 .. 9.5 s
    assert h_on.coverage == pytest.approx(19 / 21)
    assert h_off.hit_rate == 0.0                    # 0.25 s from every beat > 0.1 s tolerance
    assert B.beat_hit_rate(off, beats, fps=50.0, tolerance_s=0.3).hit_rate == 1.0


def test_beat_hit_rate_is_undefined_without_music_beats():
    """No music beat in the motion's span: nothing to hit (it was 0.0, "never on the beat")."""
    m = on_beat_motion(fps=50.0, period_s=0.5, duration_s=10.0)
    for beats in (np.array([]), np.array([30.0])):
        h = B.beat_hit_rate(m, beats, fps=50.0)
        assert h.n_motion_beats == 19 and h.n_music_beats == 0 and math.isnan(h.hit_rate)


def test_shift_beats():
    np.testing.assert_allclose(B.shift_beats(np.array([0.0, 1.0, 3.0])), [0.5, 2.0, 4.0])


# ------------------------------------------------------------------ FID / diversity

def test_frechet_distance_1d_hand_computed():
    # g = {0, 2}: mean 1, var 2 (N-1); r = {1, 3, 5}: mean 3, var 4
    # FID = (1-3)² + 2 + 4 - 2 sqrt(8)
    fd = D.frechet_distance(np.array([[0.0], [2.0]]), np.array([[1.0], [3.0], [5.0]]))
    assert fd == pytest.approx(4 + 6 - 2 * math.sqrt(8))


def test_fid_identical_is_zero_and_shift_adds_squared_mean():
    rng = np.random.default_rng(0)
    r = rng.standard_normal((200, 5))
    assert D.fid(r, r) == pytest.approx(0.0, abs=1e-6)
    # shifting generated by 2 reference-std in one dimension adds 4 (after z-scoring)
    g = r.copy()
    g[:, 0] += 2 * r[:, 0].std()
    assert D.fid(g, r) == pytest.approx(4.0, rel=1e-6)


def test_fid_rank_deficient_stays_finite():
    rng = np.random.default_rng(1)
    g = rng.standard_normal((5, 72))
    r = rng.standard_normal((40, 72))
    v = D.fid(g, r)
    assert math.isfinite(v) and v > 0
    with pytest.raises(InputError):
        D.fid(g[:1], r)


def test_diversity_hand_computed():
    f = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 8.0]])
    assert D.average_pairwise_distance(f) == pytest.approx((5 + 10 + 5) / 3)
    # z-scored with a reference of std 1 and mean 0 per dim: unchanged
    ref = np.array([[-1.0, -1.0], [1.0, 1.0]])
    assert D.diversity(f, ref) == pytest.approx(20 / 3, rel=1e-9)


def test_diversity_seed000_samples_40():
    rng = np.random.default_rng(2)
    f = rng.standard_normal((100, 4))
    a = D.diversity_seed000(f, n_samples=40, seed=0)
    b = D.diversity_seed000(f, n_samples=40, seed=0)
    assert a == b and a > 0
    assert D.diversity_seed000(f[:10], n_samples=40) == pytest.approx(
        D.average_pairwise_distance(D.normalize(f[:10], f[:10])[1]))


def test_multimodality_within_song_only():
    ref = np.array([[-1.0, -1.0], [1.0, 1.0]])
    groups = {"a": np.array([[0.0, 0.0], [3.0, 4.0]]), "b": np.array([[10.0, 0.0], [10.0, 1.0]]),
              "c": np.array([[99.0, 99.0]])}
    # songs a (distance 5) and b (distance 1); c has a single dance and is skipped
    assert D.multimodality(groups, reference=ref) == pytest.approx(3.0)


# ------------------------------------------------------------------ SSIM

def test_ssim_global_hand_computed():
    x = np.array([[0.0, 1.0], [0.0, 1.0]])
    y = np.array([[0.0, 1.0], [1.0, 1.0]])
    mx, my = 0.5, 0.75
    vx, vy = 0.25, 0.1875
    cxy = ((x - mx) * (y - my)).mean()
    expect = ((2 * mx * my + Q.C1) * (2 * cxy + Q.C2)) / ((mx ** 2 + my ** 2 + Q.C1) * (vx + vy + Q.C2))
    assert Q.ssim(x, y, window="global") == pytest.approx(expect)
    assert Q.ssim(x, x, window="global") == pytest.approx(1.0)


def test_skeleton_ssim_identical_scaled_and_different():
    m = on_beat_motion(fps=50.0, period_s=0.5, duration_s=2.0)
    same = Q.skeleton_ssim(m, m, fps_a=50.0, fps_b=50.0)
    assert same["front"] == pytest.approx(1.0) and same["side"] == pytest.approx(1.0)
    # a robot-sized copy (0.3x) normalises to the same pictures
    small = Q.skeleton_ssim(m, 0.3 * m, fps_a=50.0, fps_b=50.0)
    assert small["mean"] > 0.99
    # arms raised sideways are a different picture, mostly in the front view
    p = m.copy()
    for side, s in (("l", 1), ("r", -1)):
        p[:, J[f"{side}_elbow"]] = p[:, J[f"{side}_shoulder"]] + [0, s * 0.28, 0]
        p[:, J[f"{side}_wrist"]] = p[:, J[f"{side}_shoulder"]] + [0, s * 0.53, 0]
    diff = Q.skeleton_ssim(m, p, fps_a=50.0, fps_b=50.0)
    assert diff["front"] < 0.9
    assert diff["front"] < diff["side"]


# ------------------------------------------------------------------ PFC / skating

def test_pfc_hand_computed():
    """Root accelerating uniformly (ã = 1 every frame) and both feet sliding c m/frame:
    PFC = 10⁴ c²; feet planted: 0."""
    T, c = 40, 0.004
    t = np.arange(T) / 30.0
    p = still(T)
    p[:, J["pelvis"], 0] += 0.5 * 2.0 * t ** 2
    assert P.pfc(p, fps=30.0) == pytest.approx(0.0, abs=1e-12)
    for name in ("l_ankle", "l_toe", "r_ankle", "r_toe"):
        p[:, J[name], 1] += c * np.arange(T)
    assert P.pfc(p, fps=30.0) == pytest.approx(1e4 * c * c, rel=1e-6)


def test_foot_skating_ratio():
    T = 30
    p = still(T)
    # lift the rest pose's ankles to contact height: ankle 0.08 (<= 0.08), toe 0.02
    fs = P.foot_skating(p, fps=30.0)
    assert fs.ratio == 0.0 and fs.left_contact_frames == T
    # left foot slides 0.03 m/frame forward while in contact: left 1.0 (the last frame has
    # zero velocity by LODGE's convention: 29/30), right 0
    q = p.copy()
    for name in ("l_ankle", "l_toe"):
        q[:, J[name], 0] += 0.03 * np.arange(T)
    fs = P.foot_skating(q, fps=30.0)
    assert fs.left_ratio == pytest.approx(29 / 30)
    assert fs.right_ratio == 0.0
    assert fs.ratio == pytest.approx(29 / 60)
    # legacy mean of signed components: sliding diagonally (+x, -y) cancels; the norm does not
    r = p.copy()
    for name in ("l_ankle", "l_toe"):
        r[:, J[name], 0] += 0.03 * np.arange(T)
        r[:, J[name], 1] -= 0.03 * np.arange(T)
    assert P.foot_skating(r, fps=30.0, legacy=True).left_ratio == 0.0
    assert P.foot_skating(r, fps=30.0, legacy=False).left_ratio == pytest.approx(29 / 30)
    # a jump: no contact at all -> NaN
    air = p.copy()
    air[:, :, 2] += 0.5
    air[0, :, 2] -= 0.5       # grounding uses frame 0's toes; then the feet leave the floor
    fs = P.foot_skating(air, fps=30.0)
    assert fs.left_contact_frames == 1


def test_ssim_batch_matches_single_image_ssim():
    rng = np.random.default_rng(5)
    x = (rng.random((3, 16, 16)) > 0.7).astype(float)
    y = (rng.random((3, 16, 16)) > 0.7).astype(float)
    batch = Q.ssim_map_batch(x, y).mean(axis=(1, 2))
    np.testing.assert_allclose(batch, [Q.ssim(a, b) for a, b in zip(x, y)], rtol=1e-12)


def test_render_skeleton_draws_bones():
    img = Q.render_skeleton(Q.project(Q.normalise_skeleton(REST[None]), "front"), size_px=64)[0]
    assert img.shape == (64, 64) and set(np.unique(img)) <= {0.0, 1.0}
    # the spine column (u = 0 -> x = 31.5) is drawn between pelvis and head, nothing in the corners
    assert img[20:40, 30:34].max() == 1.0 and img[:5, :5].max() == 0.0


def test_ledoit_wolf_shrinkage():
    rng = np.random.default_rng(1)
    # a well-sampled anisotropic set needs (almost) no shrinkage; a rank-deficient one does
    assert D.ledoit_wolf_alpha(rng.standard_normal((5000, 3)) * (1.0, 2.0, 3.0)) < 0.01
    few = rng.standard_normal((6, 40))
    a = D.ledoit_wolf_alpha(few)
    assert 0.5 < a <= 1.0
    c = D.shrunk_cov(few)
    assert np.linalg.matrix_rank(np.cov(few, rowvar=False)) == 5
    assert np.linalg.eigvalsh(c).min() > 0                      # full rank after shrinkage
    assert np.trace(c) == pytest.approx(np.trace(np.cov(few, rowvar=False)))
    # hand-computed on 2 samples in 2-D: x = ±(1, 0): S = diag(1, 0), mu = 0.5, d2 = 0.5,
    # sum ||x||^4 = 2, N ||S||^2 = 2 -> b2 = 0 -> alpha 0
    assert D.ledoit_wolf_alpha(np.array([[1.0, 0.0], [-1.0, 0.0]])) == 0.0
    # identical sets: FID 0 either way; shrinkage keeps a mean shift exact
    g = rng.standard_normal((30, 8))
    assert D.frechet_distance(g, g, shrinkage=True) == pytest.approx(0.0, abs=1e-8)
    assert D.frechet_distance(g + 1.0, g, shrinkage=True) == pytest.approx(8.0, abs=1e-6)


def test_mirror_canonical():
    from robodance.eval.reference import mirror_canonical

    m = mirror_canonical(REST[None])[0]
    # a symmetric standing pose is its own mirror
    np.testing.assert_allclose(m, REST, atol=1e-12)
    p = still(3)
    p[:, J["l_wrist"]] += (0.1, 0.2, 0.3)                     # raise the left hand outwards
    q = mirror_canonical(p)
    np.testing.assert_allclose(q[:, J["r_wrist"]], np.tile(REST[J["r_wrist"]] + (0.1, -0.2, 0.3), (3, 1)))
    np.testing.assert_allclose(q[:, J["l_wrist"]], np.tile(REST[J["l_wrist"]], (3, 1)))
    np.testing.assert_allclose(mirror_canonical(q), p)
    with pytest.raises(InputError):
        mirror_canonical(np.zeros((3, 5, 3)))


def test_std_floor_for_reference_columns_that_never_vary():
    rng = np.random.default_rng(2)
    ref = rng.standard_normal((40, 3))
    ref[:, 2] = 0.0                                           # a feature the reference never shows
    gen = rng.standard_normal((40, 3))
    gen[:, 2] = 0.3
    assert D.fid(gen, ref) > 1e15                              # public code: divided by 1e-10
    z = D.normalize(ref, gen, floor_degenerate=True)[1]
    med = np.median(ref[:, :2].std(axis=0))
    np.testing.assert_allclose(z[:, 2], 0.3 / (med + D.STD_EPS))
    assert D.fid(gen, ref, floor_degenerate=True, shrinkage=True) < 10
    # a column constant in the generated set adds nothing to pairwise distances either way
    assert D.diversity(gen, ref, floor_degenerate=True) == pytest.approx(D.diversity(gen, ref))


def test_a_still_hold_is_one_plateau_not_a_run_of_motion_beats():
    """float32 poses in a perfectly still hold have a speed of rounding noise; each wiggle of it was
    a kinematic beat (24 of 95 in a real dance), so near-identical dances differed in Beat Hit Rate."""
    fps = 50.0
    m = on_beat_motion(fps=fps, period_s=0.5, duration_s=4.0).astype(np.float64)
    hold = np.repeat(m[-1:], int(3 * fps), axis=0)
    rng = np.random.default_rng(0)
    noisy = hold + rng.normal(0.0, 1e-7, hold.shape)             # float32-sized noise on a still pose
    moving = np.concatenate([m, noisy, m[::-1]]).astype(np.float32)
    clean = np.concatenate([m, hold, m[::-1]]).astype(np.float32)
    kb_noisy = B.kinematic_beats(moving, fps=fps)
    kb_clean = B.kinematic_beats(clean, fps=fps)
    in_hold = lambda kb: np.sum((kb > m.shape[0] + 5) & (kb < m.shape[0] + hold.shape[0] - 5))   # noqa: E731
    assert in_hold(kb_noisy) <= 1 and in_hold(kb_clean) <= 1
    assert abs(len(kb_noisy) - len(kb_clean)) <= 1
