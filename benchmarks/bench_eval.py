"""Evaluation benchmark over the OpenMSX songs: pipeline vs controls and the seam ablation.

Rows: pipeline (default options); half_beat (same dances, beats shifted by half a
beat); random_aligned (random retrieval, still warped onto the beats); random_unaligned
(library segments chosen at random and not aligned to the music: method random, beat
alignment off); seam_none / seam_blend / seam_srm (the pipeline with each seam treatment;
the one equal to the default reuses the pipeline's dances).

    python benchmarks/bench_eval.py                       # all songs, 5 seeds, robot from the commanded trajectory
    python benchmarks/bench_eval.py --sim                 # robot side from the MuJoCo simulation (slow)
    python benchmarks/bench_eval.py --songs 3 --seeds 2   # a quick subset

Writes report.md/report.json/PNGs into --out (default /tmp/robodance-bench-eval) and
prints the table plus timing ratios (metric time per dance against generation time per
dance, both measured in this run). Needs ../shared/data/music/openmsx; exits with a
message when it is absent.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MUSIC = REPO.parent / "shared" / "data" / "music" / "openmsx"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--songs", type=int, default=None, help="first N songs only (default: all)")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--sim", action="store_true", help="robot side from the simulation")
    ap.add_argument("--robot", default="op3")
    ap.add_argument("--out", type=Path, default=Path("/tmp/robodance-bench-eval"))
    ap.add_argument("--ssim-hz", type=float, default=10.0,
                    help="SSIM frames per second (default 10, the metric's default; fewer is faster, same mean)")
    ap.add_argument("--fid-public", action="store_true",
                    help="FID as the public code (np.cov, half-window reference hop, no mirroring)")
    ap.add_argument("--controls", nargs="+", default=None,
                    help="controls to run (default: all of robodance.eval.run.CONTROLS)")
    args = ap.parse_args(argv)
    if not MUSIC.is_dir():
        print(f"skipped: {MUSIC} is absent (shared data exists only on development machines)")
        return 0
    songs = sorted(MUSIC.glob("*.ogg"))[: args.songs]

    from robodance.choreography import ChoreographyOptions
    from robodance.eval.evaluate import EvalConfig
    from robodance.eval.report import build_report, markdown_table, plot_metrics_per_song, write_report
    from robodance.eval.run import CONTROLS, control_options, evaluate_pairs, generate_variants, load_reference

    cfg = EvalConfig(ssim_sample_hz=args.ssim_hz, fid_public=args.fid_public)
    default = ChoreographyOptions()
    default_seam = default.seam + (" (all seams)" if default.srm_all_seams else "")
    controls = list(args.controls or CONTROLS)
    variants = {"pipeline": None}
    same = {c for c in controls if c != "half_beat" and control_options(c) == default}
    for c in controls:
        if c != "half_beat" and c not in same:
            variants[c] = control_options(c)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    made = generate_variants(songs, seeds=args.seeds, robot=args.robot, simulate=args.sim, variants=variants,
                             timings=timings)
    t_gen = time.perf_counter() - t0
    for c in same:
        made[c] = made["pipeline"]
    pairs = made["pipeline"]
    t1 = time.perf_counter()
    evals = evaluate_pairs(pairs, variant="pipeline", config=cfg)
    t_eval = time.perf_counter() - t1
    notes = [f"{len(songs)} OpenMSX songs x {args.seeds} seeds, robot {args.robot}, "
             f"robot side from {'the simulation' if args.sim else 'the commanded trajectory (base fixed)'}; "
             f"pipeline = default options (seam {default_seam!r}); SSIM sampled at {args.ssim_hz:g} Hz."]
    for c in controls:
        if c == "half_beat":
            evals += evaluate_pairs(pairs, variant="half_beat", config=cfg, shift_fraction=0.5)
        else:
            evals += evaluate_pairs(made[c], variant=c, config=cfg)
        notes.append(f"{c}: {CONTROLS[c]}" + (" (same dances as pipeline)" if c in same else ""))
    ref = load_reference(None, config=cfg)
    rep = build_report(evals, reference=ref, config=cfg, notes=notes)
    args.out.mkdir(parents=True, exist_ok=True)
    figs = [plot_metrics_per_song(args.out / "metrics_per_song.png", rep)]
    write_report(args.out, rep, figures=[f for f in figs if f is not None])
    print(markdown_table(rep))
    n = max(1, len(pairs))
    n_all = max(1, n * (len(variants)))
    print(f"\ngeneration {t_gen / n_all:.2f} s/dance over {len(variants)} generated variants "
          f"({t_gen / max(1, len(songs)):.1f} s/song); metrics {t_eval / n:.3f} s/dance "
          f"(ratio metrics/generation {t_eval / max(t_gen / len(variants), 1e-9):.3f}); report in {args.out}")
    print("generation seconds per variant: " + ", ".join(f"{k} {v:.0f}" for k, v in timings.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
