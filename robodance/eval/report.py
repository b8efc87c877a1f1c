"""Evaluation report: Markdown + JSON tables, PNG plots.

Rows are (variant, side): variant is "pipeline" or a control of
:data:`robodance.eval.run.CONTROLS` ("half_beat": the same dances scored against beats
moved by half a beat; "random_aligned" / "random_unaligned": library segments chosen at
random, warped onto the beats or not aligned at all; "seam_none" / "seam_blend" /
"seam_srm": the seam ablation), side is "human" (the choreography on the canonical skeleton) or "robot"
(FK of the robot's motion, scaled to human height). The reference ("GT") row comes
from the real clips. Caveats that make absolute numbers incomparable with published
ones are written into the report itself.
"""

from __future__ import annotations

import io
import json
import logging
import math
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robodance.eval.evaluate import (
    DanceEval,
    EvalConfig,
    ReferenceFeatures,
    config_dict,
    reference_row,
    separation,
    set_metrics,
    set_spread,
)

log = logging.getLogger(__name__)

#: (key, column header, format)
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ("bas_bailando", "BAS (Bailando) ↑", "{:.4f}"),
    ("bas_fact", "BAS (FACT) ↑", "{:.4f}"),
    ("beat_hit_rate", "Beat Hit Rate ↑", "{:.1%}"),
    ("beat_coverage", "Beat Coverage", "{:.2f}"),
    ("fid_k", "FID_k ↓", "{:.2f}"),
    ("fid_g", "FID_g ↓", "{:.2f}"),
    ("div_k", "Div_k →", "{:.2f}"),
    ("div_g", "Div_g →", "{:.2f}"),
    ("diversity_seed000", "Diversity (Wang 2024) ↑", "{:.2f}"),
    ("multimodality", "Multimodality ↑", "{:.2f}"),
    ("ssim_front", "SSIM front ↑", "{:.3f}"),
    ("ssim_side", "SSIM side ↑", "{:.3f}"),
    ("pfc", "PFC ↓", "{:.3f}"),
    ("foot_skating", "Foot skating ↓", "{:.3f}"),
)

#: a control is "separated" from the pipeline on a metric when |Δ| > this x the spread
SEPARATION_FACTOR = 2.0

REFERENCE_CAVEAT_DEFAULT = ("Reference set: the real clips listed below (about 82 s of dance, 63 s of it one "
                            "Bandai clip),")
REFERENCE_CAVEAT_GIVEN = "Reference set: the motions given with --reference (listed below),"
REFERENCE_CAVEAT_COMMON = (
    "cut into overlapping windows and (unless fid_public) mirrored left-right; the windows are strongly "
    "correlated, so FID uses Ledoit-Wolf shrunk covariances (unless fid_public) and the reference row's "
    "FID columns give the reference's own split-half FID (first half of each clip against the second): "
    "the floor a generated set cannot be expected to beat.")
#: Fewer reference windows than this: FID against the set is not to be trusted (a note says so).
MIN_REFERENCE_WINDOWS = 30

#: The caveats every report gives; the reference set's own comes second (EvalReport.caveats).
CAVEATS = (
    ("Features go through robodance's 19-joint skeleton mapped onto SMPL-24 "
     "(robodance.eval.smpl: belly/spine/collars interpolated, hands extrapolated): absolute "
     "FID_k/FID_g/Div numbers are NOT comparable to published AIST++ numbers; compare rows of "
     "this report only."),
    ("Robot rows: forward kinematics of the robot's motion, keypoints scaled uniformly to the "
     "human standing height for FID/Div/PFC/skating; BAS and Beat Hit Rate are scale-free; "
     "SSIM compares each skeleton normalised by its own height."),
    "PFC depends strongly on clip length (EDGE defines it on 5 s clips): these are whole dances.",
    ("Beat Hit Rate is a percentage in the tables and a fraction (0-1) in report.json. Beat Coverage = "
     "motion beats / music beats (Dancing2Music): above 1 when the dance has more speed minima than the "
     "music has beats."),
    ("FID, Div and Diversity are set statistics: they need 2 or more dances in a row (\"–\" otherwise) "
     "and are noisy for a handful; the benchmark uses 31 songs x 5 seeds."),
    ("BAS (Bailando) averages over music beats (rewards many speed minima); BAS (FACT) over "
     "motion beats. They are different metrics and must not be compared with each other."),
)


@dataclass(frozen=True, eq=False)
class EvalReport:
    """Aggregated tables of one evaluation run."""

    config: EvalConfig
    rows: dict[str, dict[str, dict[str, float]]]          # variant -> side -> metric -> value
    reference: dict[str, float] | None
    reference_names: tuple[str, ...]
    dances: tuple[DanceEval, ...]
    notes: tuple[str, ...] = ()
    #: variant -> side -> metric -> seed-to-seed spread (evaluate.set_spread)
    spread: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)
    #: variant -> side -> metric -> "seeds" | "songs-bootstrap"
    spread_method: dict[str, dict[str, dict[str, str]]] = field(default_factory=dict)
    #: control -> side -> metric -> {delta, spread, ratio, separated} against the pipeline row
    separation: dict[str, dict[str, dict[str, dict]]] = field(default_factory=dict)
    separation_factor: float = SEPARATION_FACTOR
    reference_default: bool = True      # the built-in reference clips (False: --reference)

    def caveats(self) -> list[str]:
        """The report's caveats, the reference one describing the set actually used."""
        if self.reference is None:
            ref = "Reference set: none (see the notes): FID_k, FID_g, Div_k and Div_g are not computed."
        else:
            ref = (REFERENCE_CAVEAT_DEFAULT if self.reference_default else REFERENCE_CAVEAT_GIVEN) + " " \
                + REFERENCE_CAVEAT_COMMON
        return [CAVEATS[0], ref, *CAVEATS[1:]]

    def to_json(self) -> dict:
        def num(v):
            if isinstance(v, (float, np.floating)):
                return None if not math.isfinite(float(v)) else round(float(v), 6)
            return v

        def clean(d):
            return {k: num(v) for k, v in d.items()}

        return {
            "config": config_dict(self.config),
            "rows": {var: {side: clean(m) for side, m in sides.items()} for var, sides in self.rows.items()},
            "reference": clean(self.reference) if self.reference else None,
            "reference_clips": list(self.reference_names),
            "dances": [
                {"song": d.song, "seed": d.seed, "variant": d.variant, "robot_source": d.robot_source,
                 "robot_name": d.robot_name, "choreography": d.choreography,
                 "human": clean(d.human.summary()),
                 "robot": clean(d.robot.summary()) if d.robot else None,
                 "ssim": clean(d.ssim)}
                for d in self.dances
            ],
            "spread": {var: {side: clean(m) for side, m in sides.items()} for var, sides in self.spread.items()},
            "spread_method": self.spread_method,
            "separation_factor": self.separation_factor,
            "separation": {var: {side: {k: clean(v) for k, v in ms.items()} for side, ms in sides.items()}
                           for var, sides in self.separation.items()},
            "caveats": self.caveats(),
            "notes": list(self.notes),
        }


def build_report(dances: Sequence[DanceEval], *, reference: ReferenceFeatures | None,
                 config: EvalConfig = EvalConfig(), notes: Sequence[str] = (),  # noqa: B008
                 reference_default: bool = True) -> EvalReport:
    """Aggregate per-variant, per-side metrics over ``dances``."""
    rows: dict[str, dict[str, dict[str, float]]] = {}
    spread: dict[str, dict[str, dict[str, float]]] = {}
    method: dict[str, dict[str, dict[str, str]]] = {}
    for var in dict.fromkeys(d.variant for d in dances):
        sub = [d for d in dances if d.variant == var]
        sides = ["human"] + (["robot"] if any(d.robot is not None for d in sub) else [])
        rows[var], spread[var], method[var] = {}, {}, {}
        for side in sides:
            rows[var][side] = set_metrics(sub, side=side, reference=reference, config=config)
            spread[var][side], method[var][side] = set_spread(sub, side=side, reference=reference, config=config)
    sep: dict[str, dict[str, dict[str, dict]]] = {}
    if "pipeline" in rows:
        for var, sides in rows.items():
            if var == "pipeline":
                continue
            sep[var] = {side: separation(rows["pipeline"][side], m, spread["pipeline"][side], spread[var][side],
                                         factor=SEPARATION_FACTOR)
                        for side, m in sides.items() if side in rows["pipeline"]}
    notes = list(notes)
    for var in rows:
        # the beat metrics average only the dances whose songs have music beats; the row's n counts all
        n = sum(1 for d in dances if d.variant == var)
        k = sum(1 for d in dances if d.variant == var and d.human.beat_hit.n_music_beats > 0)
        if k < n:
            notes.append(f"{var}: {n - k} of its {n} dances have no music beat in their span, where BAS and Beat Hit "
                         "Rate are undefined; " + (f"those columns average the other {k}" if k else
                                                   "so those columns are empty"))
        if n < 2 and var == "pipeline":
            notes.append(f"{var}: one dance; FID, Div and Diversity need two or more (give --seeds 2 or more songs)")
    if reference is None:
        notes.append("no reference motions: FID_k, FID_g, Div_k and Div_g are not computed, and Diversity / "
                     "Multimodality normalise the features over the generated dances themselves")
    elif len(reference.kinetic) < MIN_REFERENCE_WINDOWS:
        notes.append(f"the reference set has only {len(reference.kinetic)} feature windows (fewer than "
                     f"{MIN_REFERENCE_WINDOWS}): FID against it is not to be trusted, and its split-half floor "
                     "may not be computable (\"–\")")
    return EvalReport(
        config=config, rows=rows,
        reference=reference_row(reference, config) if reference is not None else None,
        reference_names=reference.names if reference is not None else (),
        dances=tuple(dances), notes=tuple(notes), spread=spread, spread_method=method, separation=sep,
        reference_default=reference_default,
    )


def _fmt(v, fmt: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return fmt.format(v)


def markdown_table(report: EvalReport) -> str:
    """The main table: one row per (variant, side) plus the reference row."""
    head = "| variant | side | n | " + " | ".join(c[1] for c in COLUMNS) + " |"
    sep = "|---|---|---|" + "---|" * len(COLUMNS)
    lines = [head, sep]
    if report.reference:
        r = report.reference
        lines.append("| reference (real clips; FID = split-half floor) | human | " + f"{int(r['n_dances'])} | "
                     + " | ".join(_fmt(r.get(k), f) for k, _, f in COLUMNS) + " |")
    for var, sides in report.rows.items():
        for side, m in sides.items():
            sep = report.separation.get(var, {}).get(side, {})
            cells = [_fmt(m.get(k), f) + (" ✓" if sep.get(k, {}).get("separated") else "") for k, _, f in COLUMNS]
            lines.append(f"| {var} | {side} | {int(m.get('n_dances', 0))} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def spread_table(report: EvalReport) -> str:
    """Seed-to-seed spread of each row (the ± of the main table) and how it was estimated."""
    cols = [c for c in COLUMNS if c[0] != "beat_coverage"]
    head = "| variant | side | spread of | " + " | ".join(c[1] for c in cols) + " |"
    lines = [head, "|---|---|---|" + "---|" * len(cols)]
    for var, sides in report.spread.items():
        for side, sp in sides.items():
            meth = sorted(set(report.spread_method.get(var, {}).get(side, {}).values()))
            lines.append(f"| {var} | {side} | {'/'.join(meth) or '–'} | "
                         + " | ".join(_fmt(sp.get(k), f) for k, _, f in cols) + " |")
    return "\n".join(lines)


def separation_table(report: EvalReport) -> str:
    """|Δ| / spread of every control against the pipeline, ✓ where above the factor."""
    cols = [c for c in COLUMNS if c[0] != "beat_coverage"]
    head = "| control | side | " + " | ".join(c[1].rstrip(" ↑↓→") for c in cols) + " |"
    lines = [head, "|---|---|" + "---|" * len(cols)]
    for var, sides in report.separation.items():
        for side, sep in sides.items():
            cells = []
            for k, _, _ in cols:
                v = sep.get(k)
                if v is None or v.get("separated") is None:
                    cells.append("–")
                else:
                    r = v["ratio"]
                    txt = "inf" if r == float("inf") else f"{r:.1f}"
                    cells.append(f"{txt}{' ✓' if v['separated'] else ''}")
            lines.append(f"| {var} | {side} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def separated_summary(report: EvalReport) -> list[str]:
    """One line per (control, side): the metrics that separate it from the pipeline."""
    names = {k: h.rstrip(" ↑↓→") for k, h, _ in COLUMNS}
    out = []
    for var, sides in report.separation.items():
        for side, sep in sides.items():
            yes = [names.get(k, k) for k, v in sep.items() if v.get("separated")]
            computable = any(v.get("separated") is not None for v in sep.values())
            out.append(f"{var} / {side}: " + (", ".join(yes) if yes else "nothing separated" if computable else
                                              "not computable (no spread: it needs 2+ seeds or 2+ songs)"))
    return out


def to_markdown(report: EvalReport, *, figures: Sequence[str] = ()) -> str:
    c = report.config
    out = ["# robodance evaluation", ""]
    fid_txt = ("FID as the public code (np.cov, half-window reference hop, no mirroring)" if c.fid_public else
               f"FID with Ledoit-Wolf covariances, reference hop {c.reference_hop_s:g} s"
               + (", mirrored reference" if c.reference_mirror else ""))
    out.append(f"Settings: legacy={c.legacy} (public-code quirks {'on' if c.legacy else 'off'}), {fid_txt}, "
               f"feature clip {c.clip_s} s, Beat Hit Rate tolerance ±{c.hit_tolerance_s} s, "
               f"BAS σ = 0.05 s, SSIM {c.ssim_size_px} px at {c.ssim_sample_hz} Hz.")
    out += ["", markdown_table(report), ""]
    if report.separation:
        out.append(f"✓: the control differs from the pipeline row (same side) by more than "
                   f"{report.separation_factor:g} x the larger of the two rows' spreads (below).")
        out += ["", "## Separation from the pipeline", "",
                (f"|Δ| / spread per metric (✓ above {report.separation_factor:g}). Spread: the standard "
                 "deviation over seeds of the metric computed on one seed's dances alone (a set 1/n_seeds the "
                 "size: conservative); Multimodality, and every metric of a one-seed run, use a bootstrap over "
                 "songs instead."), "", separation_table(report), ""]
        out += [f"- {s}" for s in separated_summary(report)]
        out += ["", "### Seed-to-seed spread", "", spread_table(report), ""]
    out.append("## Caveats")
    out += [f"- {s}" for s in report.caveats()]
    if report.notes:
        out += ["", "## Notes"] + [f"- {s}" for s in report.notes]
    if report.reference_names:
        out += ["", f"Reference windows ({len(report.reference_names)}): " + ", ".join(report.reference_names)]
    out += ["", "## Per dance", "",
            ("| song | seed | variant | BAS (Bailando) human/robot | BAS (FACT) human/robot | "
             "Beat Hit Rate human/robot | SSIM front/side |"), "|---|---|---|---|---|---|---|"]
    for d in report.dances:
        r = d.robot
        out.append(
            f"| {d.song} | {d.seed} | {d.variant} | {_fmt(d.human.bas_bailando, '{:.3f}')} / "
            f"{_fmt(r.bas_bailando if r else None, '{:.3f}')} | {_fmt(d.human.bas_fact, '{:.3f}')} / "
            f"{_fmt(r.bas_fact if r else None, '{:.3f}')} | {_fmt(d.human.beat_hit.hit_rate, '{:.1%}')} / "
            f"{_fmt(r.beat_hit.hit_rate if r else None, '{:.1%}')} | {_fmt(d.ssim.get('front'), '{:.3f}')} / "
            f"{_fmt(d.ssim.get('side'), '{:.3f}')} |")
    if figures:
        out += ["", "## Figures", ""] + [f"![{Path(f).stem}]({Path(f).name})" for f in figures]
    return "\n".join(out) + "\n"


# ------------------------------------------------------------------ plots

def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return buf.getvalue()


def plot_beat_grid(*, human_m: np.ndarray, human_fps: float, beats_s: np.ndarray,
                   robot_m: np.ndarray | None = None, robot_fps: float | None = None, title: str = "",
                   window_s: float = 20.0) -> bytes | None:
    """PNG bytes: the music beat grid over the motion speed (mean joint speed, smoothed as
    Bailando does) with the detected kinematic beats; human and robot; the first ``window_s``
    seconds of the dance (all of a shorter one). None without matplotlib."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log.warning("matplotlib is not installed: no PNG plots (pip install matplotlib)")
        return None
    from scipy.ndimage import gaussian_filter1d

    from robodance.eval.beats import (
        BAILANDO_SMOOTH_S,
        kinematic_beats,
        mean_joint_speed,
    )

    fig, ax = plt.subplots(figsize=(11, 3.2), dpi=100)
    series = [("human", human_m, human_fps, "tab:blue")]
    if robot_m is not None and robot_fps:
        series.append(("robot (scaled to human height)", robot_m, robot_fps, "tab:orange"))
    for label, pos, fps, col in series:
        n = min(pos.shape[0], int(window_s * fps) + 1)
        p = np.asarray(pos[:n], dtype=np.float64)
        s = gaussian_filter1d(mean_joint_speed(p), BAILANDO_SMOOTH_S * fps) * fps
        t = (np.arange(s.size) + 0.5) / fps
        ax.plot(t, s, color=col, lw=1.2, label=f"{label} speed")
        kb = (kinematic_beats(p, fps=fps) + 0.5) / fps
        ax.plot(kb, np.interp(kb, t, s), "v", color=col, ms=5, label=f"{label} kinematic beats")
    dance_s = (human_m.shape[0] - 1) / float(human_fps)
    shown = min(float(window_s), dance_s)
    beats = np.asarray(beats_s, dtype=np.float64)
    for b in beats[beats <= shown]:
        ax.axvline(b, color="0.6", lw=0.6, zorder=0)
    ax.set_xlim(0, shown)
    span = f"the first {shown:g} s of the {dance_s:.1f} s dance" if shown < dance_s else f"the whole {dance_s:.1f} s dance"
    grid = "grey lines: music beats" if beats.size else "no music beats found in the song"
    ax.set_xlabel(f"time (s), {span}; {grid}")
    ax.set_ylabel("mean joint speed (m/s)")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=7, ncol=2)
    fig.tight_layout()
    return _png(fig)


def plot_metrics_per_song(report: EvalReport, *, variant: str = "pipeline") -> bytes | None:
    """PNG bytes: BAS (Bailando), BAS (FACT) and Beat Hit Rate per song, human vs robot
    (a metric undefined for a song, e.g. without music beats, is labelled so: its empty bar is not a 0)."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log.warning("matplotlib is not installed: no PNG plots (pip install matplotlib)")
        return None
    ds = [d for d in report.dances if d.variant == variant]
    songs = list(dict.fromkeys(d.song for d in ds))
    if not songs:
        return None
    metrics = (("bas_bailando", "BAS (Bailando)"), ("bas_fact", "BAS (FACT)"), ("beat_hit_rate", "Beat Hit Rate"))
    fig, axes = plt.subplots(1, 3, figsize=(12, 0.35 * len(songs) + 2.1), dpi=100, sharey=True)
    y = np.arange(len(songs))
    for ax, (key, name) in zip(axes, metrics):
        for k, (side, col) in enumerate((("human", "tab:blue"), ("robot", "tab:orange"))):
            vals = []
            for s in songs:
                ms = [getattr(d, side) for d in ds if d.song == s and getattr(d, side) is not None]
                v = [m.summary()[key] for m in ms]
                v = [x for x in v if x is not None and math.isfinite(x)]
                vals.append(np.mean(v) if v else np.nan)
            ax.barh(y + (k - 0.5) * 0.38, vals, height=0.38, color=col, label=side)
            for yi, v in zip(y, vals):
                if k == 0 and not np.isfinite(v):
                    ax.text(0.02, yi, "undefined (no beats)", va="center", fontsize=7, color="0.4")
        ax.set_title(name, fontsize=9)
        ax.set_xlim(0, 1)
    axes[0].set_yticks(y, [s[:28] for s in songs], fontsize=7)
    axes[0].set_ylim(len(songs) - 0.5, -0.5)      # first song on top; rows without bars keep their room
    axes[-1].legend(fontsize=7, loc="lower right")
    n_seeds = len({d.seed for d in ds})
    fig.suptitle(f"Beat metrics per song: {variant} dances, human skeleton and robot, mean over "
                 f"{n_seeds} seed{'s' if n_seeds != 1 else ''}", fontsize=10)
    fig.tight_layout()
    return _png(fig)


def _listed_figures(md: Path) -> list[str]:
    """The plot file names an earlier ``report.md`` lists under its Figures heading (none when
    there is no such report): a new report in the folder removes the ones it does not write."""
    try:
        text = md.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return []
    _, _, tail = text.partition("\n## Figures\n")
    # the names cli_eval writes: letters and digits of any script, "-" and "_" (never a path)
    return re.findall(r"^!\[[^\]\n]*\]\(([\w\-]+\.png)\)$", tail, flags=re.MULTILINE)


def write_report(out_dir: Path, report: EvalReport, *, figures: Mapping[str, bytes] = {}) -> tuple[Path, Path]:  # noqa: B006
    """Write ``report.md``, ``report.json`` and the PNG ``figures`` (file name -> bytes) into
    ``out_dir`` (must exist) as one set (fileio.atomic_write_files): a Ctrl-C or a full disk
    leaves the old report whole, never a truncated plot beside it. Then the plots the folder's
    earlier report listed and this one does not write are removed (other files are left alone).
    Returns the two report paths."""
    from robodance.fileio import atomic_write_files, json_bytes

    md = out_dir / "report.md"
    js = out_dir / "report.json"
    files = {out_dir / name: data for name, data in figures.items()}
    files[md] = to_markdown(report, figures=list(figures)).encode("utf-8")
    files[js] = json_bytes(report.to_json())
    stale = [out_dir / name for name in _listed_figures(md) if name not in figures]
    atomic_write_files(files)
    for path in stale:             # an earlier run's plots of other songs no longer beside this report
        try:
            if any(os.path.samefile(path, new) for new in files):
                continue           # the same file under another case (macOS, Windows): just written
            path.unlink()
        except FileNotFoundError:
            pass
        except OSError as e:
            log.warning("could not remove the earlier report's plot %s: %s", path, e.strerror)
    return md, js


def dumps(report: EvalReport) -> str:
    return json.dumps(report.to_json(), indent=2, ensure_ascii=False)
