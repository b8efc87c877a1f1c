"""Per-dance and per-set evaluation: every metric on the human dance and on the robot.

    m = evaluate_motion(poses_m, fps=50.0, beats_s=beats)            # one motion
    d = evaluate_dance(human=..., robot=..., beats_s=..., song=..., seed=...)
    s = evaluate_set([d, ...], reference=reference_features(...))    # FID, Div, MM

A *motion* is a canonical-skeleton array (T, 19, 3) at a frame rate. A *dance* pairs
the human-skeleton choreography with the robot's motion (FK of the simulated or
commanded joint angles, :mod:`robodance.eval.robot_fk`) on the same clock, so each
metric appears twice and the cost of retargeting, limits and physics is visible.

Settings that change numbers live in :class:`EvalConfig` and are written into every
report; never compare rows made with different settings.
"""

from __future__ import annotations

import logging
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from robodance.errors import InputError
from robodance.eval import beats as B
from robodance.eval import distribution as D
from robodance.eval import physics as P
from robodance.eval.features import MotionFeatures, motion_features
from robodance.eval.ssim import skeleton_ssim

log = logging.getLogger(__name__)

HUMAN_HEIGHT_M = 1.7


@dataclass(frozen=True)
class EvalConfig:
    """Everything that changes a number. Written into every report."""

    legacy: bool = True            # reproduce the public code's quirks (dance-metrics.md §7)
    clip_s: float | None = 20.0    # features on the first clip_s s of each dance (protocol: 20 s)
    hit_tolerance_s: float = 0.1   # Beat Hit Rate alignment tolerance (seed papers leave it open)
    ssim_sample_hz: float = 10.0   # SSIM frames per second
    ssim_size_px: int = 64
    diversity_samples: int = 40    # seed 000 Diversity: dances sampled
    fid_eps: float = 1e-5          # Bailando's εI fallback
    # FID/Div as the public code computes them (np.cov + εI fallback, z-scores dividing by
    # std + 1e-10, reference windows with a half-window hop, no mirroring); False: Ledoit-Wolf
    # covariances, a std floor for reference columns that never vary, reference_hop_s, mirroring
    fid_public: bool = False
    reference_hop_s: float = 1.0   # hop between reference windows (fid_public: half a window)
    reference_mirror: bool = True  # reference windows also mirrored left-right (not with fid_public)
    scale_robot_to_m: float = HUMAN_HEIGHT_M   # robot keypoints scaled to this standing height


@dataclass(frozen=True, eq=False)
class MotionMetrics:
    """All per-motion metrics of one motion against one song's beats."""

    bas_bailando: float
    bas_fact: float
    beat_hit: B.BeatHit
    pfc: float
    foot_skating: P.FootSkating
    features: MotionFeatures
    duration_s: float
    fps: float

    def summary(self) -> dict:
        """Flat JSON-able dict of the scalar metrics."""
        return {
            "bas_bailando": self.bas_bailando, "bas_fact": self.bas_fact,
            "beat_hit_rate": self.beat_hit.hit_rate, "beat_coverage": self.beat_hit.coverage,
            "n_motion_beats": self.beat_hit.n_motion_beats, "n_music_beats": self.beat_hit.n_music_beats,
            "pfc": self.pfc, "foot_skating": self.foot_skating.ratio,
            "duration_s": self.duration_s, "fps": self.fps,
        }


def evaluate_motion(positions_m: np.ndarray, *, fps: float, beats_s: np.ndarray,
                    config: EvalConfig = EvalConfig(), skate_scale: float = 1.0,
                    adapt_contact: bool = False) -> MotionMetrics:
    """Every per-motion metric. positions_m: (T, 19, 3) canonical metres at ``fps``;
    beats_s: (B,) music beat times, seconds, on the motion's clock (frame 0 = 0 s).
    adapt_contact: foot-contact thresholds follow the first frame's foot heights (robot side)."""
    p = np.asarray(positions_m, dtype=np.float64)
    beats = np.asarray(beats_s, dtype=np.float64)
    return MotionMetrics(
        bas_bailando=B.bas_bailando(p, beats, fps=fps, legacy=config.legacy),
        bas_fact=B.bas_fact(p, beats, fps=fps, legacy=config.legacy),
        beat_hit=B.beat_hit_rate(p, beats, fps=fps, tolerance_s=config.hit_tolerance_s),
        pfc=P.pfc(p, fps=fps),
        foot_skating=P.foot_skating(p, fps=fps, legacy=config.legacy, scale=skate_scale,
                                    adapt_to_first_frame=adapt_contact),
        features=motion_features(p, fps=fps, legacy=config.legacy, clip_s=config.clip_s),
        duration_s=float((p.shape[0] - 1) / fps),
        fps=float(fps),
    )


@dataclass(frozen=True, eq=False)
class DanceEval:
    """One dance: the human-skeleton metrics, the robot's, and their SSIM.

    robot is None when no robot motion was given; robot_source says which
    ("sim": FK of simulated qpos, "trajectory": FK of commanded angles, base fixed).
    """

    song: str
    seed: int
    variant: str
    beats_s: np.ndarray
    human: MotionMetrics
    robot: MotionMetrics | None = None
    robot_source: str = ""
    ssim: dict[str, float] = field(default_factory=dict)
    robot_name: str = ""                 # the robot profile of the dance
    choreography: dict | None = None     # how it was made (ChoreographyOptions.ablation(); None: not recorded)


def evaluate_dance(*, human_m: np.ndarray, human_fps: float, beats_s: np.ndarray, song: str, seed: int = 0,
                   robot_m: np.ndarray | None = None, robot_fps: float | None = None, robot_source: str = "",
                   variant: str = "pipeline", config: EvalConfig = EvalConfig()) -> DanceEval:
    """Evaluate a dance (human poses) and, when given, the robot's motion of it.

    human_m: (T, 19, 3) canonical metres at human_fps; robot_m: (T', 19, 3) robot-scale
    keypoints at robot_fps, same clock. The robot is scaled to ``config.scale_robot_to_m``
    standing height for the scale-dependent metrics; BAS and Beat Hit Rate are scale-free.
    """
    from robodance.eval.robot_fk import scale_to_height, standing_height_m

    hm = evaluate_motion(human_m, fps=human_fps, beats_s=beats_s, config=config)
    rm, ss = None, {}
    if robot_m is not None:
        if robot_fps is None:
            raise InputError("robot_fps is required with robot_m")
        scaled = scale_to_height(robot_m, height_m=config.scale_robot_to_m)
        rm = evaluate_motion(scaled, fps=robot_fps, beats_s=beats_s, config=config, adapt_contact=True)
        ss = skeleton_ssim(human_m, robot_m, fps_a=human_fps, fps_b=robot_fps,
                           sample_hz=config.ssim_sample_hz, size_px=config.ssim_size_px)
        log.debug("robot standing height %.3f m scaled to %.2f m", standing_height_m(robot_m),
                  config.scale_robot_to_m)
    return DanceEval(song=song, seed=seed, variant=variant, beats_s=np.asarray(beats_s, dtype=np.float64),
                     human=hm, robot=rm, robot_source=robot_source, ssim=ss)


# ------------------------------------------------------------------ reference features

@dataclass(frozen=True, eq=False)
class ReferenceFeatures:
    """Features of the real reference motions. kinetic: (N, 72); geometric: (N, 32).

    half: (N,) int, 0 or 1: the split-half the window belongs to for the floor
    (:func:`reference_floor`), -1 for windows that straddle the middle of their clip.
    """

    kinetic: np.ndarray
    geometric: np.ndarray
    names: tuple[str, ...]
    config: EvalConfig
    half: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.kinetic.shape[0])


def reference_features(motions: Sequence[tuple[str, np.ndarray, float]], *, config: EvalConfig = EvalConfig(),
                       window_s: float | None = None, hop_s: float | None = None,
                       mirror: bool | None = None) -> ReferenceFeatures:
    """Features of reference motions, each cut into windows of ``window_s`` (default
    config.clip_s) with hop ``hop_s`` (default config.reference_hop_s; half a window with
    config.fid_public); a motion shorter than a window is used whole. ``mirror`` (default
    config.reference_mirror, off with fid_public): every window also mirrored left-right
    (:func:`robodance.eval.reference.mirror_canonical`, named ``...~mirror``).
    motions: (name, (T, 19, 3) canonical metres, fps).

    Split halves for :func:`reference_floor`: a window lying wholly in the first half of
    its clip is half 0, wholly in the second half is half 1, else -1 (left out); clips
    that give one window only go to the halves alternately; a mirrored window goes with
    its source.
    """
    from robodance.eval.reference import mirror_canonical

    w = window_s if window_s is not None else config.clip_s
    if hop_s is None:
        hop_s = (w / 2 if w is not None else None) if config.fid_public else config.reference_hop_s
    if mirror is None:
        mirror = config.reference_mirror and not config.fid_public
    kin, geo, names, half = [], [], [], []
    single = 0
    for name, pos, fps in motions:
        pos = np.asarray(pos, dtype=np.float64)
        n = pos.shape[0]
        if w is None or n <= round(w * fps):
            starts = [0]
        else:
            wf = round(w * fps)
            hf = max(1, round(hop_s * fps))
            starts = list(range(0, n - wf + 1, hf))
        for s in starts:
            seg = pos[s:] if w is None else pos[s: s + round(w * fps)]
            if seg.shape[0] < 4:
                continue
            if len(starts) == 1:
                h = single % 2
                single += 1
            else:
                h = 0 if s + seg.shape[0] <= n / 2 else (1 if s >= n / 2 else -1)
            for tag, m in (("", seg),) + ((("~mirror", mirror_canonical(seg)),) if mirror else ()):
                f = motion_features(m, fps=fps, legacy=config.legacy, clip_s=None)
                kin.append(f.kinetic)
                geo.append(f.geometric)
                names.append(f"{name}@{s / fps:.1f}s{tag}")
                half.append(h)
    if not kin:
        raise InputError("no usable reference motion (each needs at least 4 frames)")
    return ReferenceFeatures(np.stack(kin), np.stack(geo), tuple(names), config, np.asarray(half, dtype=np.int64))


# ------------------------------------------------------------------ set metrics

def _nanmean(xs) -> float:
    a = np.asarray([x for x in xs if x is not None], dtype=np.float64)
    a = a[np.isfinite(a)]
    return float(a.mean()) if a.size else float("nan")


def _safe(fn, *a, **k) -> float:
    try:
        return float(fn(*a, **k))
    except InputError as e:
        log.info("metric not computable: %s", e)
        return float("nan")


def set_metrics(evals: Sequence[DanceEval], *, side: str, reference: ReferenceFeatures | None,
                config: EvalConfig = EvalConfig()) -> dict[str, float]:
    """Aggregate metrics of one side ("human" or "robot") over a set of dances.

    Per-dance metrics are averaged (NaNs skipped); FID_k/FID_g and Div_k/Div_g use the
    reference statistics (NaN without a reference); seed 000's Diversity (40 sampled
    dances) and Multimodality (dances of the same song) use the concatenated kinetic +
    geometric features.
    """
    ms = [getattr(e, side) for e in evals if getattr(e, side) is not None]
    out: dict[str, float] = {"n_dances": len(ms)}
    if not ms:
        return out
    for key in ("bas_bailando", "bas_fact", "pfc"):
        out[key] = _nanmean(getattr(m, key) for m in ms)
    out["beat_hit_rate"] = _nanmean(m.beat_hit.hit_rate for m in ms)
    out["beat_coverage"] = _nanmean(m.beat_hit.coverage for m in ms)
    out["foot_skating"] = _nanmean(m.foot_skating.ratio for m in ms)
    kin = np.stack([m.features.kinetic for m in ms]).astype(np.float64)
    geo = np.stack([m.features.geometric for m in ms]).astype(np.float64)
    if reference is not None:
        fix = not config.fid_public
        out["fid_k"] = _safe(D.fid, kin, reference.kinetic, eps=config.fid_eps, shrinkage=fix, floor_degenerate=fix)
        out["fid_g"] = _safe(D.fid, geo, reference.geometric, eps=config.fid_eps, shrinkage=fix, floor_degenerate=fix)
        out["div_k"] = _safe(D.diversity, kin, reference.kinetic, floor_degenerate=fix)
        out["div_g"] = _safe(D.diversity, geo, reference.geometric, floor_degenerate=fix)
        ref_all = np.concatenate([reference.kinetic, reference.geometric], axis=1).astype(np.float64)
    else:
        ref_all = None
    both = np.concatenate([kin, geo], axis=1)
    fix = not config.fid_public
    out["diversity_seed000"] = _safe(D.diversity_seed000, both, reference=ref_all,
                                     n_samples=config.diversity_samples, floor_degenerate=fix)
    groups: dict[str, list[np.ndarray]] = defaultdict(list)
    for e, row in zip([e for e in evals if getattr(e, side) is not None], both):
        groups[e.song].append(row)
    out["multimodality"] = _safe(D.multimodality, {k: np.stack(v) for k, v in groups.items()}, reference=ref_all,
                                 floor_degenerate=fix)
    if side == "robot":
        out["ssim_front"] = _nanmean(e.ssim.get("front") for e in evals if e.ssim)
        out["ssim_side"] = _nanmean(e.ssim.get("side") for e in evals if e.ssim)
    return out


#: set metrics whose spread and separation the report states (the table's columns)
SPREAD_KEYS = ("bas_bailando", "bas_fact", "beat_hit_rate", "fid_k", "fid_g", "div_k", "div_g",
               "diversity_seed000", "multimodality", "ssim_front", "ssim_side", "pfc", "foot_skating")
#: bootstrap resamples over songs (fixed generator) for metrics a single seed cannot give
BOOTSTRAP_RESAMPLES = 30


def _bootstrap_songs(evals: Sequence[DanceEval], *, side: str, reference: ReferenceFeatures | None,
                     config: EvalConfig, keys: Sequence[str], n_boot: int = BOOTSTRAP_RESAMPLES,
                     seed: int = 0) -> dict[str, float]:
    """Std of each set metric over ``n_boot`` resamples of the songs with replacement (all
    dances of a drawn song come along; a song drawn twice counts as two songs)."""
    from dataclasses import replace as _replace

    by_song: dict[str, list[DanceEval]] = defaultdict(list)
    for e in evals:
        if getattr(e, side) is not None:
            by_song[e.song].append(e)
    songs = sorted(by_song)
    if len(songs) < 2:
        return {k: float("nan") for k in keys}
    rng = np.random.default_rng(seed)
    vals: dict[str, list[float]] = {k: [] for k in keys}
    for _ in range(n_boot):
        pick = rng.integers(0, len(songs), size=len(songs))
        sub = [_replace(e, song=f"{e.song}#{i}") for i, k in enumerate(pick) for e in by_song[songs[k]]]
        m = set_metrics(sub, side=side, reference=reference, config=config)
        for k in keys:
            vals[k].append(m.get(k, float("nan")))
    out = {}
    for k in keys:
        a = np.asarray(vals[k], dtype=np.float64)
        a = a[np.isfinite(a)]
        out[k] = float(a.std(ddof=1)) if a.size >= 2 else float("nan")
    return out


def set_spread(evals: Sequence[DanceEval], *, side: str, reference: ReferenceFeatures | None,
               config: EvalConfig = EvalConfig()) -> tuple[dict[str, float], dict[str, str]]:
    """Seed-to-seed spread of every set metric of one side.

    With dances of >= 2 seeds: the standard deviation (ddof 1) over seeds of the metric
    computed on that seed's dances alone. Each such set is 1/n_seeds of the full set, so
    this overstates the uncertainty of the full-set value (conservative on purpose; for
    FID it also includes the small-sample bias of a smaller set). Metrics one seed cannot
    give (Multimodality needs >= 2 dances per song), and every metric when there is only
    one seed, use the std over :data:`BOOTSTRAP_RESAMPLES` bootstrap resamples of the
    songs instead. Returns (metric -> spread, metric -> "seeds" | "songs-bootstrap");
    NaN where neither is possible (one seed and one song).
    """
    ms = [e for e in evals if getattr(e, side) is not None]
    seeds = sorted({e.seed for e in ms})
    spread: dict[str, float] = {}
    method: dict[str, str] = {}
    if len(seeds) >= 2:
        per = [set_metrics([e for e in ms if e.seed == s], side=side, reference=reference, config=config)
               for s in seeds]
        for k in SPREAD_KEYS:
            a = np.asarray([m.get(k, float("nan")) for m in per], dtype=np.float64)
            a = a[np.isfinite(a)]
            if a.size >= 2:
                spread[k], method[k] = float(a.std(ddof=1)), "seeds"
    rest = [k for k in SPREAD_KEYS if k not in spread]
    if side != "robot":
        rest = [k for k in rest if not k.startswith("ssim")]
    if rest:
        boot = _bootstrap_songs(ms, side=side, reference=reference, config=config, keys=rest)
        for k in rest:
            spread[k], method[k] = boot[k], "songs-bootstrap"
    return spread, method


def separation(pipeline: dict[str, float], control: dict[str, float], spread_pipeline: dict[str, float],
               spread_control: dict[str, float], *, factor: float = 2.0) -> dict[str, dict]:
    """Which set metrics tell a control from the pipeline.

    For each metric: delta = control - pipeline (full-set values), spread = the larger of
    the two rows' seed-to-seed spreads (:func:`set_spread`), ratio = |delta| / spread and
    separated = |delta| > factor * spread. A zero spread (or one at float-noise level) with
    a nonzero delta counts as separated (ratio inf); NaN values give separated None (not
    decidable).
    """
    out = {}
    for k in SPREAD_KEYS:
        a, b = pipeline.get(k, float("nan")), control.get(k, float("nan"))
        sp = [x for x in (spread_pipeline.get(k, float("nan")), spread_control.get(k, float("nan")))
              if math.isfinite(x)]
        s = max(sp) if sp else float("nan")
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(s)):
            if k in pipeline or k in control:
                out[k] = {"delta": b - a if math.isfinite(a) and math.isfinite(b) else float("nan"),
                          "spread": s, "ratio": float("nan"), "separated": None}
            continue
        d = b - a
        noise = 1e-12 * max(1.0, abs(a), abs(b))
        if s <= noise:
            s = 0.0                    # float noise of a metric that does not vary (e.g. skating 0)
        if abs(d) <= noise:
            d = 0.0
        ratio = abs(d) / s if s > 0 else (float("inf") if d != 0 else 0.0)
        out[k] = {"delta": d, "spread": s, "ratio": ratio, "separated": bool(abs(d) > factor * s)}
    return out


def reference_floor(reference: ReferenceFeatures, config: EvalConfig = EvalConfig()) -> dict[str, float]:
    """The FID floor: FID_k/FID_g of the reference's half 0 against its half 1.

    Both halves are z-scored with the whole reference's statistics (as generated sets
    are) and compared with the report's FID computation (shrinkage unless
    config.fid_public). Halves (ReferenceFeatures.half) share no frame of a clip, so this
    is what two real samples of this reference disagree by; a generated set near it is
    as close to the reference as the reference is to itself. Each half has about half the
    windows, and FID grows as sets shrink, so the floor is on the high side. NaN when a
    half has fewer than 2 windows.
    """
    nan = {"fid_k": float("nan"), "fid_g": float("nan"), "n_half0": 0.0, "n_half1": 0.0}
    if reference.half is None:
        return nan
    a, b = reference.half == 0, reference.half == 1
    out = {"n_half0": float(a.sum()), "n_half1": float(b.sum())}
    if a.sum() < 2 or b.sum() < 2:
        return {**nan, **out}
    shrink = not config.fid_public
    for key, feats in (("fid_k", reference.kinetic), ("fid_g", reference.geometric)):
        r, = D.normalize(feats, floor_degenerate=shrink)
        out[key] = _safe(D.frechet_distance, r[a], r[b], eps=config.fid_eps, shrinkage=shrink)
    return out


def reference_row(reference: ReferenceFeatures, config: EvalConfig = EvalConfig()) -> dict[str, float]:
    """The GT row (dance-metrics.md §1 step 6): Div_k/Div_g of the reference itself, and
    its split-half FID as the floor (:func:`reference_floor`: fid_k, fid_g)."""
    ref_all = np.concatenate([reference.kinetic, reference.geometric], axis=1).astype(np.float64)
    floor = reference_floor(reference, config)
    fix = not config.fid_public
    return {
        "n_dances": int(reference.n),
        "fid_k": floor["fid_k"], "fid_g": floor["fid_g"],
        "floor_n_half0": floor["n_half0"], "floor_n_half1": floor["n_half1"],
        "div_k": _safe(D.diversity, reference.kinetic, reference.kinetic, floor_degenerate=fix),
        "div_g": _safe(D.diversity, reference.geometric, reference.geometric, floor_degenerate=fix),
        "diversity_seed000": _safe(D.diversity_seed000, ref_all, reference=ref_all,
                                   n_samples=config.diversity_samples, floor_degenerate=fix),
    }


def config_dict(config: EvalConfig) -> dict:
    return {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in asdict(config).items()}
