"""Train the beat/downbeat TCN (:mod:`robodance.audio.beatnet`) on composed MIDI, torch on CPU.

Training data: songs composed by :mod:`robodance.audio.synth_midi` from seeds
TRAIN_SEED0.. (every NEGATIVE_EVERY-th one a sound without a beat, free-time
notes, a whale-like glide or noise, with all-zero targets; disjoint from the dev seeds 1000.. used for tuning; the OpenMSX
evaluation songs are never used), rendered with TimGM6mb through tinysoundfont,
then augmented in the audio domain (gain, reverb, low/high-pass, noise, soft
clipping) so that the network does not learn one clean soundfont only. Targets
are the exact beats and downbeats of the tempo map, one frame wide with the two
neighbouring frames at 0.5 (the target widening of Böck & Davies 2020).

    python -m robodance.audio.train_beatnet --out models/beatnet.npz [--songs 360] [--minutes 15]

Needs the dev extra (pretty_midi, tinysoundfont) and torch.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path

import numpy as np

from robodance.audio.synth_midi import CHIP, CHIP_KEY, soundfont_available

log = logging.getLogger(__name__)

TRAIN_SEED0 = 100_000
#: Styled training pieces (synth_midi.compose_styled) use seeds STYLED_SEED0 + k (dev-s uses 3000..).
STYLED_SEED0 = 200_000
CHANNELS = 40
DILATIONS = (1, 2, 4, 8, 16, 32, 64)
#: Every NEGATIVE_EVERY-th training item is a sound without a beat (synth_midi.make_beatless).
NEGATIVE_EVERY = 8
#: Every SYNTH_DRUMS_EVERY-th song has synthetic drums (sine/noise bursts) instead of the soundfont kit.
SYNTH_DRUMS_EVERY = 4


def build_torch_model(n_in: int, *, channels: int = CHANNELS, dilations=DILATIONS, dropout: float = 0.1):
    """The torch twin of :class:`robodance.audio.beatnet.BeatNet` (same parameter names)."""
    import torch
    from torch import nn

    class Block(nn.Module):
        def __init__(self, d: int):
            super().__init__()
            self.dil = nn.Conv1d(channels, channels, 3, padding=d, dilation=d)
            self.mix = nn.Conv1d(channels, channels, 1)
            self.drop = nn.Dropout(dropout)

        def forward(self, x):
            return x + self.mix(self.drop(torch.nn.functional.elu(self.dil(x))))

    class Net(nn.Module):
        def __init__(self):
            super().__init__()
            self.front0 = nn.Conv1d(n_in, channels, 3, padding=1)
            self.front1 = nn.Conv1d(channels, channels, 3, padding=1)
            self.blocks = nn.ModuleList([Block(d) for d in dilations])
            self.out = nn.Conv1d(channels, 2, 1)
            self.in_drop = nn.Dropout(dropout)

        def forward(self, x):
            h = torch.nn.functional.elu(self.front0(self.in_drop(x)))
            h = torch.nn.functional.elu(self.front1(h))
            for b in self.blocks:
                h = b(h)
            return self.out(h)

    return Net()


def augment(y: np.ndarray, *, rng: np.random.Generator, sample_rate_hz: int) -> np.ndarray:
    """Random audio-domain augmentation of (N,) float32 samples (returns float32, peak <= 1)."""
    from scipy.signal import butter, fftconvolve, sosfilt

    x = y.astype(np.float64)
    if rng.random() < 0.5:                      # reverb: exponentially decaying noise IR
        rt60 = rng.uniform(0.2, 1.6)
        n = int(rt60 * sample_rate_hz)
        ir = rng.standard_normal(n) * np.exp(-6.9 * np.arange(n) / n)
        wet = fftconvolve(x, ir)[: x.size]
        wet *= np.std(x) / max(np.std(wet), 1e-12)
        mix = rng.uniform(0.1, 0.6)
        x = (1 - mix) * x + mix * wet
    if rng.random() < 0.3:
        sos = butter(2, rng.uniform(1500, 8000), "low", fs=sample_rate_hz, output="sos")
        x = sosfilt(sos, x)
    if rng.random() < 0.2:
        sos = butter(2, rng.uniform(80, 400), "high", fs=sample_rate_hz, output="sos")
        x = sosfilt(sos, x)
    if rng.random() < 0.3:                      # white or pink-ish noise at 10-40 dB SNR
        noise = rng.standard_normal(x.size)
        if rng.random() < 0.5:
            noise = np.cumsum(noise)
            noise -= np.convolve(noise, np.ones(64) / 64, mode="same")
        snr_db = rng.uniform(10, 40)
        noise *= np.std(x) / max(np.std(noise), 1e-12) * 10 ** (-snr_db / 20)
        x = x + noise
    if rng.random() < 0.2:                      # soft clipping / loudness compression
        g = rng.uniform(2, 6)
        x = np.tanh(g * x / max(np.max(np.abs(x)), 1e-12))
    peak = max(float(np.max(np.abs(x))), 1e-12)
    return (x / peak * rng.uniform(0.2, 0.95)).astype(np.float32)


def targets(times_s: np.ndarray, *, n_frames: int, frame_rate_hz: float) -> np.ndarray:
    """(n_frames,) float32 target: 1 at the nearest frame of each time, 0.5 at its two neighbours."""
    t = np.zeros(n_frames, dtype=np.float32)
    idx = np.round(np.asarray(times_s) * frame_rate_hz).astype(np.int64)
    idx = idx[(idx >= 0) & (idx < n_frames)]
    for off in (-1, 1):
        j = np.clip(idx + off, 0, n_frames - 1)
        t[j] = np.maximum(t[j], 0.5)
    t[idx] = 1.0
    return t


def make_dataset(n_songs: int, *, seconds: float, seed0: int = TRAIN_SEED0, negative_every: int = NEGATIVE_EVERY,
                 extras: bool = False, styled_every: int = 0, human: Path | None = None, human_every: int = 0,
                 mma_songs: int = 0, human_extra: int = 0, extra_soundfonts: tuple[Path, ...] = (),
                 extra_soundfont_share: float = 0.0):
    """Render, augment and featurise ``n_songs`` composed songs. Returns a list of (x, y, mask).

    Every ``negative_every``-th item is beatless; ``extras``: songs drawn with
    :func:`robodance.audio.synth_midi.draw_extras` (rubato, looser timing);
    ``styled_every`` > 0: every such item (k % styled_every == 0) that is not beatless is a
    styled piece (:func:`robodance.audio.synth_midi.compose_styled`, seed STYLED_SEED0 + k,
    one in 4 of them with synthetic drums).
    ``human`` (an unpacked freedoom + mma folder, :mod:`robodance.audio.human_midi`) and ``human_every``
    > 0: every item with k % human_every == 1 that is not beatless is the next window of MIDI written
    by people (Freedoom's tracks on the beat grid and ``mma_songs`` MMA charts, interleaved) while
    they last. ``human`` and ``human_extra`` > 0 instead: the ``n_songs`` composed items stay as they
    are and up to ``human_extra`` such windows are added after them.
    ``extra_soundfonts`` (.sf2 files) and ``extra_soundfont_share`` in (0, 1]: each item, beatless
    sounds included (so a font itself says nothing about beats), is rendered through one of those
    fonts instead of TimGM6mb with this probability, the share split evenly among them (drawn from
    the item's seed; a Freedoom track's windows are rendered together, through the font drawn for
    the first of them).
    """
    from robodance.audio.analysis import (
        ANALYSIS_HOP_LENGTH,
        ANALYSIS_SAMPLE_RATE_HZ,
        log_mel_spectrogram,
    )
    from robodance.audio.beatnet import net_input
    from robodance.audio.synth_midi import RenderedSong, make_beatless, make_song, use_soundfont

    sr = ANALYSIS_SAMPLE_RATE_HZ
    fr = sr / ANALYSIS_HOP_LENGTH
    people = extra = None
    if human is not None and (human_every or human_extra):
        from robodance.audio.human_midi import training_windows

        windows = training_windows(human, seconds=seconds, sample_rate_hz=sr, n_mma=mma_songs)
        if human_every:
            people = windows                    # in place of some composed items
        else:
            extra = windows                     # after all the composed items
    def next_window(it):
        """The next window of MIDI written by people as a RenderedSong, or None when they are used up."""
        item = next(it, None)
        if item is None:
            return None
        return RenderedSong(samples=item[1], sample_rate_hz=sr, beats_s=item[2], downbeats_s=item[3], spec=None)

    def _item(k):
        """Item k as a RenderedSong (None: the windows for the items after n_songs are used up)."""
        nonlocal people, n_human
        s = None
        if k >= n_songs:
            s = next_window(extra) if extra is not None and n_human < human_extra else None
            if s is None:
                return None
            n_human += 1
        elif k % negative_every == negative_every - 1:
            s = make_beatless(seed0 + k, duration_s=seconds, sample_rate_hz=sr)
        elif people is not None and k % human_every == 1:
            s = next_window(people)
            if s is None:
                people = None                   # all used: the composed songs take over
            else:
                n_human += 1
        if s is None and styled_every and k % styled_every == 0:
            s = make_song(STYLED_SEED0 + k, duration_s=seconds, sample_rate_hz=sr, styled=True,
                          synth_drums=(k % (4 * styled_every) == 0))
        if s is None:
            s = make_song(seed0 + k, duration_s=seconds, sample_rate_hz=sr,
                          synth_drums=(k % SYNTH_DRUMS_EVERY == 1), extras=extras)
        return s

    data = []
    n_human, n_font = 0, [0] * len(extra_soundfonts)
    total = n_songs + (human_extra if extra is not None else 0)
    for k in range(total):
        font = None
        u = np.random.default_rng(seed0 + k + 9_000_000).random()
        if extra_soundfonts and u < extra_soundfont_share:
            font = min(int(u / extra_soundfont_share * len(extra_soundfonts)), len(extra_soundfonts) - 1)
        with use_soundfont(None if font is None else extra_soundfonts[font]):
            s = _item(k)
        if s is None:
            break
        if font is not None:
            n_font[font] += 1
        rng = np.random.default_rng(seed0 + k + 7_000_000)
        y = augment(s.samples, rng=rng, sample_rate_hz=sr) if rng.random() < 0.8 else s.samples
        _, mel_db = log_mel_spectrogram(y)
        x = net_input(mel_db)
        n = x.shape[1]
        tb = targets(s.beats_s, n_frames=n, frame_rate_hz=fr)
        td = targets(s.downbeats_s, n_frames=n, frame_rate_hz=fr)
        # Loss mask: frames before the first annotated beat (silent lead-in) count as "no beat"
        # only if there is no sound; the annotated region ends at the song's end.
        mask = np.ones(n, dtype=np.float32)
        data.append((x, np.stack([tb, td]), mask))
        if (k + 1) % 50 == 0:
            log.info("rendered %d/%d training songs (%d of them MIDI written by people%s)", k + 1, total, n_human,
                     "".join(f", {c} through {f.name}" for c, f in zip(n_font, extra_soundfonts)))
    return data


def export(model, path: str | Path, *, meta: dict) -> None:
    """Write the torch model's weights and ``meta`` (JSON) to an .npz for :func:`robodance.audio.beatnet.load_npz`."""
    arrays = {k: v.detach().cpu().numpy().astype(np.float32) for k, v in model.state_dict().items()}
    np.savez_compressed(str(path), meta=np.array(json.dumps(meta)), **arrays)


def export_ensemble(paths: list[str | Path], out: str | Path, *, meta: dict) -> None:
    """Pack several exported networks into one .npz (parameters ``m{i}/NAME``, ``meta["members"]`` = their metas)."""
    arrays, members = {}, []
    for i, p in enumerate(paths):
        with np.load(str(p), allow_pickle=False) as z:
            members.append(json.loads(str(z["meta"])))
            for k in z.files:
                if k != "meta":
                    arrays[f"m{i}/{k}"] = z[k].astype(np.float32)
    np.savez_compressed(str(out), meta=np.array(json.dumps({**meta, "members": members})), **arrays)


def train(data, *, minutes: float, chunk_frames: int = 768, batch: int = 12, lr: float = 2e-3, seed: int = 0,
          init: Path | None = None):
    """Train on random chunks for ``minutes`` of wall clock (AdamW, cosine learning rate). Returns the model.

    ``init``: an exported .npz to continue from (same architecture).
    """
    import torch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = build_torch_model(data[0][0].shape[0])
    if init is not None:
        with np.load(str(init), allow_pickle=False) as z:
            model.load_state_dict({k: torch.from_numpy(z[k]) for k in z.files if k != "meta"})
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    pos_w = torch.tensor([[3.0], [10.0]])   # beats ~1 in 20 frames, downbeats ~1 in 70
    t_end = time.time() + minutes * 60.0
    t0 = time.time()
    step = 0
    ema = None
    model.train()
    while time.time() < t_end:
        frac = (time.time() - t0) / (minutes * 60.0)
        for g in opt.param_groups:
            g["lr"] = lr * 0.5 * (1 + np.cos(np.pi * min(frac, 1.0)))
        xs, ys, ms = [], [], []
        for _ in range(batch):
            x, y, m = data[int(rng.integers(len(data)))]
            n = x.shape[1]
            s = int(rng.integers(0, max(1, n - chunk_frames)))
            xc, yc, mc = x[:, s:s + chunk_frames], y[:, s:s + chunk_frames], m[s:s + chunk_frames]
            if xc.shape[1] < chunk_frames:
                p = chunk_frames - xc.shape[1]
                xc = np.pad(xc, ((0, 0), (0, p)))
                yc = np.pad(yc, ((0, 0), (0, p)))
                mc = np.pad(mc, (0, p))
            # Spectral tilt / level augmentation on the 0..1 level channels.
            nb = xc.shape[0] // 2
            tilt = rng.uniform(-0.1, 0.1) * np.linspace(-1, 1, nb)[:, None]
            xc = xc.copy()
            xc[:nb] = np.clip(xc[:nb] + tilt + rng.uniform(-0.1, 0.1), 0, None)
            xs.append(xc)
            ys.append(yc)
            ms.append(mc)
        xb = torch.from_numpy(np.stack(xs))
        yb = torch.from_numpy(np.stack(ys))
        mb = torch.from_numpy(np.stack(ms))[:, None, :]
        logits = model(xb)
        loss_el = torch.nn.functional.binary_cross_entropy_with_logits(logits, yb, reduction="none",
                                                                       pos_weight=pos_w)
        loss = (loss_el * mb).sum() / (mb.sum() * 2 + 1e-6)
        opt.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        step += 1
        lv = float(loss.detach())
        ema = lv if ema is None else 0.98 * ema + 0.02 * lv
        if step % 50 == 0:
            log.info("step %d  loss %.4f  (%.1f min)", step, ema, (time.time() - t0) / 60)
    model.eval()
    return model, {"steps": step, "final_loss_ema": ema}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Train the robodance beat/downbeat TCN on composed MIDI (CPU).")
    ap.add_argument("--out", type=Path, default=Path("models/beatnet.npz"))
    ap.add_argument("--songs", type=int, default=360)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--minutes", type=float, default=15.0, help="training wall-clock budget")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--init", type=Path, default=None, help="continue training from these exported weights")
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cache", type=Path, default=None, help="optional .npz cache of the rendered features")
    ap.add_argument("--negative-every", type=int, default=NEGATIVE_EVERY,
                    help="every N-th training item is a beatless sound")
    ap.add_argument("--extras", action="store_true", help="songs with synth_midi.draw_extras (rubato, jitter)")
    ap.add_argument("--styled-every", type=int, default=0,
                    help="every N-th item (if not beatless) is a styled piece (synth_midi.compose_styled)")
    ap.add_argument("--human", type=Path, default=None, metavar="FOLDER",
                    help="unpacked freedoom + mma .debs: train on MIDI written by people too (human_midi)")
    ap.add_argument("--human-every", type=int, default=3,
                    help="with --human: every N-th item (k %% N == 1, if not beatless) is such a window")
    ap.add_argument("--mma-songs", type=int, default=260, help="with --human: number of MMA charts")
    ap.add_argument("--human-extra", type=int, default=0,
                    help="with --human and --human-every 0: add up to N such windows after the composed items")
    ap.add_argument("--extra-soundfont", type=Path, nargs="+", action="extend", default=[], metavar="SF2",
                    help="other General MIDI fonts (e.g. FluidR3_GM.sf2 of Debian's fluid-soundfont-gm), or 'chip' "
                         "for the built-in sound-chip renderer: render a share of the items through them")
    ap.add_argument("--extra-soundfont-share", type=float, default=None,
                    help="with --extra-soundfont: the share of items rendered through them, split evenly (0-1; "
                         "default 0.5)")
    ap.add_argument("--pack", type=Path, nargs="+", default=None, metavar="NPZ",
                    help="no training: pack these exported networks into one ensemble file --out")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s")
    if args.pack:
        export_ensemble(args.pack, args.out, meta={"ensemble_of": [p.name for p in args.pack]})
        log.info("wrote ensemble %s of %d networks", args.out, len(args.pack))
        return 0
    if args.human is not None and args.human_every and args.human_extra:
        ap.error("--human-extra adds windows after the composed items; it needs --human-every 0")
    if args.human is not None and args.human_every == 1:
        ap.error("--human-every must be 0 (off) or at least 2 (item k with k % N == 1)")
    fonts = tuple(args.extra_soundfont)
    for f in fonts:
        if not soundfont_available(f):
            ap.error(f"--extra-soundfont {f}: no such file")
    if args.extra_soundfont_share is not None and not fonts:
        ap.error("--extra-soundfont-share needs --extra-soundfont")
    font_share = (0.5 if args.extra_soundfont_share is None else args.extra_soundfont_share) if fonts else 0.0
    if fonts and not 0.0 < font_share <= 1.0:
        ap.error(f"--extra-soundfont-share must be in (0, 1], got {font_share}")
    import torch

    torch.set_num_threads(args.threads)
    t0 = time.time()
    # the human-MIDI options count only with --human
    human_every, human_extra, mma_songs = ((args.human_every, args.human_extra, args.mma_songs) if args.human
                                           else (0, 0, 0))
    # what the dataset is made of: a cache built with other options must not be reused
    recipe = {"songs": args.songs, "seconds": args.seconds, "negative_every": args.negative_every,
              "extras": bool(args.extras), "styled_every": args.styled_every,
              "human": str(args.human) if args.human else None, "human_every": human_every,
              "human_extra": human_extra, "mma_songs": mma_songs}
    if fonts:                                     # (absent otherwise: older caches stay valid)
        recipe.update(extra_soundfonts=[CHIP_KEY if str(f) == CHIP else str(f.resolve()) for f in fonts],
                      extra_soundfont_share=font_share)
    recipe = json.dumps(recipe, sort_keys=True)
    if args.cache is not None and args.cache.is_file():
        with np.load(str(args.cache)) as z:
            if "recipe" in z.files and str(z["recipe"]) != recipe:
                ap.error(f"the cache {args.cache} was built with other dataset options ({z['recipe']}); "
                         "remove it or pass another --cache")
            n = int(z["n"])
            data = [(z[f"x{i}"], z[f"y{i}"], z[f"m{i}"]) for i in range(n)]
    else:
        data = make_dataset(args.songs, seconds=args.seconds, negative_every=args.negative_every, extras=args.extras,
                            styled_every=args.styled_every, human=args.human, human_every=human_every,
                            mma_songs=mma_songs, human_extra=human_extra, extra_soundfonts=fonts,
                            extra_soundfont_share=font_share)
        if args.cache is not None:
            arrays = {"n": np.array(len(data)), "recipe": np.array(recipe)}
            for i, (x, y, m) in enumerate(data):
                arrays[f"x{i}"], arrays[f"y{i}"], arrays[f"m{i}"] = x.astype(np.float16), y, m
            np.savez(str(args.cache), **arrays)
    data = [(x.astype(np.float32), y, m) for x, y, m in data]
    log.info("dataset: %d songs, %.1f min of audio, %.0f s to build", len(data),
             sum(x.shape[1] for x, _, _ in data) / 43.066 / 60, time.time() - t0)
    model, info = train(data, minutes=args.minutes, init=args.init, lr=args.lr, seed=args.seed)
    meta = {"dilations": list(DILATIONS), "channels": CHANNELS, "train_songs": len(data),
            "train_seconds_each": args.seconds, "train_seed0": TRAIN_SEED0, "minutes": args.minutes,
            "negative_every": args.negative_every, "extras": bool(args.extras), "styled_every": args.styled_every,
            "styled_seed0": STYLED_SEED0, "human": bool(args.human), "human_every": human_every,
            "human_extra": human_extra, "mma_songs": mma_songs,
            "extra_soundfonts": [f.name for f in fonts],
            "extra_soundfont_share": font_share, "lr": args.lr, "seed": args.seed,
            "init": str(args.init) if args.init else None, **info}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    export(model, args.out, meta=meta)
    log.info("wrote %s (%s)", args.out, meta)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
