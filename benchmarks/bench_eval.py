"""Evaluation benchmark over the OpenMSX songs: pipeline vs controls and the seam ablation.

Rows: pipeline (default options); half_beat (same dances, beats shifted by half a
beat); random_aligned (random retrieval, still warped onto the beats); random_unaligned
(library segments chosen at random and not aligned to the music: method random, beat
alignment off); seam_none / seam_blend / seam_srm (the pipeline with each seam treatment;
the one equal to the default reuses the pipeline's dances).

    python benchmarks/bench_eval.py                       # all songs, 5 seeds, robot from the commanded trajectory
    python benchmarks/bench_eval.py --sim                 # robot side from the MuJoCo simulation (slow)
    python benchmarks/bench_eval.py --songs 3 --seeds 2   # a quick subset
    python benchmarks/bench_eval.py --sim-seeds 2         # FK for all seeds, plus the simulated side of seeds 0-1

The sensitivity controls (jitter, still, foot_slide, robot_mirror, robot_delay;
robodance.eval.controls) degrade the pipeline's own dances in one known way each, so a
metric that cannot tell half_beat or random segments apart shows it can see what it is
for. Every report states each row's seed-to-seed spread and which controls each metric
separates from the pipeline (|delta| > 2 x the larger spread).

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


def _report(out_dir: Path, evals, *, ref, cfg, notes, title: str):
    from robodance.eval.report import (
        build_report,
        markdown_table,
        plot_metrics_per_song,
        separated_summary,
        write_report,
    )

    t0 = time.perf_counter()
    rep = build_report(evals, reference=ref, config=cfg, notes=notes)
    t_rep = time.perf_counter() - t0
    out_dir.mkdir(parents=True, exist_ok=True)
    png = plot_metrics_per_song(rep)
    write_report(out_dir, rep, figures={"metrics_per_song.png": png} if png is not None else {})
    print(f"\n## {title}\n")
    print(markdown_table(rep))
    print("\nseparated from the pipeline (|delta| > 2 x spread):")
    for line in separated_summary(rep):
        print(f"  {line}")
    print(f"report (with spreads and |delta|/spread) in {out_dir}; built in {t_rep:.0f} s")
    return rep


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--songs", type=int, default=None, help="first N songs only (default: all)")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--sim", action="store_true", help="robot side from the simulation")
    ap.add_argument("--sim-seeds", type=int, default=0,
                    help="without --sim: also simulate the dances of the first N seeds and write a second "
                         "report (OUT/sim) with the simulated robot side (same dances, generated once)")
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
    from robodance.eval.run import (
        CONTROL_ALIASES,
        CONTROLS,
        DERIVED_CONTROLS,
        control_options,
        evaluate_control,
        evaluate_pairs,
        generate_variants,
        load_reference,
    )

    cfg = EvalConfig(ssim_sample_hz=args.ssim_hz, fid_public=args.fid_public)
    default = ChoreographyOptions()
    default_seam = default.seam + (" (all seams)" if default.srm_all_seams else "")
    controls = list(dict.fromkeys(CONTROL_ALIASES.get(c, c) for c in (args.controls or CONTROLS)))
    bad = [c for c in controls if c not in CONTROLS]
    if bad:
        ap.error(f"unknown control(s) {bad}; use {', '.join(CONTROLS)}")
    variants = {"pipeline": None}
    same = {c for c in controls if c not in DERIVED_CONTROLS and control_options(c) == default}
    for c in controls:
        if c not in DERIVED_CONTROLS and c not in same:
            variants[c] = control_options(c)
    timings: dict[str, float] = {}
    sims: dict = {}
    t0 = time.perf_counter()
    made = generate_variants(songs, seeds=args.seeds, robot=args.robot, simulate=args.sim, variants=variants,
                             timings=timings, sim_seeds=0 if args.sim else args.sim_seeds, sim_out=sims)
    t_gen = time.perf_counter() - t0 - timings.get("simulation", 0.0)
    for c in same:
        made[c] = made["pipeline"]
        if "pipeline" in sims:
            sims[c] = sims["pipeline"]
    ref = load_reference(None, config=cfg)
    runs = [("robot side: FK of the commanded trajectory" if not args.sim else "robot side: simulation",
             args.out, made, args.seeds, "the simulation" if args.sim else "the commanded trajectory (base fixed)")]
    if sims:
        runs.append((f"robot side: simulation (seeds 0..{args.sim_seeds - 1})", args.out / "sim", sims,
                     args.sim_seeds, "the MuJoCo simulation (free base)"))
    t_eval = {}
    for title, out_dir, pool, n_seeds, side_txt in runs:
        pairs = pool["pipeline"]
        t1 = time.perf_counter()
        evals = evaluate_pairs(pairs, variant="pipeline", config=cfg)
        t_eval[title] = (time.perf_counter() - t1) / max(1, len(pairs))
        notes = [(f"{len(songs)} OpenMSX songs x {n_seeds} seeds, robot {args.robot}, robot side from {side_txt}; "
                  f"pipeline = default options (seam {default_seam!r}); SSIM sampled at {args.ssim_hz:g} Hz.")]
        t2 = time.perf_counter()
        for c in controls:
            evals += evaluate_control(pairs, c, config=cfg, generated=pool)
            notes.append(f"{c}: {CONTROLS[c]}" + (" (same dances as pipeline)" if c in same else ""))
        t_ctrl = time.perf_counter() - t2
        _report(out_dir, evals, ref=ref, cfg=cfg, notes=notes, title=title)
        print(f"metrics {t_eval[title]:.3f} s/dance; controls evaluated in {t_ctrl:.0f} s")
    n = max(1, len(made["pipeline"]))
    n_all = max(1, n * len(variants))
    print(f"\ngeneration {t_gen / n_all:.2f} s/dance over {len(variants)} generated variants "
          f"({t_gen / max(1, len(songs)):.1f} s/song); metrics/generation per dance "
          f"{next(iter(t_eval.values())) / max(t_gen / n_all, 1e-9):.3f}")
    if "simulation" in timings:
        n_sim = sum(len(v) for k, v in sims.items() if k in variants)
        print(f"simulation (extra, seeds < {args.sim_seeds}): {timings['simulation']:.0f} s for {n_sim} dances "
              f"({timings['simulation'] / max(1, n_sim):.2f} s/dance, "
              f"{timings['simulation'] / max(1e-9, t_gen) * 100:.0f} % of the generation time)")
    print("seconds per stage: " + ", ".join(f"{k} {v:.0f}" for k, v in timings.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
