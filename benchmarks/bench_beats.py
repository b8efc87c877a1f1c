"""Beat-tracking benchmark: robodance's tracker against librosa's default beat_track.

Two sets, scored separately, both trackers in the same run:

* **dev** (tuning set): songs composed and rendered by
  :mod:`robodance.audio.synth_midi` (seeds 1000.., 60 s each, random tempi
  60-200 bpm, 4/4 3/4 6/8 2/4 5/4 12/8, swing, tempo steps and ramps, drum
  breaks, songs without drums) with exact beats from the tempo map. Needs the
  dev extra (pretty_midi, tinysoundfont); skipped when absent.
* **openmsx** (held-out test set, never used for tuning or training): the
  OpenMSX renders in ../shared/data/music/openmsx (first 120 s of each song).

Per song and on average: mir_eval F-measure (+-70 ms) and AMLt, whether the
tempo is an octave error (x2, x1/2, x3, x1/3) or other (e.g. 3:2), downbeat
F-measure (robodance only), and analysis time per minute of audio.

    python benchmarks/bench_beats.py [--sets dev,openmsx] [--limit N] [--seconds 120] [--dev-n 40] [--quiet]

Both trackers get the same 22.05 kHz mono samples. robodance's time is the full
``analyze`` (all features); librosa's is ``beat_track(y=...)`` alone (its onset
envelope + tempo + DP). librosa's numba JIT is warmed on a short signal first.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "music" / "openmsx"
SR = 22050
DEV_SEED0 = 1000


def _scores(ref: np.ndarray, est: np.ndarray) -> tuple[float, float]:
    import mir_eval

    r = mir_eval.beat.trim_beats(ref)
    e = mir_eval.beat.trim_beats(np.asarray(est, dtype=np.float64))
    f = mir_eval.beat.f_measure(r, e)
    amlt = mir_eval.beat.continuity(r, e)[3] if e.size > 1 else 0.0
    return float(f), float(amlt)


def _tempo_class(est_bpm: float, ref_bpm: float) -> str:
    """'ok' within 4 %, 'octave' for x2/x1/2/x3/x1/3, else 'other' (3:2, 4:3, ...)."""
    if not np.isfinite(est_bpm) or est_bpm <= 0:
        return "none"
    r = est_bpm / ref_bpm
    if abs(r - 1) < 0.04:
        return "ok"
    for k in (2.0, 0.5, 3.0, 1 / 3):
        if abs(r / k - 1) < 0.04:
            return "octave"
    return "other"


def _beats_tempo(beats: np.ndarray) -> float:
    return float(60.0 / np.median(np.diff(beats))) if len(beats) > 1 else float("nan")


def openmsx_songs(seconds: float, limit: int):
    """Yield (name, samples, beats, downbeats) of the OpenMSX renders (first ``seconds`` s)."""
    from robodance.audio.load import load_audio

    songs = sorted(DATA.glob("*.ogg"))
    if limit:
        songs = songs[:limit]
    for path in songs:
        name = path.name[: -len(".ogg")]
        y, _ = load_audio(path, sample_rate_hz=SR)
        y = y[: int(seconds * SR)]
        dur = y.size / SR
        ref = np.loadtxt(DATA / f"{name}.beats.txt", ndmin=1)
        ref_db = np.loadtxt(DATA / f"{name}.downbeats.txt", ndmin=1)
        yield name, y, ref[ref < dur], ref_db[ref_db < dur]


def dev_songs(n: int, seconds: float):
    """Yield (name, samples, beats, downbeats) of ``n`` composed songs (seeds DEV_SEED0..)."""
    from robodance.audio.synth_midi import make_song

    for k in range(n):
        s = make_song(DEV_SEED0 + k, duration_s=seconds, sample_rate_hz=SR)
        sp = s.spec
        name = f"synth_{DEV_SEED0 + k}_{sp.numerator}-{sp.denominator}_{sp.style}"
        yield name, s.samples, s.beats_s, s.downbeats_s


def run_set(label: str, songs, *, quiet: bool) -> dict | None:
    import librosa
    import mir_eval

    from robodance.audio.analysis import analyze

    header = (f"{'song':30s} {'ref':>5s} | {'rd bpm':>6s} {'F':>5s} {'AMLt':>5s} {'tempo':>6s} {'dbF':>5s} |"
              f" {'lr bpm':>6s} {'F':>5s} {'AMLt':>5s} {'tempo':>6s}")
    print(f"\n=== {label} ===")
    if not quiet:
        print(header)
        print("-" * len(header))
    rows = []
    t_rd = t_lr = total_s = 0.0
    for name, y, ref, ref_db in songs:
        dur = y.size / SR
        ref_bpm = float(60.0 / np.median(np.diff(ref)))
        t0 = time.perf_counter()
        a = analyze(y, sample_rate_hz=SR)
        t_rd += time.perf_counter() - t0
        t0 = time.perf_counter()
        _, lr_beats = librosa.beat.beat_track(y=y, sr=SR, units="time")
        t_lr += time.perf_counter() - t0
        total_s += dur

        f_rd, amlt_rd = _scores(ref, a.beats_s)
        f_lr, amlt_lr = _scores(ref, lr_beats)
        db_f = float(mir_eval.beat.f_measure(mir_eval.beat.trim_beats(ref_db),
                                             mir_eval.beat.trim_beats(a.downbeats_s)))
        rd_bpm, lr_bpm = _beats_tempo(a.beats_s), _beats_tempo(lr_beats)
        c_rd, c_lr = _tempo_class(rd_bpm, ref_bpm), _tempo_class(lr_bpm, ref_bpm)
        rows.append((f_rd, amlt_rd, c_rd, db_f, f_lr, amlt_lr, c_lr))
        if not quiet:
            print(f"{name[:30]:30s} {ref_bpm:5.0f} | {rd_bpm:6.1f} {f_rd:5.3f} {amlt_rd:5.3f} {c_rd:>6s} {db_f:5.3f} |"
                  f" {lr_bpm:6.1f} {f_lr:5.3f} {amlt_lr:5.3f} {c_lr:>6s}", flush=True)
    if not rows:
        print("no songs found")
        return None
    arr = np.array([[r[0], r[1], r[3], r[4], r[5]] for r in rows])
    oct_rd = np.mean([r[2] == "octave" for r in rows])
    oth_rd = np.mean([r[2] in ("other", "none") for r in rows])
    oct_lr = np.mean([r[6] == "octave" for r in rows])
    oth_lr = np.mean([r[6] in ("other", "none") for r in rows])
    print(f"{label}: {len(rows)} songs, {total_s / 60:.1f} min of audio")
    print(f"{'tracker':10s} {'mean F':>7s} {'mean AMLt':>9s} {'octave err':>10s} {'other err':>9s} {'s/min audio':>11s}")
    print(f"{'robodance':10s} {arr[:, 0].mean():7.3f} {arr[:, 1].mean():9.3f} {oct_rd:10.2f} {oth_rd:9.2f}"
          f" {t_rd / total_s * 60:11.3f}")
    print(f"{'librosa':10s} {arr[:, 3].mean():7.3f} {arr[:, 4].mean():9.3f} {oct_lr:10.2f} {oth_lr:9.2f}"
          f" {t_lr / total_s * 60:11.3f}")

    def ratio(a: float, b: float) -> str:
        return f"{a / b:.2f}x" if b > 1e-6 else "n/a"

    print(f"ratios robodance/librosa: F {ratio(arr[:, 0].mean(), arr[:, 3].mean())}, "
          f"AMLt {ratio(arr[:, 1].mean(), arr[:, 4].mean())}, time {ratio(t_rd, t_lr)} "
          f"(robodance time includes all features)")
    print(f"robodance downbeat F (mean): {arr[:, 2].mean():.3f}")
    print(f"robodance analysis time: {t_rd / total_s * 100:.2f} % of the audio duration")
    return {"F": arr[:, 0].mean(), "AMLt": arr[:, 1].mean()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default="dev,openmsx", help="comma-separated: dev, openmsx")
    ap.add_argument("--limit", type=int, default=0, help="only the first N OpenMSX songs (quick run)")
    ap.add_argument("--seconds", type=float, default=120.0, help="analyse the first S seconds of each OpenMSX song")
    ap.add_argument("--dev-n", type=int, default=40, help="number of composed dev songs")
    ap.add_argument("--dev-seconds", type=float, default=60.0, help="length of each composed dev song")
    ap.add_argument("--quiet", action="store_true", help="only the summaries")
    args = ap.parse_args(argv)
    import librosa

    from robodance.audio.analysis import analyze

    warnings.filterwarnings("ignore")
    # Warm-up: librosa's numba JIT and our first call (and model load), not timed.
    warm = np.random.default_rng(0).standard_normal(SR * 5).astype(np.float32) * 0.1
    librosa.beat.beat_track(y=warm, sr=SR)
    analyze(warm, sample_rate_hz=SR)
    sets = [s.strip() for s in args.sets.split(",") if s.strip()]
    if "dev" in sets:
        try:
            import pretty_midi  # noqa: F401
            import tinysoundfont  # noqa: F401
        except ImportError:
            print("skipped dev set: pretty_midi/tinysoundfont not installed (pip install pretty_midi; "
                  "pip install --no-deps tinysoundfont==0.3.7)")
        else:
            run_set("dev (composed MIDI, tuning set)", dev_songs(args.dev_n, args.dev_seconds), quiet=args.quiet)
    if "openmsx" in sets:
        if not DATA.is_dir():
            print(f"skipped openmsx: beat benchmark data folder {DATA} is absent")
        else:
            run_set("openmsx (held-out test set)", openmsx_songs(args.seconds, args.limit), quiet=args.quiet)
    return 0


if __name__ == "__main__":
    sys.exit(main())
