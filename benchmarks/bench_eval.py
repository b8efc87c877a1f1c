"""Evaluation benchmark over the OpenMSX songs: pipeline vs half-beat and random controls.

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
    args = ap.parse_args(argv)
    if not MUSIC.is_dir():
        print(f"skipped: {MUSIC} is absent (shared data exists only on development machines)")
        return 0
    songs = sorted(MUSIC.glob("*.ogg"))[: args.songs]

    from robodance.eval.evaluate import EvalConfig
    from robodance.eval.report import markdown_table, plot_metrics_per_song, write_report
    from robodance.eval.run import (evaluate_pairs, generate_pairs, load_reference, random_options)
    from robodance.eval.report import build_report

    cfg = EvalConfig()
    t0 = time.perf_counter()
    pairs = generate_pairs(songs, seeds=args.seeds, robot=args.robot, simulate=args.sim)
    t_gen = time.perf_counter() - t0
    rand = generate_pairs(songs, seeds=args.seeds, robot=args.robot, simulate=args.sim, options=random_options())
    t1 = time.perf_counter()
    evals = evaluate_pairs(pairs, variant="pipeline", config=cfg)
    t_eval = time.perf_counter() - t1
    evals += evaluate_pairs(pairs, variant="half_beat", config=cfg, shift_fraction=0.5)
    evals += evaluate_pairs(rand, variant="random", config=cfg)
    ref = load_reference(None, config=cfg)
    rep = build_report(evals, reference=ref, config=cfg, notes=[
        f"{len(songs)} OpenMSX songs x {args.seeds} seeds, robot {args.robot}, "
        f"robot side from {'the simulation' if args.sim else 'the commanded trajectory (base fixed)'}.",
        "half_beat: same dances, beats shifted by half a beat; random: uniformly random library moves."])
    args.out.mkdir(parents=True, exist_ok=True)
    figs = [plot_metrics_per_song(args.out / "metrics_per_song.png", rep)]
    write_report(args.out, rep, figures=[f for f in figs if f is not None])
    print(markdown_table(rep))
    n = max(1, len(pairs))
    print(f"\ngeneration {t_gen / n:.2f} s/dance; metrics {t_eval / n:.3f} s/dance "
          f"(ratio metrics/generation {t_eval / max(t_gen, 1e-9):.3f}); report in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
