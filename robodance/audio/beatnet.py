"""Learned beat and downbeat activations: a small temporal convolutional network (TCN).

The network maps the analysis log-mel spectrogram (:func:`robodance.audio.analysis.log_mel_spectrogram`,
43.07 frames/s) to two per-frame probabilities, "a beat is in this frame" and
"a downbeat is in this frame". Its architecture follows the TCN beat tracker of
S. Böck and M. Davies, "Deconstruct, analyse, reconstruct: how to improve tempo,
beat, and downbeat estimation", ISMIR 2020 (a frame-wise front end, a stack of
non-causal dilated convolutions with residual connections, sigmoid outputs):

    x (2*N_MELS, F) -> conv k3 -> ELU -> conv k3 -> ELU
      -> for d in DILATIONS: x = x + W1x1 . ELU(conv_k3_dilated_d(x))
      -> conv 1x1 -> (2, F) logits -> sigmoid

Inference is plain numpy (no torch at analysis time): the weights ship as
``models/beatnet.npz`` with a model card ``models/beatnet.md``; training
(:mod:`robodance.audio.train_beatnet`, torch on CPU) exports them. When the weights
are missing :func:`load_model` returns None and the analysis uses the DSP onset
envelope instead.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

MODEL_FILE = "beatnet.npz"
#: Scale of the positive log-mel difference channel (dB per frame -> ~0..2).
FLUX_SCALE_DB = 10.0


def net_input(mel_db: np.ndarray, *, top_db: float = 80.0) -> np.ndarray:
    """Network input from a log-mel spectrogram.

    mel_db: (n_mels, F) float dB, floored ``top_db`` below its maximum.
    Returns (2 * n_mels, F) float32: the spectrogram scaled to 0..1 and its
    half-wave rectified frame difference (spectral flux per band) / FLUX_SCALE_DB,
    clipped to 0..3.
    """
    m = np.asarray(mel_db, dtype=np.float64)
    level = (m - m.max()) / top_db + 1.0
    flux = np.maximum(np.diff(m, axis=1, prepend=m[:, :1]), 0.0) / FLUX_SCALE_DB
    return np.concatenate([level, np.minimum(flux, 3.0)], axis=0).astype(np.float32)


@dataclass(frozen=True, eq=False)
class BeatNet:
    """Numpy weights of the TCN. ``params`` maps names to float32 arrays (conv weights (out, in, k))."""

    params: dict
    dilations: tuple[int, ...]
    meta: dict

    def activations(self, x: np.ndarray) -> np.ndarray:
        """(2, F) float32 sigmoid beat (row 0) and downbeat (row 1) activations of ``net_input`` x."""
        p = self.params
        h = _elu(_conv(x, p["front0.weight"], p["front0.bias"], 1))
        h = _elu(_conv(h, p["front1.weight"], p["front1.bias"], 1))
        for i, d in enumerate(self.dilations):
            r = _elu(_conv(h, p[f"blocks.{i}.dil.weight"], p[f"blocks.{i}.dil.bias"], d))
            h = h + _conv(r, p[f"blocks.{i}.mix.weight"], p[f"blocks.{i}.mix.bias"], 1)
        logits = _conv(h, p["out.weight"], p["out.bias"], 1)
        return (1.0 / (1.0 + np.exp(-np.clip(logits, -30, 30)))).astype(np.float32)


def _elu(x: np.ndarray) -> np.ndarray:
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0.0)))


def _conv(x: np.ndarray, w: np.ndarray, b: np.ndarray, dilation: int) -> np.ndarray:
    """Non-causal 1-D convolution with 'same' zero padding, as torch.nn.Conv1d(padding=d*(k-1)//2).

    x: (C_in, F); w: (C_out, C_in, k) with k odd; b: (C_out,). Returns (C_out, F) float32.
    """
    c_out, _, k = w.shape
    f = x.shape[1]
    if k == 1:
        return (w[:, :, 0] @ x + b[:, None]).astype(np.float32)
    pad = dilation * (k - 1) // 2
    xp = np.pad(x, ((0, 0), (pad, pad)))
    out = np.broadcast_to(b[:, None], (c_out, f)).astype(np.float32).copy()
    for j in range(k):
        out += w[:, :, j] @ xp[:, j * dilation:j * dilation + f]
    return out


def model_path() -> Path | None:
    """Path of the shipped weights, or None when the models/ folder or the file is absent."""
    from robodance.paths import model_file

    return model_file(MODEL_FILE)


@dataclass(frozen=True, eq=False)
class BeatNetEnsemble:
    """Several :class:`BeatNet` members whose activations are averaged (an ensemble of independently
    trained networks: their errors are partly independent, so the mean activation is more reliable)."""

    members: tuple[BeatNet, ...]
    meta: dict

    def activations(self, x: np.ndarray) -> np.ndarray:
        """(2, F) float32 mean of the members' activations of ``net_input`` x."""
        acc = self.members[0].activations(x).astype(np.float64)
        for m in self.members[1:]:
            acc += m.activations(x)
        return (acc / len(self.members)).astype(np.float32)


def load_npz(path: str | Path) -> BeatNet | BeatNetEnsemble:
    """Load weights exported by :func:`robodance.audio.train_beatnet.export` (one network) or by
    :func:`robodance.audio.train_beatnet.export_ensemble` (parameters prefixed ``m{i}/``, meta["members"])."""
    with np.load(str(path), allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        params = {k: z[k].astype(np.float32) for k in z.files if k != "meta"}
    if "members" in meta:
        members = []
        for i, mm in enumerate(meta["members"]):
            pre = f"m{i}/"
            members.append(BeatNet(params={k[len(pre):]: v for k, v in params.items() if k.startswith(pre)},
                                   dilations=tuple(int(d) for d in mm["dilations"]), meta=mm))
        return BeatNetEnsemble(members=tuple(members), meta=meta)
    return BeatNet(params=params, dilations=tuple(int(d) for d in meta["dilations"]), meta=meta)


@lru_cache(maxsize=1)
def load_model() -> BeatNet | BeatNetEnsemble | None:
    """The shipped beat network (cached), or None when its weights are not installed."""
    p = model_path()
    if p is None:
        log.info("no learned beat model (%s) found; using the DSP onset envelope", MODEL_FILE)
        return None
    try:
        return load_npz(p)
    except Exception as err:  # noqa: BLE001 - a damaged file must not stop the analysis
        log.warning("could not load the beat model %s (%s); using the DSP onset envelope", p, err)
        return None


def beat_activations(mel_db: np.ndarray, *, model: BeatNet | BeatNetEnsemble | None = None) -> np.ndarray | None:
    """(2, F) float32 beat/downbeat activations of a log-mel spectrogram, or None without a model."""
    net = model if model is not None else load_model()
    if net is None:
        return None
    return net.activations(net_input(mel_db))
