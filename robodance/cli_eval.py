"""``robodance eval``: generate (or load) dances, compute the metrics, write a report.

    robodance eval SONG... [--seeds N] [--dance DIR] [--reference PATH...] [--out DIR] [--json]

Heavy modules are imported inside the handler so ``robodance --help`` stays fast.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from robodance.paths import user_path

EXIT_OK = 0

# the names of robodance.eval.run.CONTROLS (kept here so 'robodance --help' imports no metrics code;
# tests/test_cli.py checks they agree), and 'random', the old name of random_aligned
CONTROL_NAMES = ("half_beat", "random_aligned", "random_unaligned", "seam_none", "seam_blend", "seam_srm",
                 "seam_srm_all", "jitter", "still", "foot_slide", "robot_mirror", "robot_delay", "random")


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "eval", help="evaluate dances: beat alignment, FID/diversity, SSIM, foot contact (human and robot)",
        description="Generate dances for each SONG (or load saved ones with --dance), compute BAS "
                    "(Bailando and FACT conventions), Beat Hit Rate, FID_k/FID_g and Div_k/Div_g against "
                    "real reference clips, Diversity/Multimodality, SSIM, PFC and foot skating, on the "
                    "human dance and on the robot's motion, and write report.md/report.json/PNGs.")
    p.add_argument("songs", type=os.path.expanduser, nargs="*", metavar="SONG", help="audio files to dance to")
    p.add_argument("--seeds", type=int, default=1, help="dances per song, seeds 0..N-1 (default 1)")
    p.add_argument("--dance", action="append", type=user_path, default=[], metavar="DIR",
                   help="a folder written by 'robodance play --out DIR' (repeatable)")
    p.add_argument("--reference", nargs="+", type=user_path, default=None, metavar="PATH",
                   help="real reference motions (files or folders) for FID; "
                        "default: the dance clips in ../shared/data/motion when present")
    p.add_argument("--out", type=user_path, default=None, help="write report.md, report.json and PNG plots here")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--robot", type=os.path.expanduser, default=None,
                   help="robot profile for the SONGs' dances (default op3; a --dance folder names its own)")
    p.add_argument("--no-sim", action="store_true",
                   help="robot side from the commanded trajectory (base fixed) instead of the MuJoCo simulation")
    p.add_argument("--controls", nargs="+", default=[], choices=list(CONTROL_NAMES), metavar="CONTROL",
                   help="also score controls and ablations: half_beat (beats shifted by half a beat), "
                        "random_unaligned (random segments, not aligned to the music), random_aligned (random "
                        "retrieval, beat-warped; 'random' is the same), seam_none|seam_blend|seam_srm|seam_srm_all; "
                        "sensitivity controls (the pipeline's dances degraded): jitter (noise: FID_k, PFC, foot "
                        "skating), still (near-static: Div, FID, BAS), foot_slide (gliding feet: foot skating), "
                        "robot_mirror and robot_delay (robot motion mirrored / half a beat late: SSIM)")
    p.add_argument("--modern", action="store_true",
                   help="physically correct features (legacy=False) instead of the public code's quirks")
    p.add_argument("--fid-public", action="store_true",
                   help="FID as the public code computes it (np.cov with the eps fallback, reference windows "
                        "with a half-window hop, not mirrored) instead of Ledoit-Wolf covariances over a 1 s-hop, "
                        "mirrored reference")
    p.add_argument("--clip-s", type=float, default=20.0, help="feature clip per dance, seconds (protocol: 20)")
    p.add_argument("--hit-tolerance-s", type=float, default=0.1, help="Beat Hit Rate tolerance, seconds (0.1)")
    # ablation switches of the choreography stages (seed papers' Table 1/2)
    p.add_argument("--method", default=None, help="choreography method: rule, graph or random (ablation)")
    p.add_argument("--seam", default=None, help="seam treatment between segments: blend (default), none or srm (ablation)")
    p.add_argument("--no-beat-align", action="store_true", help="ablation: no temporal alignment to the beats")
    p.set_defaults(func=handler)
    return p


def _options(args):
    from robodance.pipeline import choreography_options

    return choreography_options(method=args.method, seam=args.seam, beat_align=not args.no_beat_align)


def handler(args) -> int:
    import sys

    from robodance.errors import InputError
    from robodance.eval.evaluate import EvalConfig
    from robodance.eval.report import (
        dumps,
        markdown_table,
        plot_beat_grid,
        plot_metrics_per_song,
        write_report,
    )
    from robodance.eval.run import run_eval

    import math

    from robodance.fileio import check_writable

    if args.clip_s is not None and not (math.isfinite(args.clip_s) and args.clip_s > 0):
        raise InputError(f"--clip-s must be a finite number of seconds > 0, got {args.clip_s}")
    if not (math.isfinite(args.hit_tolerance_s) and args.hit_tolerance_s > 0):
        raise InputError(f"--hit-tolerance-s must be a finite number of seconds > 0, got {args.hit_tolerance_s}")
    if args.out is not None:
        check_writable(args.out, what="--out", folder=True)
        # a folder written by 'play --out' has its own report.json (the dance's safety/sim
        # report): writing the eval report there would silently replace it
        if any((args.out / f).exists() for f in ("choreography.json", "poses.npz")):
            raise InputError(f"--out {str(args.out)!r} is a dance folder (it holds choreography.json or poses.npz, "
                             "written by 'robodance play --out'); its report.json would be replaced by the "
                             "evaluation report: give another folder")
        from robodance.fileio import refuse_foreign_files

        refuse_foreign_files(args.out, what="--out", ours={"report.md": "# robodance evaluation",
                                                           "report.json": {"config", "rows", "dances"}})
    for s in args.songs:
        if Path(s).is_dir():
            raise InputError(f"{s!r} is a folder, not a song; a dance folder written by 'robodance play --out' "
                             "is given with --dance DIR (repeat --dance for each)")
        if not Path(s).is_file():
            raise InputError(f"song file {s!r} does not exist")
    if args.dance and not args.songs:
        # a saved dance is made already, for the robot its choreography.json names: these would be ignored
        given = [o for o, v in (("--method", args.method), ("--seam", args.seam), ("--robot", args.robot),
                                ("--no-beat-align", args.no_beat_align or None)) if v is not None]
        if given:
            raise InputError(f"{', '.join(given)} {'chooses' if len(given) == 1 else 'choose'} how a new dance is "
                             "made, and the --dance folders hold dances made already (their choreography.json names "
                             "the robot); give SONGs to make new dances")
    config = EvalConfig(legacy=not args.modern, clip_s=args.clip_s, hit_tolerance_s=args.hit_tolerance_s,
                        fid_public=args.fid_public)

    def progress(stage: str) -> None:
        if not args.json:
            print(f"  {stage}...", file=sys.stderr, flush=True)

    report, pairs = run_eval(args.songs, seeds=args.seeds, dance_dirs=args.dance, robot=args.robot or "op3",
                             simulate=not args.no_sim, options=_options(args), controls=args.controls,
                             reference_paths=args.reference, config=config, progress=progress)
    figures: dict[str, bytes] = {}
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        seen, files = set(), set()
        from robodance.eval.robot_fk import scale_to_height

        for p in pairs:
            if p.song in seen:
                continue
            seen.add(p.song)
            robot = scale_to_height(p.robot_m, height_m=config.scale_robot_to_m) if p.robot_m is not None else None
            safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in p.song)
            # song names are unique (run.source_names) but "a/b" and "a_b" make one file name
            base, k = safe, 1
            while safe in files:
                k += 1
                safe = f"{base}_{k}"
            files.add(safe)
            figures[f"beats_{safe}.png"] = plot_beat_grid(
                human_m=p.human_m, human_fps=p.human_fps, beats_s=p.beats_s, robot_m=robot, robot_fps=p.robot_fps,
                title=f"{p.song} (seed {p.seed}): beat grid over motion speed")
        figures["metrics_per_song.png"] = plot_metrics_per_song(report)
        figures = {name: png for name, png in figures.items() if png is not None}
        md, js = write_report(args.out, report, figures=figures)
    if args.json:
        print(dumps(report))
    else:
        print(markdown_table(report))
        # which robot motion the robot rows are (report.md has it in its notes; the console too)
        src = [n for n in report.notes if n.startswith("robot side from ")]
        if src:
            print(src[0])
        if args.out is not None:
            print(f"wrote {md}, {js}" + (f" and {len(figures)} PNG plots" if figures else ""))
    return EXIT_OK
