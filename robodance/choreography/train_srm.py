"""Train the spatial refinement model (seed 000 §3.2.2) and export numpy weights.

    python -m robodance.choreography.train_srm --out models/srm.npz --minutes 12

Data (redistributable only, see ../shared/data/README.md): the built-in move library
(robodance/data/moves.npz), CMU (``../shared/data/motion/cmu``: 55_01 dance, 01_01 and
01_03) and the DeepMimic clips (``../shared/data/motion/deepmimic``), through robodance's
own importers. Bandai-1 (CC BY-NC) is never read. Every clip is resampled to
:data:`robodance.choreography.srm.MODEL_FPS` at playback speeds 0.75/1/1.33 and mirrored
left-right. The held-out split (:func:`split_clips`) keeps whole clips out of training:
every fifth library move, DeepMimic dance_b/walk/punch/spinkick and the last quarter of
CMU 55_01 and of 01_03. Windows with a frame jump faster than 200 m/s (dP * fps, eq. 3:
a capture glitch in 01_03) are dropped, as seed 000 §4.1 deletes abnormal frames.

Model: :class:`robodance.choreography.srm.SRM` (its docstring); this module mirrors its
numpy forward pass in torch (:func:`rollout`, checked equal by tests/test_srm.py).

Training samples: a random window of HISTORY+1 frames, a gap of 5..24 frames and the two
frames k2, k2+1; in half of them the target side is moved by a random pose offset and the
ground truth absorbs that offset with a smoothstep over the gap (a synthetic seam jump, so
the model learns to join two different motions, which is what it does at run time).

Losses (seed 000 eqs. 4-8, weights 0.3/0.15/0.2/0.15): reconstruction of X_t = (joint
positions, root facing, velocity factor), root smoothness (position and facing), keyframe
consistency over s = 3 frames next to each keyframe, velocity-factor consistency. Adam,
learning rate 1e-3, batch 128 (seed 000 §4.1), cosine decay over a wall-clock budget.
torch is imported here only; inference is numpy (:mod:`.srm`).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from robodance.choreography import srm as S
from robodance.motion.skeleton import JOINT_INDEX, JOINT_NAMES, N_JOINTS

log = logging.getLogger(__name__)

SHARED_MOTION = Path(__file__).resolve().parents[3] / "shared" / "data" / "motion"
SPEEDS = (0.75, 1.0, 1.33)
GLITCH_M_S = 200.0
LOSS_WEIGHTS = {"rec": 0.3, "root": 0.15, "key": 0.2, "vfac": 0.15}
KEY_S = 3
HELD_OUT_MOVE_EVERY = 5
HELD_OUT_DEEPMIMIC = ("humanoid3d_dance_b", "humanoid3d_walk", "humanoid3d_punch", "humanoid3d_spinkick")
HELD_OUT_TAIL = {"cmu_55_01_dance": 0.25, "01_03": 0.25}
MIRROR = np.arange(N_JOINTS)
for _l, _r in (("l_shoulder", "r_shoulder"), ("l_elbow", "r_elbow"), ("l_wrist", "r_wrist"), ("l_hip", "r_hip"),
               ("l_knee", "r_knee"), ("l_ankle", "r_ankle"), ("l_toe", "r_toe")):
    MIRROR[JOINT_INDEX[_l]], MIRROR[JOINT_INDEX[_r]] = JOINT_INDEX[_r], JOINT_INDEX[_l]


@dataclass(frozen=True, eq=False)
class Clip:
    name: str
    source: str          # "library" | "cmu" | "deepmimic"
    positions_m: np.ndarray  # (T, J, 3) float64 at MODEL_FPS
    licence: str


def resample(x: np.ndarray, fps: float, out_fps: float) -> np.ndarray:
    """(T, J, 3) at fps -> (T', J, 3) at out_fps, linear in time over the same span."""
    t = np.arange(x.shape[0]) / fps
    to = np.arange(0.0, t[-1] + 1e-9, 1.0 / out_fps)
    flat = x.reshape(x.shape[0], -1)
    return np.stack([np.interp(to, t, flat[:, k]) for k in range(flat.shape[1])], 1).reshape((to.size,) + x.shape[1:])


def load_clips(*, shared_motion: Path = SHARED_MOTION) -> list[Clip]:
    """Every redistributable clip at MODEL_FPS (native speed). Shared data may be absent: library only."""
    from robodance.motion import load_motion
    from robodance.motion.library import load_library

    clips = [Clip(f"move:{m.name}", "library", resample(np.asarray(m.positions_m, np.float64), m.fps, S.MODEL_FPS),
                  "robodance (project)") for m in load_library()]
    files = []
    if (shared_motion / "cmu").is_dir():
        files += [(p, "cmu", "CMU mocap, free for all uses") for p in sorted((shared_motion / "cmu").iterdir())
                  if p.suffix in (".bvh", ".npz")]
    if (shared_motion / "deepmimic").is_dir():
        files += [(p, "deepmimic", "pybullet data, zlib/MIT") for p in sorted((shared_motion / "deepmimic").glob("humanoid3d_*.txt"))]
    for path, src, lic in files:
        assert "bandai" not in str(path).lower()
        seq = load_motion(path)
        clips.append(Clip(path.stem, src, resample(np.asarray(seq.positions_m, np.float64), seq.fps, S.MODEL_FPS), lic))
    return clips


def split_clips(clips: list[Clip]) -> tuple[list[Clip], list[Clip]]:
    """(train, held_out): whole clips held out, or the tail of the long CMU clips."""
    train, test = [], []
    lib_i = 0
    for c in clips:
        if c.source == "library":
            (test if lib_i % HELD_OUT_MOVE_EVERY == 0 else train).append(c)
            lib_i += 1
        elif c.name in HELD_OUT_DEEPMIMIC:
            test.append(c)
        elif c.name in HELD_OUT_TAIL:
            cut = int(c.positions_m.shape[0] * (1 - HELD_OUT_TAIL[c.name]))
            train.append(Clip(c.name + "[head]", c.source, c.positions_m[:cut], c.licence))
            test.append(Clip(c.name + "[tail]", c.source, c.positions_m[cut:], c.licence))
        else:
            train.append(c)
    return train, test


def augment(clips: list[Clip]) -> list[np.ndarray]:
    """Speed-resampled and mirrored copies of the training clips, (T, J, 3) at MODEL_FPS."""
    out = []
    for c in clips:
        for s in SPEEDS:
            x = c.positions_m if s == 1.0 else resample(c.positions_m, S.MODEL_FPS * s, S.MODEL_FPS)
            if x.shape[0] < S.HISTORY + 3 + 8:
                continue
            out.append(x)
            m = x[:, MIRROR].copy()
            m[..., 1] *= -1.0
            out.append(m)
    return out


def _clean_starts(x: np.ndarray, length: int) -> np.ndarray:
    """Window starts whose frames have no glitch (dP * fps <= GLITCH_M_S)."""
    bad = (S.pose_difference(x) * S.MODEL_FPS > GLITCH_M_S).astype(np.int64)
    if x.shape[0] < length:
        return np.zeros(0, np.int64)
    cs = np.concatenate([[0], np.cumsum(bad)])
    starts = np.arange(x.shape[0] - length + 1)
    ok = cs[starts + length - 1] - cs[starts] == 0
    return starts[ok]


def sample_batch(seqs: list[np.ndarray], rng: np.random.Generator, *, batch: int, n_gap: int,
                 jump_prob: float = 0.5) -> dict[str, np.ndarray]:
    """A training batch in the local frame of k1.

    Returns hist (B, H+1, J, 3), target (B, 2, J, 3), gt (B, G, J, 3), vf (B, G) m/s.
    """
    length = S.HISTORY + 1 + n_gap + 2
    starts = [_clean_starts(x, length) for x in seqs]
    weights = np.array([s.size for s in starts], dtype=np.float64)
    idx = rng.choice(len(seqs), size=batch, p=weights / weights.sum())
    hist, tgt, gt = [], [], []
    for i in idx:
        x = seqs[i]
        s0 = int(rng.choice(starts[i]))
        w = x[s0:s0 + length].copy()
        k1 = S.HISTORY
        origin, rot = S.facing_frame(w[k1])
        w = S.to_local(w, origin, rot)
        if rng.random() < jump_prob:
            j = rng.integers(len(seqs))
            y = seqs[j][rng.integers(seqs[j].shape[0])]
            o2, r2 = S.facing_frame(y)
            y = S.to_local(y, o2, r2)
            off = (y - w[k1 + n_gap + 1]) * rng.uniform(0.1, 0.6)
            off[:, :2] -= off[0, :2]  # the pelvis may jump in height, not across the floor
            ramp = np.arange(1, n_gap + 1) / (n_gap + 1)
            ramp = ramp * ramp * (3 - 2 * ramp)
            w[k1 + 1:k1 + 1 + n_gap] += ramp[:, None, None] * off
            w[k1 + 1 + n_gap:] += off
        hist.append(w[:k1 + 1])
        gt.append(w[k1 + 1:k1 + 1 + n_gap])
        tgt.append(w[k1 + 1 + n_gap:])
    hist, tgt, gt = np.stack(hist), np.stack(tgt), np.stack(gt)
    prev = np.concatenate([hist[:, -1:], gt[:, :-1]], axis=1)
    vf = S.velocity_factor(prev, gt, fps=S.MODEL_FPS)
    return {"hist": hist, "target": tgt, "gt": gt, "vf": vf}


# ----------------------------------------------------------------------------- torch side


def build_net(*, enc: int = 128, hidden: int = 192):
    import torch
    from torch import nn

    j = N_JOINTS

    class SRMNet(nn.Module):
        def __init__(self):
            super().__init__()
            self.enc_state = nn.Linear(3 * j - 2, enc)
            self.enc_vel = nn.Linear(3 * j + 1, enc)
            self.enc_target = nn.Linear(9 * j + 2, enc)
            self.lstm = nn.LSTMCell(3 * enc, hidden)
            self.dec_root = nn.Linear(hidden, 3)
            self.dec_state = nn.Linear(hidden, 3 * (j - 1))
            with torch.no_grad():  # start near the Hermite prior: small correction heads
                self.dec_root.weight.mul_(0.1)
                self.dec_state.weight.mul_(0.1)

    return SRMNet()


def _t_features(p_t, p_prev, target, target_vel, f_next, tau, prior_next):
    """torch mirror of :func:`robodance.choreography.srm.step_features`."""
    import torch

    b = p_t.shape[0]
    q = (p_t[:, 1:] - p_t[:, :1]).reshape(b, -1)
    state = torch.cat([q, p_t[:, 0, 2:3]], 1)
    vel = torch.cat([((p_t - p_prev) * S.MODEL_FPS * S.VEL_SCALE).reshape(b, -1), (f_next * S.VEL_SCALE)[:, None]], 1)
    qk = (target[:, 1:] - target[:, :1]).reshape(b, -1)
    tgt = torch.cat([qk - q, target[:, 0] - p_t[:, 0], (target_vel * S.VEL_SCALE).reshape(b, -1),
                     (tau / S.MAX_GAP)[:, None], (1.0 / torch.clamp(tau, min=1.0))[:, None],
                     (prior_next - p_t).reshape(b, -1)], 1)
    return state, vel, tgt


def _t_vf(prev, cur):
    return (cur - prev).norm(dim=-1).mean(-1) * S.MODEL_FPS


def rollout(net, hist, target, vf):
    """torch mirror of :meth:`robodance.choreography.srm.SRM.infill` (float32). Returns (B, G, J, 3)."""
    import torch
    import torch.nn.functional as F

    anc = torch.as_tensor(S.ANCESTORS)
    par = torch.as_tensor(S.PARENT_INDEX)
    b, n_gap = hist.shape[0], vf.shape[1]
    k1, k2 = hist[:, -1], target[:, 0]
    tvel = (target[:, 1] - target[:, 0]) * S.MODEL_FPS
    n = n_gap + 1
    sg = (torch.arange(1, n, dtype=hist.dtype) / n)[None, :, None, None]
    h00, h10 = 2 * sg ** 3 - 3 * sg ** 2 + 1, sg ** 3 - 2 * sg ** 2 + sg
    h01, h11 = -2 * sg ** 3 + 3 * sg ** 2, sg ** 3 - sg ** 2
    v1, v2 = hist[:, -1] - hist[:, -2], target[:, 1] - target[:, 0]
    prior = h00 * k1[:, None] + h10 * n * v1[:, None] + h01 * k2[:, None] + h11 * n * v2[:, None]
    window = torch.sin(math.pi * torch.arange(1, n_gap + 1, dtype=hist.dtype) / n)
    lengths = 0.5 * ((k1 - k1[:, par]).norm(dim=-1) + (k2 - k2[:, par]).norm(dim=-1))
    hdim = net.lstm.hidden_size
    h = hist.new_zeros(b, hdim)
    c = hist.new_zeros(b, hdim)

    def step(s, v, t, h, c):
        x = torch.cat([F.elu(net.enc_state(s)), F.elu(net.enc_vel(v)), F.elu(net.enc_target(t))], 1)
        return net.lstm(x, (h, c))

    hn = hist.shape[1] - 1
    for i in range(1, hn):
        tau = hist.new_full((b,), float(hn - i + n_gap + 1))
        s, v, t = _t_features(hist[:, i], hist[:, i - 1], k2, tvel, _t_vf(hist[:, i], hist[:, i + 1]), tau,
                              hist[:, i + 1])
        h, c = step(s, v, t, h, c)
    cur, prev = hist[:, -1], hist[:, -2]
    outs = []
    for g in range(n_gap):
        tau = hist.new_full((b,), float(n_gap + 1 - g))
        s, v, t = _t_features(cur, prev, k2, tvel, vf[:, g], tau, prior[:, g])
        h, c = step(s, v, t, h, c)
        dr = net.dec_root(h) * S.OUT_SCALE
        dq = net.dec_state(h).reshape(b, -1, 3) * S.OUT_SCALE
        corr = dr[:, None, :] + torch.cat([torch.zeros_like(dq[:, :1]), dq], 1)
        raw = prior[:, g] + window[g] * corr
        bones = raw - raw[:, par]
        unit = bones / bones.norm(dim=-1, keepdim=True).clamp(min=1e-6)
        vec = unit * lengths[..., None]
        vec = torch.cat([torch.zeros_like(vec[:, :1]), vec[:, 1:]], 1)
        nxt = raw[:, :1] + torch.einsum("jk,bkc->bjc", anc, vec)
        prev, cur = cur, nxt
        outs.append(nxt)
    return torch.stack(outs, 1)


def _facing(p):
    """(..., 2) unit facing in the ground plane (torch) of poses (..., J, 3), from the hips
    (forward = left x up, as :func:`robodance.choreography.srm.facing_frame`)."""
    import torch

    left = p[..., S.L_HIP, :2] - p[..., S.R_HIP, :2]
    fwd = torch.stack([left[..., 1], -left[..., 0]], -1)
    return fwd / fwd.norm(dim=-1, keepdim=True).clamp(min=1e-6)


def seed000_loss(pred, gt, hist, target, vf):
    """Seed 000 eqs. 4-8 on a batch. All (B, G, J, 3) metres; returns (total, parts dict)."""
    import torch

    k1, k2 = hist[:, -1:], target[:, :1]
    prev_p = torch.cat([k1, pred[:, :-1]], 1)
    f_pred = _t_vf(prev_p, pred)
    # eq. 4: X_t = (positions, root facing, velocity factor)
    f_gt = vf
    rec = (((pred - gt) ** 2).sum((-1, -2)) + ((_facing(pred) - _facing(gt)) ** 2).sum(-1)
           + (f_pred - f_gt) ** 2).mean()
    # eq. 5: root position and facing smoothness over t = k1+1 .. k2
    seq = torch.cat([k1, pred, k2], 1)
    root = seq[:, :, 0]
    face = _facing(seq)
    lroot = (((root[:, 1:] - root[:, :-1]) ** 2).sum(-1) + ((face[:, 1:] - face[:, :-1]) ** 2).sum(-1)).mean()
    # eq. 6: the s frames next to each keyframe stay near it
    s = min(KEY_S, pred.shape[1])
    key = (((pred[:, :s] - k1) ** 2).sum((-1, -2)).sum(1) + ((pred[:, -s:] - k2) ** 2).sum((-1, -2)).sum(1)).mean() / (2 * s)
    # eq. 7: velocity factor of the prediction vs the given one
    lv = ((f_pred - vf) ** 2).mean()
    w = LOSS_WEIGHTS
    total = w["rec"] * rec + w["root"] * lroot + w["key"] * key + w["vfac"] * lv
    return total, {k: float(v.detach()) for k, v in (("rec", rec), ("root", lroot), ("key", key), ("vfac", lv))}


def export(net, path: Path, meta: dict) -> Path:
    from robodance.fileio import atomic_write_npz

    arrays = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in net.state_dict().items()}
    arrays["meta"] = np.asarray(json.dumps(meta))
    return atomic_write_npz(path, **arrays)


def train(*, out: Path, minutes: float, seed: int = 0, batch: int = 128, lr: float = 1e-3,
          enc: int = 128, hidden: int = 192, threads: int = 1, jump_prob: float = 0.5,
          init: Path | None = None) -> dict:
    import torch

    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    clips = load_clips()
    train_c, test_c = split_clips(clips)
    seqs = augment(train_c)
    log.info("training on %d clips (%d augmented sequences, %d frames)", len(train_c), len(seqs),
             sum(s.shape[0] for s in seqs))
    net = build_net(enc=enc, hidden=hidden)
    if init is not None:  # continue from exported weights
        with np.load(str(init), allow_pickle=False) as z:
            net.load_state_dict({k: torch.as_tensor(z[k]) for k in z.files if k != "meta"})
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    budget = minutes * 60.0
    t0 = time.perf_counter()
    step, ema = 0, None
    while True:
        el = time.perf_counter() - t0
        if el > budget:
            break
        for g in opt.param_groups:
            g["lr"] = lr * 0.5 * (1 + math.cos(math.pi * min(1.0, el / budget)))
        n_gap = int(rng.integers(5, 25))
        b = sample_batch(seqs, rng, batch=batch, n_gap=n_gap, jump_prob=jump_prob)
        tb = {k: torch.as_tensor(v, dtype=torch.float32) for k, v in b.items()}
        pred = rollout(net, tb["hist"], tb["target"], tb["vf"])
        loss, parts = seed000_loss(pred, tb["gt"], tb["hist"], tb["target"], tb["vf"])
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        step += 1
        cur = float(loss.detach())
        ema = cur if ema is None else 0.98 * ema + 0.02 * cur
        if step % 200 == 0:
            log.info("step %d  %.0f s  loss %.5f  %s", step, el, ema, {k: round(v, 5) for k, v in parts.items()})
    meta = {
        "model": "SRM (seed 000 §3.2.2) autoregressive LSTM in-betweener, residual on a cubic Hermite prior",
        "prior": "hermite",
        "model_fps": S.MODEL_FPS, "history": S.HISTORY, "max_gap": S.MAX_GAP, "enc": enc, "hidden": hidden,
        "joint_names": list(JOINT_NAMES), "steps": step, "batch": batch, "lr": lr, "seed": seed,
        "minutes": minutes, "loss_weights": LOSS_WEIGHTS, "jump_prob": jump_prob,
        "init": None if init is None else str(init), "final_loss_ema": ema,
        "train_clips": [c.name for c in train_c], "held_out_clips": [c.name for c in test_c],
        "licences": sorted({c.licence for c in clips}),
    }
    export(net, out, meta)
    return meta


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Train the SRM of seed 000 §3.2.2 (CPU) and export numpy weights.")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--minutes", type=float, default=12.0, help="wall-clock training budget")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--hidden", type=int, default=192)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--jump-prob", type=float, default=0.5, help="share of samples with a synthetic seam jump")
    ap.add_argument("--init", type=Path, default=None, help="continue from these exported weights")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    meta = train(out=args.out, minutes=args.minutes, seed=args.seed, batch=args.batch, lr=args.lr,
                 hidden=args.hidden, threads=args.threads, jump_prob=args.jump_prob, init=args.init)
    print(json.dumps({k: meta[k] for k in ("steps", "final_loss_ema")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
