"""Beat-tracking benchmark: robodance's tracker against librosa's default beat_track.

Sets scored separately, every tracker in the same run:

* **dev** (tuning set): songs composed and rendered by
  :mod:`robodance.audio.synth_midi` (seeds 1000.., 60 s each, random tempi
  60-200 bpm, 4/4 3/4 6/8 2/4 5/4 12/8, swing, tempo steps and ramps, drum
  breaks, songs without drums) with exact beats from the tempo map. Needs the
  dev extra (pretty_midi, tinysoundfont); skipped when absent.
* **beatless** (with dev): sounds without a beat (free-time notes, whale-like
  glides, noise): beats per minute reported (should be ~0).
* **devx** (tuning set too): composed songs with the training extras of
  :func:`robodance.audio.synth_midi.draw_extras` (rubato, looser timing,
  arrangement sections), one in 3 with synthetic drums (seeds 2000..).
* **devs** (tuning set too): styled composed pieces
  (:func:`robodance.audio.synth_midi.compose_styled`: march, waltz, ragtime, swing,
  blues, boogie, 5/4 and 6/4 with phrase structure, melodies, pickups, tempo steps
  between sections, drumless pieces, endings with a ritardando and a held final
  chord), the styles in turn, seeds 3000.. (training uses seeds 200000..).
* **devr** (tuning set too): real compositions from the music21 corpus (string quartets, a rag,
  polonaises, songs, chorales, madrigals) rendered at their metronome marks, beats from the score
  (:mod:`real_scores`); out of the learned network's training distribution. Needs ``pip install
  music21`` (dev only: some corpus encodings restrict commercial use, so it is never training data).
* **devg** (tuning set too): game music written by people as MIDI (FreeDM tracks not in Freedoom,
  Planet Blupi), the first 120 s rendered through TimGM6mb like OpenMSX (:mod:`game_midi`); needs
  ``--game-midi FOLDER`` with the unpacked Debian packages.
* **openmsx** (held-out test set, never used for tuning or training): the
  OpenMSX renders in ../shared/data/music/openmsx (first 120 s of each song).

Per song and on average, for each tracker (default: ``robodance`` = the default
analysis (analysis.AUTO_TRACKER: the DSP tracker unless set to "learned" or "committee"), ``rd-learned`` = the learned tracker,
``rd-dsp`` = robodance's signal-processing tracker, ``rd-committee`` = the committee of both and librosa, ``librosa`` = librosa's
default beat_track): mir_eval F-measure (+-70 ms) and AMLt, whether the tempo
is an octave error (x2, x1/2, x3, x1/3) or other (e.g. 3:2), downbeat F-measure
(robodance only), and analysis time per minute of audio.

    python benchmarks/bench_beats.py [--sets dev,devx,devs,devr,devg,openmsx] [--limit N] [--seconds 120] [--dev-n 40]
        [--devr-n N] [--devr-soundfont SF2] [--game-midi FOLDER] [--quiet] [--save FILE.pkl]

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
RECORDINGS = Path(__file__).resolve().parents[2] / "shared" / "data" / "music" / "cc-recordings"
SR = 22050
DEV_SEED0 = 1000
DEVX_SEED0 = 2000
DEVS_SEED0 = 3000
BEATLESS_SEED0 = 5000


def _scores(ref: np.ndarray, est: np.ndarray) -> tuple[float, float]:
    import mir_eval

    r = mir_eval.beat.trim_beats(ref)
    e = mir_eval.beat.trim_beats(np.asarray(est, dtype=np.float64))
    f = mir_eval.beat.f_measure(r, e)
    amlt = mir_eval.beat.continuity(r, e)[3] if e.size > 1 else 0.0
    return float(f), float(amlt)


def _tempo_class(est_bpm: float, ref_bpm: float) -> str:
    """'ok' within 4 %, 'octave' for x2/x1/2/x3/x1/3, '3:2' for x3/2 and x2/3, '4:3' for x4/3 and x3/4, else 'other'."""
    if not np.isfinite(est_bpm) or est_bpm <= 0:
        return "none"
    r = est_bpm / ref_bpm
    if abs(r - 1) < 0.04:
        return "ok"
    for k in (2.0, 0.5, 3.0, 1 / 3):
        if abs(r / k - 1) < 0.04:
            return "octave"
    for k, label in ((1.5, "3:2"), (2 / 3, "3:2"), (4 / 3, "4:3"), (0.75, "4:3")):
        if abs(r / k - 1) < 0.04:
            return label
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


def devx_songs(n: int, seconds: float):
    """Yield (name, samples, beats, downbeats) of ``n`` composed songs with the training extras
    (rubato, looser timing, arrangement sections; one in 3 with synthetic drums), seeds DEVX_SEED0..."""
    from robodance.audio.synth_midi import make_song

    for k in range(n):
        seed = DEVX_SEED0 + k
        s = make_song(seed, duration_s=seconds, sample_rate_hz=SR, extras=True, synth_drums=(seed % 3 == 0))
        sp = s.spec
        name = f"synthx_{seed}_{sp.numerator}-{sp.denominator}_{sp.style}{'_rubato' if sp.rubato else ''}"
        yield name, s.samples, s.beats_s, s.downbeats_s


def devs_songs(n: int, seconds: float):
    """Yield (name, samples, beats, downbeats) of ``n`` styled composed pieces (synth_midi.compose_styled),
    the styles of synth_midi.STYLES in turn, seeds DEVS_SEED0..; one in 4 with synthetic drums."""
    from robodance.audio.synth_midi import STYLES, make_song

    for k in range(n):
        seed = DEVS_SEED0 + k
        s = make_song(seed, duration_s=seconds, sample_rate_hz=SR, style=STYLES[k % len(STYLES)],
                      synth_drums=(k % 4 == 3))
        sp = s.spec
        name = f"styled_{seed}_{sp.numerator}-{sp.denominator}_{sp.style}{'_end' if sp.end_s else ''}"
        yield name, s.samples, s.beats_s, s.downbeats_s


def _trackers(names: list[str]):
    """name -> callable(y) returning (beats_s, downbeats_s or None)."""
    import librosa

    from robodance.audio.analysis import analyze

    def rd(tracker):
        def f(y):
            a = analyze(y, sample_rate_hz=SR, tracker=tracker)
            return a.beats_s, a.downbeats_s
        return f

    def lr(y):
        return librosa.beat.beat_track(y=y, sr=SR, units="time")[1], None

    table = {"robodance": rd("auto"), "rd-learned": rd("learned"), "rd-dsp": rd("dsp"), "rd-committee": rd("committee"),
             "librosa": lr}
    return {n: table[n] for n in names}


def run_set(label: str, songs, *, trackers: dict, quiet: bool, save: dict | None = None) -> dict:
    """Score every tracker on ``songs``; with ``save``, keep each song's reference and tracker beats
    in it (``save[set label][song] = {"ref": ..., tracker: beats}``) for offline study."""
    import mir_eval

    names = list(trackers)
    print(f"\n=== {label} ===")
    if not quiet:
        print(f"{'song':30s} {'ref':>5s} | " + " | ".join(f"{n[:10]:>10s} {'bpm':>6s} {'F':>5s} {'AMLt':>5s} {'tempo':>6s}"
                                                   f" {'dbF':>5s}" for n in names))
    res = {n: [] for n in names}
    t = {n: 0.0 for n in names}
    total_s = 0.0
    for name, y, ref, ref_db in songs:
        total_s += y.size / SR
        ref_bpm = float(60.0 / np.median(np.diff(ref)))
        cells = []
        kept = {"ref": ref, "ref_db": ref_db}
        for n, fn in trackers.items():
            t0 = time.perf_counter()
            beats, downs = fn(y)
            t[n] += time.perf_counter() - t0
            kept[n] = np.asarray(beats, dtype=np.float64)
            f, amlt = _scores(ref, beats)
            db_f = (float(mir_eval.beat.f_measure(mir_eval.beat.trim_beats(ref_db), mir_eval.beat.trim_beats(downs)))
                    if downs is not None else float("nan"))
            bpm = _beats_tempo(beats)
            c = _tempo_class(bpm, ref_bpm)
            res[n].append((f, amlt, c, db_f))
            cells.append(f"{'':10s} {bpm:6.1f} {f:5.3f} {amlt:5.3f} {c:>6s} {db_f:5.3f}")
        if save is not None:
            save.setdefault(label.split()[0], {})[name] = kept
        if not quiet:
            print(f"{name[:30]:30s} {ref_bpm:5.0f} | " + " | ".join(cells), flush=True)
    n_songs = len(next(iter(res.values())))
    print(f"{label}: {n_songs} songs, {total_s / 60:.1f} min of audio")
    print(f"{'tracker':10s} {'mean F':>7s} {'mean AMLt':>9s} {'octave err':>10s} {'other err':>9s} {'(3:2 4:3)':>9s}"
          f" {'phase err':>9s} {'downbeat F':>10s} {'s/min audio':>11s} {'% of dur':>8s}")
    summary = {}
    for n in names:
        r = res[n]
        f = float(np.mean([x[0] for x in r]))
        amlt = float(np.mean([x[1] for x in r]))
        octv = float(np.mean([x[2] == "octave" for x in r]))
        oth = float(np.mean([x[2] not in ("ok", "octave") for x in r]))
        n32 = int(sum(x[2] == "3:2" for x in r))
        n43 = int(sum(x[2] == "4:3" for x in r))
        # Right tempo but the beats between the annotated ones (off-beat): F below 0.5 at tempo "ok".
        phase = float(np.mean([x[2] == "ok" and x[0] < 0.5 for x in r]))
        dbf = float(np.mean([x[3] for x in r]))
        summary[n] = (f, amlt)
        print(f"{n:10s} {f:7.3f} {amlt:9.3f} {octv:10.2f} {oth:9.2f} {f'({n32} {n43})':>9s} {phase:9.2f} {dbf:10.3f}"
              f" {t[n] / total_s * 60:11.3f} {t[n] / total_s * 100:7.2f}%")
    if "librosa" in summary:
        base = summary["librosa"]
        for n in names:
            if n != "librosa":
                fr = f"{summary[n][0] / base[0]:.2f}x" if base[0] > 1e-6 else "n/a"
                ar = f"{summary[n][1] / base[1]:.2f}x" if base[1] > 1e-6 else "n/a"
                tr = f"{t[n] / t['librosa']:.2f}x" if t["librosa"] > 1e-6 else "n/a"
                print(f"ratios {n}/librosa: F {fr}, AMLt {ar}, time {tr} (robodance time includes all features)")
    return summary


def run_beatless(n: int, seconds: float, *, trackers: dict) -> None:
    """Beats per minute each tracker reports on ``n`` sounds without a beat (synth_midi.make_beatless)."""
    from robodance.audio.synth_midi import make_beatless

    print(f"\n=== beatless sounds (free-time notes, whale-like glides, noise; seeds {BEATLESS_SEED0}..) ===")
    per = {name: [] for name in trackers}
    kinds = []
    for k in range(n):
        s = make_beatless(BEATLESS_SEED0 + k, duration_s=seconds, sample_rate_hz=SR)
        kinds.append(s.spec.style)
        for name, fn in trackers.items():
            beats, _ = fn(s.samples)
            per[name].append(len(beats) / (seconds / 60.0))
    print(f"{n} sounds ({', '.join(sorted(set(kinds)))}), {seconds:g} s each")
    print(f"{'tracker':10s} {'beats/min mean':>14s} {'median':>7s} {'share with > 10/min':>19s}")
    for name, v in per.items():
        v = np.asarray(v)
        print(f"{name:10s} {v.mean():14.1f} {np.median(v):7.1f} {np.mean(v > 10):19.2f}")


def plot_recordings(out: Path, *, seconds: float, trackers: list[str]) -> None:
    """Beats of each robodance tracker over the onset envelope of the real recordings (no annotations).

    Writes OUT/NAME.png (one panel per tracker, the first ``seconds`` s) and prints
    beat count, tempo and the median onset at the beats relative to the median
    onset overall (beats on onsets give a ratio well above 1).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from robodance.audio.analysis import analyze
    from robodance.audio.load import load_audio

    out.mkdir(parents=True, exist_ok=True)
    print(f"\n=== real recordings ({RECORDINGS.name}, first {seconds:g} s): plots in {out} ===")
    print(f"{'recording':40s} " + " ".join(f"{t:>10s} {'beats':>5s} {'bpm':>6s} {'on/med':>6s}" for t in trackers))
    for path in sorted(RECORDINGS.glob("*.ogg")):
        y, _ = load_audio(path, sample_rate_hz=SR)
        y = y[: int(seconds * SR)]
        fig, axes = plt.subplots(len(trackers), 1, figsize=(14, 2.6 * len(trackers)), sharex=True, squeeze=False)
        cells = []
        for ax, tr in zip(axes[:, 0], trackers):
            a = analyze(y, sample_rate_hz=SR, tracker=tr)
            env = a.onset_strength / max(float(a.onset_strength.max()), 1e-9)
            ax.plot(a.times_s, env, lw=0.6, color="0.3", label="onset envelope")
            if tr == "learned":
                from robodance.audio import beatnet

                act = beatnet.beat_activations(a.mel.astype(np.float64))
                ax.plot(a.times_s, act[0], lw=0.6, color="tab:green", label="beat activation")
                ax.legend(loc="upper right", fontsize=7)
            ax.vlines(a.beats_s, 0, 1, color="tab:red", lw=0.8, alpha=0.7)
            ax.vlines(a.downbeats_s, 0, 1, color="tab:blue", lw=1.6, alpha=0.8)
            ax.set_ylabel(tr)
            ax.set_title(f"{path.stem[:60]} - {tr}: {a.beats_s.size} beats, {a.tempo_bpm:.1f} bpm, "
                         f"{a.beats_per_bar}/bar", fontsize=9)
            fr = a.frame_rate_hz
            idx = np.clip(np.round(a.beats_s * fr).astype(int), 0, env.size - 1)
            near = np.array([env[max(0, i - 2):i + 3].max() for i in idx]) if idx.size else np.zeros(0)
            ratio = float(np.median(near) / max(np.median(env), 1e-9)) if near.size else float("nan")
            cells.append(f"{'':10s} {a.beats_s.size:5d} {a.tempo_bpm:6.1f} {ratio:6.2f}")
        axes[-1, 0].set_xlabel("time (s)")
        fig.tight_layout()
        fig.savefig(out / f"{path.stem[:40]}.png", dpi=80)
        plt.close(fig)
        print(f"{path.stem[:40]:40s} " + " ".join(cells), flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default="dev,devx,devs,devr,openmsx",
                    help="comma-separated: dev, devx, devs, devr, devg, openmsx")
    ap.add_argument("--limit", type=int, default=0, help="only the first N OpenMSX songs (quick run)")
    ap.add_argument("--seconds", type=float, default=120.0, help="analyse the first S seconds of each OpenMSX song")
    ap.add_argument("--dev-n", type=int, default=40, help="number of composed dev songs")
    ap.add_argument("--dev-seconds", type=float, default=60.0, help="length of each composed dev song")
    ap.add_argument("--devx-n", type=int, default=20, help="number of composed dev songs with the training extras")
    ap.add_argument("--devs-n", type=int, default=40, help="number of styled composed dev pieces")
    ap.add_argument("--beatless-n", type=int, default=12, help="number of beatless dev sounds")
    ap.add_argument("--devr-n", type=int, default=0, help="only the first N real scores of dev-r (0: all)")
    ap.add_argument("--devr-soundfont", type=Path, default=None, metavar="SF2",
                    help="render dev-r through this General MIDI font (.sf2 or .sf3), or 'chip' (the sound-chip "
                         "renderer), instead of TimGM6mb (other timbres)")
    ap.add_argument("--game-midi", type=Path, default=None, metavar="FOLDER",
                    help="folder with the unpacked freedm, freedoom and planetblupi-music-midi packages (dev-g)")
    ap.add_argument("--quiet", action="store_true", help="only the summaries")
    ap.add_argument("--save", type=Path, default=None, metavar="FILE.pkl",
                    help="also save the reference and tracker beats of every dev-r, dev-g and OpenMSX song (pickle)")
    ap.add_argument("--trackers", default="robodance,rd-dsp,librosa",
                    help="comma-separated from: robodance (default analysis), rd-learned, rd-dsp, rd-committee, librosa")
    ap.add_argument("--plot-recordings", type=Path, default=None, metavar="DIR",
                    help="also plot learned and DSP beats over the onset envelope of the real recordings into DIR")
    args = ap.parse_args(argv)
    sets = [s.strip() for s in args.sets.split(",") if s.strip()]
    from robodance.audio.synth_midi import soundfont_available

    if args.devr_soundfont is not None and not soundfont_available(args.devr_soundfont):
        ap.error(f"--devr-soundfont {args.devr_soundfont}: no such file")
    if "devg" in sets and args.game_midi is None:
        ap.error("--sets devg needs --game-midi FOLDER (see benchmarks/game_midi.py)")
    if args.devr_soundfont is not None and "devr" not in sets:
        ap.error("--devr-soundfont renders dev-r: add devr to --sets")
    import librosa

    from robodance.audio.analysis import analyze

    warnings.filterwarnings("ignore")
    # Warm-up: librosa's numba JIT and our first call (and model load), not timed.
    warm = np.random.default_rng(0).standard_normal(SR * 5).astype(np.float32) * 0.1
    librosa.beat.beat_track(y=warm, sr=SR)
    analyze(warm, sample_rate_hz=SR)
    trackers = _trackers([t.strip() for t in args.trackers.split(",") if t.strip()])
    if "dev" in sets or "devx" in sets or "devs" in sets:
        try:
            import pretty_midi  # noqa: F401
            import tinysoundfont  # noqa: F401
        except ImportError:
            print("skipped dev set: pretty_midi/tinysoundfont not installed (pip install pretty_midi; "
                  "pip install --no-deps tinysoundfont==0.3.7)")
        else:
            if "dev" in sets:
                run_set("dev (composed MIDI, tuning set)", dev_songs(args.dev_n, args.dev_seconds),
                        trackers=trackers, quiet=args.quiet)
                run_beatless(args.beatless_n, 30.0, trackers=trackers)
            if "devx" in sets:
                run_set("dev-x (composed MIDI with rubato, loose timing, sections, synthetic drums; tuning set)",
                        devx_songs(args.devx_n, args.dev_seconds), trackers=trackers, quiet=args.quiet)
            if "devs" in sets:
                run_set("dev-s (styled composed pieces: march, waltz, ragtime, swing, blues, boogie, 5/4, 6/4; "
                        "tuning set)", devs_songs(args.devs_n, args.dev_seconds), trackers=trackers,
                        quiet=args.quiet)
    save = {} if args.save is not None else None
    if "devr" in sets:
        try:
            import music21  # noqa: F401
            import pretty_midi  # noqa: F401
            import tinysoundfont  # noqa: F401
        except ImportError:
            print("skipped dev-r: music21/tinysoundfont not installed (pip install music21 pretty_midi; "
                  "pip install --no-deps tinysoundfont==0.3.7)")
        else:
            from real_scores import devr_songs

            font = f", through {args.devr_soundfont.name}" if args.devr_soundfont else ""
            run_set(f"dev-r (real compositions from the music21 corpus, rendered{font}; tuning set)",
                    devr_songs(args.dev_seconds, SR, args.devr_n, soundfont=args.devr_soundfont),
                    trackers=trackers, quiet=args.quiet, save=save)
    if "devg" in sets:
        from game_midi import devg_songs, source_files

        try:
            source_files(args.game_midi)
        except FileNotFoundError as e:
            ap.error(str(e))
        run_set("dev-g (game music written as MIDI by people: FreeDM, Planet Blupi; rendered like OpenMSX; "
                "tuning set)", devg_songs(args.game_midi, args.seconds, SR), trackers=trackers, quiet=args.quiet,
                save=save)
    if "openmsx" in sets:
        if not DATA.is_dir():
            print(f"skipped openmsx: beat benchmark data folder {DATA} is absent")
        else:
            run_set("openmsx (held-out test set)", openmsx_songs(args.seconds, args.limit), trackers=trackers,
                    quiet=args.quiet, save=save)
    if save is not None:
        import pickle

        from robodance.fileio import atomic_write_bytes

        atomic_write_bytes(args.save, pickle.dumps(save))
    if args.plot_recordings is not None:
        if not RECORDINGS.is_dir():
            print(f"skipped recordings: {RECORDINGS} is absent")
        else:
            from robodance.audio import beatnet

            trs = (["learned"] if beatnet.load_model() is not None else []) + ["dsp"]
            plot_recordings(args.plot_recordings, seconds=60.0, trackers=trs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
