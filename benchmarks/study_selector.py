"""Study (session 8): can a learned rule choose between the learned and the DSP tracker's beats? (Not a test.)

benchmarks/study_committee.py shows the room: per song, the better of the learned tracker (L, with
its DSP fallback) and the DSP tracker (D) scores 0.07 above the committee's pick on the dev sets out
of the network's training distribution. Here a logistic regression (scikit-learn, a librosa
dependency) predicts from six features of a song whether D's beats are better than L's:

1. agree(L, D); 2. agree(L, R) - agree(D, R) (R: librosa's beat_track, the committee's third voter);
3. and 4. the median network beat activation at L's and at D's beats; 5. |log2(tempo L / tempo D)|;
6. the median z-scored DSP onset envelope at L's beats minus at D's beats

(agree: :func:`robodance.audio.beats.beat_agreement`). Target "D's (F + AMLt)/2 > L's", each song
weighted by the difference (songs where the choice does not matter count nothing). Scored by
10-fold cross-validation grouped by piece (a dev-r piece in every render is one group; dev-s and
dev-s through the chip renderer share seeds, one group per seed), against the committee and both
trackers, per set and as the "OOD score" of study_committee.py. No OpenMSX.

    python benchmarks/study_selector.py [--fonts timgm,FONT.sf2,...,chip] [--cache DIR]
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bench_beats as bb  # noqa: E402
from study_committee import collect, song_sets  # noqa: E402

SR = bb.SR
FEATURES = ("agree L-D", "agree L-R minus D-R", "act at L", "act at D", "|log2 tempo L/D|", "onset L minus D")
#: --extended (chooser v2, registered after v1 missed its rule): six more features
EXTRA_FEATURES = ("activity", "DSP tempo significance", "DSP tempo confidence", "activation tempo confidence",
                  "act at D minus between D", "agree D-R")


def song_features(y: np.ndarray, *, extended: bool = False) -> dict:
    """L, D and R beats (s) of a song and its six selector features (twelve with ``extended``)."""
    import librosa

    from robodance.audio import analysis, beatnet
    from robodance.audio import beats as bt
    from robodance.audio.analysis import analyze, log_mel_spectrogram

    old = analysis.AUTO_TRACKER
    analysis.AUTO_TRACKER = "learned"
    try:
        lb = analyze(y, sample_rate_hz=SR, tracker="auto").beats_s
    finally:
        analysis.AUTO_TRACKER = old
    db = analyze(y, sample_rate_hz=SR, tracker="dsp").beats_s
    rb = np.asarray(librosa.beat.beat_track(y=y, sr=SR, hop_length=512, units="time")[1], dtype=np.float64)
    fr = SR / 512
    mag, mel_db = log_mel_spectrogram(y)
    act = beatnet.beat_activations(mel_db)[0]
    onset, onset_low = bt.band_onset_envelopes(mel_db, mel_frequencies_hz=librosa.mel_frequencies(
        n_mels=analysis.N_MELS, fmax=analysis.MEL_FMAX_HZ), frame_rate_hz=fr)
    onset_z = bt.unit_std(bt.detrend(onset, frame_rate_hz=fr))
    skip = min(bt.AGREEMENT_SKIP_S, 0.2 * y.size / SR)

    def at(x, beats):
        f = np.clip(np.round(np.asarray(beats) * fr).astype(np.int64), 0, x.size - 1)
        return float(np.median(bt._peak_near(x, f, before=1, after=1))) if f.size else 0.0

    def tempo(b):
        return 60.0 / float(np.median(np.diff(b))) if len(b) > 2 else 0.0

    tl, td = tempo(lb), tempo(db)
    feats = np.array([
        bt.beat_agreement(lb, db, skip_s=skip),
        bt.beat_agreement(lb, rb, skip_s=skip) - bt.beat_agreement(db, rb, skip_s=skip),
        at(act, lb), at(act, db),
        abs(np.log2(tl / td)) if tl > 0 and td > 0 else 0.0,
        at(onset_z, lb) - at(onset_z, db),
    ])
    if extended:
        rms = librosa.feature.rms(S=mag, frame_length=analysis.ANALYSIS_N_FFT)[0]
        dsp_tempo = bt.track_beats(onset, onset_low, rms, frame_rate_hz=fr).tempo
        act_tempo = bt.track_beats_activation(act, rms, frame_rate_hz=fr, onset=onset)[0].tempo
        mids = (db[1:] + db[:-1]) / 2 if db.size > 1 else np.zeros(0)
        feats = np.concatenate([feats, [
            float(np.mean(act > 0.5)), float(dsp_tempo.significance), float(dsp_tempo.confidence),
            float(act_tempo.confidence), at(act, db) - at(act, mids), bt.beat_agreement(db, rb, skip_s=skip)]])
    return {"L": lb, "D": db, "R": rb, "x": feats}


def group_of(label: str, song: str) -> str:
    if label.startswith("dev-r"):
        return "r:" + song                       # one piece through every render
    if label.startswith("dev-s"):
        return "s:" + song.split("_")[1]         # the seed, with or without the chip renderer
    return label + ":" + song


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fonts", default="timgm,chip")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/robodance_committee_study"))
    ap.add_argument("--extended", action="store_true", help="chooser v2: twelve features instead of six")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore")
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import GroupKFold
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    from robodance.audio import beats as bt

    fonts = [f.strip() for f in args.fonts.split(",") if f.strip()]
    rows, ood = [], []
    for label, is_ood, factory in song_sets(fonts):
        if label == "beatless":
            continue
        if is_ood:
            ood.append(label)
        per_song = (lambda y: song_features(y, extended=True)) if args.extended else song_features
        for song, d in collect(label, factory, args.cache, per_song=per_song,
                               prefix="sel2_" if args.extended else "sel_").items():
            sl = np.mean(bb._scores(d["ref"], d["L"]))
            sd = np.mean(bb._scores(d["ref"], d["D"]))
            fl, fd = bb._scores(d["ref"], d["L"]), bb._scores(d["ref"], d["D"])
            skip = min(bt.AGREEMENT_SKIP_S, 0.2 * d["dur"])
            pick, _ = bt.committee_choice([d["L"], d["D"], d["R"]], skip_s=skip)
            fc = bb._scores(d["ref"], (d["L"], d["D"], d["R"])[pick])
            rows.append((label, group_of(label, song), d["x"], sl, sd, fl, fd, fc))
    labels = np.array([r[0] for r in rows])
    groups = np.array([r[1] for r in rows])
    x = np.stack([r[2] for r in rows])
    sl, sd = np.array([r[3] for r in rows]), np.array([r[4] for r in rows])
    y = (sd > sl).astype(int)
    w = np.abs(sd - sl)
    pred = np.zeros(len(rows), dtype=bool)
    for tr, te in GroupKFold(n_splits=10).split(x, y, groups):
        m = make_pipeline(StandardScaler(), LogisticRegression(C=1.0))
        m.fit(x[tr], y[tr], logisticregression__sample_weight=w[tr] + 1e-6)
        pred[te] = m.predict(x[te]) == 1
    fl = np.array([r[5] for r in rows])
    fd = np.array([r[6] for r in rows])
    fc = np.array([r[7] for r in rows])
    fs = np.where(pred[:, None], fd, fl)
    fo = np.where((sd > sl)[:, None], fd, fl)
    sets = list(dict.fromkeys(labels))
    print("F / AMLt per set (selector: 10-fold CV grouped by piece); OOD = mean (F + AMLt) / 2 over " + ", ".join(ood))
    print(f"{'rule':26s}" + "".join(f"{s:>16s}" for s in sets) + f"{'OOD':>8s}")
    for name, v in (("learned + fallback (L)", fl), ("DSP (D)", fd), ("committee L+D+R", fc),
                    ("selector (CV)", fs), ("oracle: better of L, D", fo)):
        per = {s: v[labels == s].mean(axis=0) for s in sets}
        print(f"{name:26s}" + "".join(f"     {per[s][0]:.3f}/{per[s][1]:.3f}" for s in sets)
              + f"{np.mean([per[s].mean() for s in ood]):8.4f}")
    m = make_pipeline(StandardScaler(), LogisticRegression(C=1.0))
    m.fit(x, y, logisticregression__sample_weight=w + 1e-6)
    sc, lr = m.named_steps["standardscaler"], m.named_steps["logisticregression"]
    print("\nfit on every song: D when b + sum_i w_i (x_i - mean_i) / scale_i > 0")
    print(f"b = {lr.intercept_[0]:+.4f}")
    for name, mu, s, c in zip(FEATURES + EXTRA_FEATURES, sc.mean_, sc.scale_, lr.coef_[0]):
        print(f"  {name:22s} mean {mu:+.4f} scale {s:.4f} w {c:+.4f}")
    print(f"D chosen on {pred.mean():.2f} of the songs in CV (D better on {y.mean():.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
