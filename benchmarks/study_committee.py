"""Study (session 8): would a larger committee of beat trackers choose better beats? (Not a test.)

The committee of :func:`robodance.audio.analysis.analyze` (``tracker="committee"``) has three voters:
the learned tracker with its DSP fallback (L), the DSP tracker (D) and librosa's default beat_track (R).
Zapata et al. (2014) found five members better than three. This script computes, per song of the dev
sets, the beats of six candidate voters:

* L, D, R as in the shipped committee;
* LD: the network's activation decoded by the beat DBN (``beats.ACT_DECODER = "dbn"``), same fallback;
* P: the peaks of librosa's predominant local pulse (onset_strength -> beat.plp -> localmax);
* RPm: librosa's beat_track on the onset strength of the percussive part (HPSS) of the 128-band mel
  power spectrogram (HPSS on the full STFT costs 4.9 % of the duration alone, over the 2 % budget);

then scores every committee over voter sets {L, D} <= S <= {L, D, R, LD, P, RPm}, where either every
voter may be picked or only L, D and R (the new ones only vote): the pick is the eligible voter with
the highest mean agreement (:func:`robodance.audio.beats.beat_agreement`) with the other voters. It
prints mean F / AMLt per set (and, as the room a better selector would have, the per-song better of L
and D: an oracle, not a tracker) and the "OOD score": the mean (F + AMLt) / 2 over the sets outside the
network's training distribution (dev-r through each font given, and dev-s through the chip renderer),
and beats per minute on the beatless sounds. No OpenMSX.

    python benchmarks/study_committee.py [--fonts timgm,FONT.sf2,...,chip] [--cache DIR]

Per-song beats are cached in --cache (default /tmp/robodance_committee_study), so a rerun only scores.
Needs the dev extras (pretty_midi, tinysoundfont, music21) and the network's weights.
"""

from __future__ import annotations

import argparse
import itertools
import pickle
import sys
import warnings
from contextlib import nullcontext
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bench_beats as bb  # noqa: E402

SR = bb.SR
VOTERS = ("L", "D", "R", "LD", "P", "RPm")


def member_beats(y: np.ndarray) -> dict[str, np.ndarray]:
    """Beat times (s) of every candidate voter on (N,) float32 samples at SR."""
    import librosa

    from robodance.audio import analysis
    from robodance.audio import beats as bt
    from robodance.audio.analysis import analyze, log_mel_spectrogram

    out = {}
    for name, decoder in (("L", "dp"), ("LD", "dbn")):
        old = analysis.AUTO_TRACKER, bt.ACT_DECODER
        analysis.AUTO_TRACKER, bt.ACT_DECODER = "learned", decoder
        try:
            out[name] = analyze(y, sample_rate_hz=SR, tracker="auto").beats_s
        finally:
            analysis.AUTO_TRACKER, bt.ACT_DECODER = old
    out["D"] = analyze(y, sample_rate_hz=SR, tracker="dsp").beats_s
    out["R"] = librosa.beat.beat_track(y=y, sr=SR, hop_length=512, units="time")[1]
    pulse = librosa.beat.plp(onset_envelope=librosa.onset.onset_strength(y=y, sr=SR, hop_length=512), sr=SR,
                             hop_length=512)
    out["P"] = librosa.frames_to_time(np.flatnonzero(librosa.util.localmax(pulse)), sr=SR, hop_length=512)
    _, perc = librosa.decompose.hpss(librosa.db_to_power(log_mel_spectrogram(y)[1]), kernel_size=31)
    oenv = librosa.onset.onset_strength(S=librosa.power_to_db(perc), sr=SR, hop_length=512)
    out["RPm"] = librosa.beat.beat_track(onset_envelope=oenv, sr=SR, hop_length=512, units="time")[1]
    return {k: np.asarray(v, dtype=np.float64) for k, v in out.items()}


def song_sets(fonts: list[str]):
    """(label, out-of-distribution?, factory of (context, songs)) for every set studied."""
    from real_scores import devr_songs

    from robodance.audio.synth_midi import CHIP, make_beatless, use_soundfont

    def font_of(f: str):
        return None if f == "timgm" else (CHIP if f == "chip" else Path(f))

    def beatless():
        for k in range(12):
            b = make_beatless(bb.BEATLESS_SEED0 + k, duration_s=30.0, sample_rate_hz=SR)
            yield f"beatless_{k}", b.samples, np.zeros(0), np.zeros(0)

    sets = [(f"dev-r {Path(f).stem.split('_')[0] if f not in ('timgm', 'chip') else f}", True,
             lambda f=f: (nullcontext(), devr_songs(60.0, SR, 0, soundfont=font_of(f)))) for f in fonts]
    sets += [("dev-s chip", True, lambda: (use_soundfont(CHIP), bb.devs_songs(40, 60.0))),
             ("dev-s", False, lambda: (nullcontext(), bb.devs_songs(40, 60.0))),
             ("dev", False, lambda: (nullcontext(), bb.dev_songs(40, 60.0))),
             ("dev-x", False, lambda: (nullcontext(), bb.devx_songs(20, 60.0))),
             ("beatless", False, lambda: (nullcontext(), beatless()))]
    return sets


def collect(label: str, factory, cache: Path, *, per_song=None, prefix: str = "") -> dict:
    """{song: {"ref": beats, "dur": s, **per_song(samples)}} for one set (cached in ``cache``, file names
    starting with ``prefix``); ``per_song`` defaults to :func:`member_beats`."""
    per_song = per_song or member_beats
    f = cache / (prefix + label.replace(" ", "_").replace("/", "_") + ".pkl")
    if f.exists():
        return pickle.loads(f.read_bytes())
    res = {}
    ctx, songs = factory()
    with ctx:
        for name, y, ref, _ in songs:
            res[name] = {"ref": np.asarray(ref), "dur": y.size / SR, **per_song(y)}
            print(f"  {label}: {name}", flush=True)
    from robodance.fileio import atomic_write_bytes

    cache.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(f, pickle.dumps(res))
    return res


def committees() -> list[tuple[tuple[str, ...], tuple[str, ...]]]:
    """(voters, eligible picks): single trackers, then every studied committee."""
    out = [((v,), (v,)) for v in VOTERS]
    for k in range(5):
        for extra in itertools.combinations(VOTERS[2:], k):
            s = ("L", "D") + extra
            out.append((s, s))
            picks = tuple(v for v in s if v in ("L", "D", "R"))
            if picks != s:
                out.append((s, picks))
    return out


def pick(song: dict, voters, eligible) -> np.ndarray:
    """The beats of the eligible voter with the highest mean agreement with the other voters (ties: the
    earlier voter; the rule of beats.committee_choice, with voters that cannot be picked)."""
    from robodance.audio import beats as bt

    if len(voters) == 1:
        return song[voters[0]]
    # every voter's mean agreement with the others, as the shipped committee computes it
    _, mean = bt.committee_choice([song[v] for v in voters], skip_s=min(bt.AGREEMENT_SKIP_S, 0.2 * song["dur"]))
    best = max((i for i, v in enumerate(voters) if v in eligible), key=lambda i: (mean[i], -i))
    return song[voters[best]]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fonts", default="timgm,chip",
                    help="comma-separated dev-r renders: timgm, chip, or paths of .sf2/.sf3 General MIDI fonts")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/robodance_committee_study"))
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    from robodance.audio import beatnet

    if beatnet.load_model() is None:
        ap.error("the study needs the network's weights (models/beatnet.npz)")
    fonts = [f.strip() for f in args.fonts.split(",") if f.strip()]
    for f in fonts:
        if f not in ("timgm", "chip") and not Path(f).is_file():
            ap.error(f"--fonts: {f}: no such file")
    data, ood = {}, []
    for label, is_ood, factory in song_sets(fonts):
        data[label] = collect(label, factory, args.cache)
        if is_ood:
            ood.append(label)
    scored = [s for s in data if s != "beatless"]
    rows = []
    for voters, eligible in committees():
        res = {}
        for s in scored:
            fa = np.array([bb._scores(song["ref"], pick(song, voters, eligible)) for song in data[s].values()])
            res[s] = fa.mean(axis=0)
        bl = np.array([pick(song, voters, eligible).size / (song["dur"] / 60.0) for song in data["beatless"].values()])
        rows.append((voters, eligible, res, float(np.mean([res[s].mean() for s in ood])), bl))
    # the room a better selector would have: per song the better of L and D by (F + AMLt) / 2 (not a tracker)
    oracle = {}
    for s in scored:
        best = [max((bb._scores(song["ref"], song[v]) for v in ("L", "D")), key=lambda fa: fa[0] + fa[1])
                for song in data[s].values()]
        oracle[s] = np.mean(best, axis=0)
    print("F / AMLt per set; OOD = mean (F + AMLt) / 2 over " + ", ".join(ood) + "; beatless beats/min (sounds > 10)")
    print(f"{'committee':30s}" + "".join(f"{s:>16s}" for s in scored) + f"{'OOD':>8s}{'beatless':>14s}")
    for voters, eligible, res, score, bl in sorted(rows, key=lambda r: -r[3]):
        name = "+".join(voters) + ("" if eligible == voters else " (picks " + "/".join(eligible) + ")")
        print(f"{name:30s}" + "".join(f"     {res[s][0]:.3f}/{res[s][1]:.3f}" for s in scored)
              + f"{score:8.4f}{bl.mean():8.1f} ({int((bl > 10).sum())})")
    print(f"{'oracle: better of L, D per song':30s}" + "".join(f"     {oracle[s][0]:.3f}/{oracle[s][1]:.3f}" for s in scored)
          + f"{np.mean([oracle[s].mean() for s in ood]):8.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
