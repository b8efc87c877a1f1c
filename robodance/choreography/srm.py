"""Abnormal frame optimisation (AFOA) with a spatial refinement model (SRM): seed 000 §3.2.

Seed 000 (Wang et al., Sensors 2024, 24, 588) joins retrieved pose segments and then
repairs the joins in two steps:

1. **Detect abnormal frames** (§3.2.1) by the pose difference of adjacent frames, eq. 3::

       dP(f1, f2) = sum_i (|x_f1^i - x_f2^i| + |y_f1^i - y_f2^i|)

   over the keypoints. Here the keypoints are the 19 joints of the canonical skeleton in
   3-D, so the sum runs over x, y and z, in metres (:func:`pose_difference`). A frame n is
   abnormal when dP(n-1, n) exceeds a threshold. The paper's threshold (10 px, §3.2.1) is
   "just above what normal back-to-back frames move" in its 2-D data; it has no meaning in
   metres, so we keep the *rule* and re-derive the number: the threshold is a speed,
   ``dP * fps`` in m/s (rate independent for smooth motion, while a jump does not shrink
   with the frame rate), set just above the largest adjacent-frame dP of any built-in move
   at the fastest time warp the choreographer allows (:data:`DEFAULT_THRESHOLD_M_S`).
2. **Keyframes and refinement** (§3.2.1-3.2.2): for an abnormal frame n the keyframes are
   k1 = n - m and k2 = n + m, both required to be non-abnormal (the region grows until
   they are; nearby abnormal frames share one region). The paper sets m = 3 at 24 fps
   (5 new frames); we keep its duration, m = round(0.125 s * fps) (:data:`HALF_WINDOW_S`).
   The SRM regenerates the frames strictly between k1 and k2 from the history before k1
   and the keyframe k2, and they replace the original frames.

The SRM (§3.2.2, after Pan et al., "Diverse dance synthesis via keyframes with transformer
controllers", CGF 2021) is autoregressive: encoders for the state (root-relative pose and
root height), the velocity (with the velocity factor f of the next frame: the "velocity
controller" input) and the target (offset of the current pose to keyframe k2, the velocity
at k2 and the time to arrival: the "target controller"), an LSTM that first embeds the
history frames and then predicts one frame per step, a root decoder (root displacement) and
a state decoder (root-relative pose correction). Differences from the paper: one LSTM
serves both as history embedding and predictor, and the controllers are MLP encoders, not
transformers (the gaps are 5-25 frames); the decoders correct a cubic Hermite curve between
the keyframes (positions and velocities at k1 and k2, :func:`hermite_prior`), the correction
windowed by sin(pi s) so it vanishes at both keyframes (a from-scratch decoder trained as
briefly lost to linear interpolation, see models/srm.md); the predicted pose is put back on
the keyframes' bone lengths (bone directions from the prediction, lengths from the
keyframes), so the model cannot stretch limbs. Losses (eqs. 4-8) and training: :mod:`.train_srm`.

Everything runs in a local frame: origin under the pelvis at k1, +X the facing at k1
(from the hips), Z up, so the model does not depend on where the dancer stands or faces.
Inference is plain numpy from ``models/srm.npz`` (no torch at run time).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from robodance.errors import MotionError
from robodance.motion.skeleton import JOINT_INDEX, N_JOINTS, PARENTS

log = logging.getLogger(__name__)

MODEL_FILE = "srm.npz"
#: Frame rate the SRM works at; other rates are resampled around each region.
MODEL_FPS = 50.0
#: Half of the keyframe window, seconds: seed 000's m = 3 frames at 24 fps.
HALF_WINDOW_S = 0.125
#: Abnormal-frame threshold on dP * fps (eq. 3 as a speed), m/s: just above the largest
#: adjacent-frame dP * fps of the built-in move library played at 1.5x (40.9 m/s).
DEFAULT_THRESHOLD_M_S = 45.0
#: History frames the LSTM embeds before k1 (plus one more for the first velocity).
HISTORY = 4
#: Largest gap (frames at MODEL_FPS) the model is trained for; longer regions are split
#: into a fallback smoothstep (logged) - they do not happen at the default window.
MAX_GAP = 30
#: Scale of velocities fed to the network (m/s -> ~unit range).
VEL_SCALE = 0.25
#: Scale of the decoders' per-frame displacement outputs (network unit -> metres).
OUT_SCALE = 0.05

PELVIS = JOINT_INDEX["pelvis"]
L_HIP = JOINT_INDEX["l_hip"]
R_HIP = JOINT_INDEX["r_hip"]


def _ancestors() -> np.ndarray:
    """(J, J) float32 A with A[j, k] = 1 when bone k (joint k >= 1) lies on the chain root -> j."""
    a = np.zeros((N_JOINTS, N_JOINTS), dtype=np.float32)
    for j in range(1, N_JOINTS):
        k = j
        while k > 0:
            a[j, k] = 1.0
            k = PARENTS[k]
    return a


ANCESTORS = _ancestors()
PARENT_INDEX = np.asarray([max(p, 0) for p in PARENTS], dtype=np.int64)


# ----------------------------------------------------------------------------- detection


def pose_difference(positions_m: np.ndarray) -> np.ndarray:
    """Seed 000 eq. 3 between every pair of adjacent frames.

    positions_m: (T, J, 3) metres. Returns (T-1,) float64: entry n-1 is
    dP(frame n-1, frame n) = sum over joints and axes of |difference|, metres.
    """
    x = np.asarray(positions_m, dtype=np.float64)
    if x.shape[0] < 2:
        return np.zeros(0)
    return np.abs(np.diff(x, axis=0)).sum(axis=(1, 2))


def abnormal_frames(positions_m: np.ndarray, *, fps: float, threshold_m_s: float = DEFAULT_THRESHOLD_M_S) -> np.ndarray:
    """(K,) int64 indices n of the abnormal frames: dP(n-1, n) * fps > threshold_m_s (eq. 3)."""
    d = pose_difference(positions_m) * float(fps)
    return np.flatnonzero(d > threshold_m_s).astype(np.int64) + 1


def keyframe_regions(abnormal: np.ndarray, *, n_frames: int, m: int, min_spacing: int = HISTORY + 2) -> list[tuple[int, int]]:
    """Keyframe pairs (k1, k2) of seed 000 §3.2.1 for the abnormal frames ``abnormal`` (sorted).

    For frame n: k1 = n - m, k2 = n + m; a keyframe that is itself abnormal moves outwards
    until it is not; regions that overlap or leave fewer than ``min_spacing`` frames
    between them (the next region's history) merge. k1 >= 0 and k2 <= n_frames - 1; a
    region that would need a keyframe outside the sequence is clipped to it.
    """
    ab = {int(n) for n in abnormal}
    regions: list[list[int]] = []
    for n in sorted(ab):
        k1, k2 = n - m, n + m
        while k1 > 0 and k1 in ab:
            k1 -= 1
        while k2 < n_frames - 1 and k2 in ab:
            k2 += 1
        k1, k2 = max(k1, 0), min(k2, n_frames - 1)
        if regions and k1 - regions[-1][1] < min_spacing:
            regions[-1][1] = max(regions[-1][1], k2)
        else:
            regions.append([k1, k2])
    return [(a, b) for a, b in regions if b - a >= 2]


# ----------------------------------------------------------------------------- local frame


def facing_frame(pose_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(origin (3,), R (3, 3)) of the local frame of one pose (J, 3) metres.

    Origin: the pelvis projected on z = 0. R: world -> local rotation about Z that turns the
    facing (forward = left x up, left = l_hip - r_hip in the ground plane) to +X.
    """
    p = np.asarray(pose_m, dtype=np.float64)
    left = p[L_HIP] - p[R_HIP]
    left[2] = 0.0
    n = np.linalg.norm(left)
    if n < 1e-6:
        fwd = np.array([1.0, 0.0, 0.0])
    else:
        left /= n
        fwd = np.array([left[1], -left[0], 0.0])
    side = np.array([-fwd[1], fwd[0], 0.0])
    rot = np.stack([fwd, side, [0.0, 0.0, 1.0]])
    origin = np.array([p[PELVIS, 0], p[PELVIS, 1], 0.0])
    return origin, rot


def to_local(x_m: np.ndarray, origin: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(..., 3) world -> local."""
    return (np.asarray(x_m, dtype=np.float64) - origin) @ rot.T


def to_world(x_m: np.ndarray, origin: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """(..., 3) local -> world."""
    return np.asarray(x_m, dtype=np.float64) @ rot + origin


def bone_lengths(pose_m: np.ndarray) -> np.ndarray:
    """(..., J) bone length of every joint to its parent (0 for the root), metres."""
    p = np.asarray(pose_m)
    return np.linalg.norm(p - p[..., PARENT_INDEX, :], axis=-1)


def velocity_factor(prev_m: np.ndarray, cur_m: np.ndarray, *, fps: float) -> np.ndarray:
    """(...,) mean joint speed between two poses (..., J, 3), m/s (Pan et al.'s velocity factor f_t)."""
    return np.linalg.norm(np.asarray(cur_m) - np.asarray(prev_m), axis=-1).mean(axis=-1) * fps


# ----------------------------------------------------------------------------- the model


def _elu(x: np.ndarray) -> np.ndarray:
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0.0)))


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(x, -30.0, 30.0)))


def step_features(p_t: np.ndarray, p_prev: np.ndarray, target: np.ndarray, target_vel: np.ndarray,
                  f_next: np.ndarray, tau: np.ndarray, prior_next: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Encoder inputs of one step (numpy; :mod:`.train_srm` mirrors it in torch).

    p_t, p_prev, target: (B, J, 3) local metres (current, previous frame, keyframe k2);
    target_vel: (B, J, 3) m/s at k2; f_next: (B,) velocity factor wanted at t+1, m/s;
    tau: (B,) frames from t to k2; prior_next: (B, J, 3) the Hermite prior's pose at t+1.
    Returns state (B, 3J-2), velocity (B, 3J+1) and target (B, 9J+2) inputs, float32.
    """
    b = p_t.shape[0]
    q = (p_t[:, 1:] - p_t[:, :1]).reshape(b, -1)
    state = np.concatenate([q, p_t[:, 0, 2:3]], axis=1)
    vel = np.concatenate([((p_t - p_prev) * MODEL_FPS * VEL_SCALE).reshape(b, -1), (f_next * VEL_SCALE)[:, None]], axis=1)
    qk = (target[:, 1:] - target[:, :1]).reshape(b, -1)
    tgt = np.concatenate([qk - q, target[:, 0] - p_t[:, 0], (target_vel * VEL_SCALE).reshape(b, -1),
                          (tau / MAX_GAP)[:, None], (1.0 / np.maximum(tau, 1.0))[:, None],
                          (prior_next - p_t).reshape(b, -1)], axis=1)
    return state.astype(np.float32), vel.astype(np.float32), tgt.astype(np.float32)


def hermite_prior(k1_m: np.ndarray, v1_m: np.ndarray, k2_m: np.ndarray, v2_m: np.ndarray, n_gap: int) -> np.ndarray:
    """(B, n_gap, J, 3) cubic Hermite curve of every joint from pose k1 (velocity v1) to k2 (v2).

    k1_m, k2_m: (B, J, 3) metres; v1_m, v2_m: (B, J, 3) displacement per frame (metres per
    frame) at k1 and k2; frame g of the gap sits at s = (g + 1) / (n_gap + 1).
    """
    n = n_gap + 1
    s = (np.arange(1, n) / n)[None, :, None, None]
    h00, h10 = 2 * s ** 3 - 3 * s ** 2 + 1, s ** 3 - 2 * s ** 2 + s
    h01, h11 = -2 * s ** 3 + 3 * s ** 2, s ** 3 - s ** 2
    return (h00 * k1_m[:, None] + h10 * n * v1_m[:, None] + h01 * k2_m[:, None] + h11 * n * v2_m[:, None])


def prior_window(n_gap: int) -> np.ndarray:
    """(n_gap,) sin(pi s), s = (g + 1) / (n_gap + 1): the correction vanishes at both keyframes."""
    return np.sin(np.pi * np.arange(1, n_gap + 1) / (n_gap + 1))


def project_bones(raw_m: np.ndarray, lengths_m: np.ndarray) -> np.ndarray:
    """(B, J, 3): the pose rebuilt from the root of ``raw_m`` along its bone directions with
    ``lengths_m`` (B, J) bone lengths (parent-first chains, :data:`ANCESTORS`)."""
    bones = raw_m - raw_m[:, PARENT_INDEX]
    n = np.linalg.norm(bones, axis=-1, keepdims=True)
    unit = bones / np.maximum(n, 1e-6)
    vec = unit * lengths_m[..., None]
    vec[:, 0] = 0.0
    return raw_m[:, :1] + np.einsum("jk,bkc->bjc", ANCESTORS, vec)


@dataclass(frozen=True, eq=False)
class SRM:
    """Numpy weights of the spatial refinement model. ``params`` maps torch names to float32 arrays."""

    params: dict
    meta: dict = field(default_factory=dict)

    def _lin(self, name: str, x: np.ndarray) -> np.ndarray:
        return x @ self.params[f"{name}.weight"].T + self.params[f"{name}.bias"]

    def _step(self, state, vel, tgt, h, c):
        p = self.params
        x = np.concatenate([_elu(self._lin("enc_state", state)), _elu(self._lin("enc_vel", vel)),
                            _elu(self._lin("enc_target", tgt))], axis=1)
        g = x @ p["lstm.weight_ih"].T + p["lstm.bias_ih"] + h @ p["lstm.weight_hh"].T + p["lstm.bias_hh"]
        i, f, gg, o = np.split(g, 4, axis=1)
        c = _sigmoid(f) * c + _sigmoid(i) * np.tanh(gg)
        h = _sigmoid(o) * np.tanh(c)
        return h, c

    def infill(self, history_m: np.ndarray, target_m: np.ndarray, *, n_gap: int,
               velocity_factor_m_s: np.ndarray | None = None) -> np.ndarray:
        """Regenerate ``n_gap`` frames between keyframes, at :data:`MODEL_FPS`.

        history_m: (B, HISTORY + 1, J, 3) local metres, the frames k1-HISTORY .. k1 (last = k1).
        target_m: (B, 2, J, 3) local metres, frames k2 and k2 + 1.
        velocity_factor_m_s: (B, n_gap) wanted velocity factor of each new frame (default:
        linear from the one at k1 to the one at k2). Returns (B, n_gap, J, 3) float64 local metres.
        """
        hist = np.asarray(history_m, dtype=np.float64)
        tg = np.asarray(target_m, dtype=np.float64)
        b = hist.shape[0]
        k1, k2 = hist[:, -1], tg[:, 0]
        tvel = (tg[:, 1] - tg[:, 0]) * MODEL_FPS
        prior = hermite_prior(k1, hist[:, -1] - hist[:, -2], k2, tg[:, 1] - tg[:, 0], n_gap)
        window = prior_window(n_gap)
        if velocity_factor_m_s is None:
            f1 = velocity_factor(hist[:, -2], hist[:, -1], fps=MODEL_FPS)
            f2 = velocity_factor(tg[:, 0], tg[:, 1], fps=MODEL_FPS)
            w = np.arange(1, n_gap + 1) / (n_gap + 1)
            velocity_factor_m_s = f1[:, None] * (1 - w) + f2[:, None] * w
        vf = np.asarray(velocity_factor_m_s, dtype=np.float64)
        lengths = 0.5 * (bone_lengths(k1) + bone_lengths(k2))
        hdim = self.params["lstm.weight_hh"].shape[1]
        h = np.zeros((b, hdim), dtype=np.float32)
        c = np.zeros((b, hdim), dtype=np.float32)
        hn = hist.shape[1] - 1
        # history: teacher-forced, frames k1-HISTORY+1 .. k1-1 (their outputs are not used)
        for i in range(1, hn):
            tau = np.full(b, float(hn - i + n_gap + 1))
            vf_next = velocity_factor(hist[:, i], hist[:, i + 1], fps=MODEL_FPS)
            s, v, t = step_features(hist[:, i], hist[:, i - 1], k2, tvel, vf_next, tau, hist[:, i + 1])
            h, c = self._step(s, v, t, h, c)
        cur, prev = hist[:, -1], hist[:, -2]
        out = np.empty((b, n_gap) + hist.shape[2:])
        for g in range(n_gap):
            tau = np.full(b, float(n_gap + 1 - g))
            s, v, t = step_features(cur, prev, k2, tvel, vf[:, g], tau, prior[:, g])
            h, c = self._step(s, v, t, h, c)
            dr = self._lin("dec_root", h) * OUT_SCALE
            dq = self._lin("dec_state", h).reshape(b, -1, 3) * OUT_SCALE
            corr = dr[:, None, :] + np.concatenate([np.zeros((b, 1, 3)), dq], axis=1)
            raw = prior[:, g] + window[g] * corr
            nxt = project_bones(raw, lengths)
            prev, cur = cur, nxt
            out[:, g] = nxt
        return out


def model_path() -> Path | None:
    """Path of the shipped weights, or None when the models/ folder or the file is absent."""
    from robodance.paths import model_file

    return model_file(MODEL_FILE)


def load_npz(path: str | Path) -> SRM:
    """Load weights exported by :func:`robodance.choreography.train_srm.export`."""
    with np.load(str(path), allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        params = {k: z[k].astype(np.float32) for k in z.files if k != "meta"}
    return SRM(params=params, meta=meta)


@lru_cache(maxsize=1)
def load_model() -> SRM:
    """The shipped SRM (cached). Raises MotionError when its weights are missing or unreadable."""
    p = model_path()
    if p is None:
        raise MotionError(f"the spatial refinement model ({MODEL_FILE}) is not installed; retrain it with "
                          "'python -m robodance.choreography.train_srm --out models/srm.npz' or use seam 'blend'")
    try:
        return load_npz(p)
    except Exception as err:
        raise MotionError(f"could not load the spatial refinement model {p} ({err}); "
                          "retrain it (python -m robodance.choreography.train_srm) or use seam 'blend'") from None


# ----------------------------------------------------------------------------- AFOA


@dataclass(frozen=True)
class AfoaResult:
    """positions_m: (T, J, 3) float32 repaired dance; regions: (k1, k2) pairs replaced
    (frames strictly between them are new); abnormal: (K,) frames detected by eq. 3."""

    positions_m: np.ndarray
    regions: tuple[tuple[int, int], ...]
    abnormal: np.ndarray


def _interp_frames(x: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """x (T, J, 3) at fractional frame indices idx (N,), clamped, linear."""
    idx = np.clip(idx, 0.0, x.shape[0] - 1.0)
    lo = np.floor(idx).astype(np.int64)
    hi = np.minimum(lo + 1, x.shape[0] - 1)
    w = (idx - lo)[:, None, None]
    return x[lo] * (1 - w) + x[hi] * w


def _prepare(x: np.ndarray, k1: int, k2: int, *, fps: float):
    """Local-frame model inputs of one region: (hist, tgt, origin, rot, n_gap) at MODEL_FPS."""
    r = MODEL_FPS / fps  # model frames per dance frame
    n_gap = max(1, int(round((k2 - k1) * r)) - 1)
    step = 1.0 / r
    hist = _interp_frames(x, k1 - step * np.arange(HISTORY, -1, -1))
    tgt = _interp_frames(x, np.array([k2, min(k2 + step, x.shape[0] - 1.0)]))
    if k2 + step > x.shape[0] - 1:  # no frame after k2: assume it holds still
        tgt[1] = tgt[0]
    origin, rot = facing_frame(x[k1])
    return to_local(hist, origin, rot), to_local(tgt, origin, rot), origin, rot, n_gap


def _finish(x: np.ndarray, k1: int, k2: int, new_local: np.ndarray, origin, rot) -> np.ndarray:
    """(k2 - k1 - 1, J, 3) world frames at the dance's rate from the model's (n_gap, J, 3) local ones."""
    new = to_world(new_local, origin, rot)
    n_gap = new.shape[0]
    if n_gap == k2 - k1 - 1:
        return new
    # model frame g sits at model index g + 1 of (n_gap + 1) steps across k1 .. k2
    seq = np.concatenate([x[k1][None], new, x[k2][None]])
    return _interp_frames(seq, np.arange(1, k2 - k1) * (n_gap + 1) / (k2 - k1))


def _smoothstep_fill(x: np.ndarray, k1: int, k2: int) -> np.ndarray:
    w = np.arange(1, k2 - k1) / (k2 - k1)
    w = (w * w * (3 - 2 * w))[:, None, None]
    return x[k1] * (1 - w) + x[k2] * w


def refine_regions(positions_m: np.ndarray, regions: list[tuple[int, int]], *, fps: float,
                   model: SRM) -> list[np.ndarray]:
    """New frames for every (k1, k2) region: a list of (k2 - k1 - 1, J, 3) float64 world metres.

    Each region's history before k1 and the frames k2, k2+1 are resampled to
    :data:`MODEL_FPS` (identity at 50 fps) and moved into k1's local frame; regions with
    the same gap length run through the SRM as one batch; results go back to ``fps``.
    A region longer than :data:`MAX_GAP` model frames gets a smoothstep (logged).
    """
    x = np.asarray(positions_m, dtype=np.float64)
    out: list[np.ndarray | None] = [None] * len(regions)
    groups: dict[int, list[int]] = {}
    prepared = []
    for i, (k1, k2) in enumerate(regions):
        prep = _prepare(x, k1, k2, fps=fps)
        prepared.append(prep)
        if prep[4] > MAX_GAP:
            log.warning("abnormal region of %d frames is longer than the SRM's %d; smoothstep instead",
                        prep[4], MAX_GAP)
            out[i] = _smoothstep_fill(x, k1, k2)
        else:
            groups.setdefault(prep[4], []).append(i)
    for n_gap, idx in groups.items():
        hist = np.stack([prepared[i][0] for i in idx])
        tgt = np.stack([prepared[i][1] for i in idx])
        new = model.infill(hist, tgt, n_gap=n_gap)
        for b, i in enumerate(idx):
            k1, k2 = regions[i]
            out[i] = _finish(x, k1, k2, new[b], prepared[i][2], prepared[i][3])
    return out  # type: ignore[return-value]


def refine_region(positions_m: np.ndarray, k1: int, k2: int, *, fps: float, model: SRM) -> np.ndarray:
    """(k2 - k1 - 1, J, 3) float64 new frames strictly between k1 and k2 (world metres)."""
    return refine_regions(positions_m, [(k1, k2)], fps=fps, model=model)[0]


def afoa(positions_m: np.ndarray, *, fps: float, threshold_m_s: float = DEFAULT_THRESHOLD_M_S,
         half_window_s: float = HALF_WINDOW_S, extra_frames: np.ndarray | None = None,
         model: SRM | None = None) -> AfoaResult:
    """Seed 000's abnormal frame optimisation algorithm on a whole dance.

    positions_m: (T, J, 3) metres at ``fps``. Detects abnormal frames (eq. 3 against
    ``threshold_m_s``), picks keyframes k1 = n - m, k2 = n + m with m = round(half_window_s
    * fps) >= 2, and replaces the frames between them by the SRM's (``model``; default the
    shipped one). ``extra_frames``: frames to treat as abnormal as well (e.g. every seam).
    """
    x = np.asarray(positions_m, dtype=np.float32)
    ab = abnormal_frames(x, fps=fps, threshold_m_s=threshold_m_s)
    cand = ab if extra_frames is None else np.union1d(ab, np.asarray(extra_frames, dtype=np.int64))
    cand = cand[(cand > 0) & (cand < x.shape[0])]
    m = max(2, int(round(half_window_s * fps)))
    spacing = int(np.ceil((HISTORY + 1) * fps / MODEL_FPS)) + 1  # the next region's history stays untouched
    regions = keyframe_regions(cand, n_frames=x.shape[0], m=m, min_spacing=max(spacing, HISTORY + 2))
    if not regions:
        return AfoaResult(positions_m=x, regions=(), abnormal=ab)
    net = model if model is not None else load_model()
    out = x.copy()
    # regions are disjoint and separated by at least the history, so they can run as one batch
    for (k1, k2), new in zip(regions, refine_regions(x, regions, fps=fps, model=net)):
        out[k1 + 1:k2] = new.astype(np.float32)
    log.debug("AFOA: %d abnormal frames, %d regions refined", ab.size, len(regions))
    return AfoaResult(positions_m=out, regions=tuple(regions), abnormal=ab)

