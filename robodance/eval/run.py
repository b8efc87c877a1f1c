"""Run an evaluation: generate (or load) dances, evaluate both sides, build the report.

Used by ``robodance eval`` and ``benchmarks/bench_eval.py``. Heavy stages (audio,
choreography, MuJoCo) are imported inside the functions.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from robodance.errors import InputError
from robodance.eval.beats import shift_beats
from robodance.eval.controls import TRANSFORM_CONTROLS, apply_control
from robodance.eval.evaluate import (
    DanceEval,
    EvalConfig,
    ReferenceFeatures,
    evaluate_dance,
    reference_features,
)
from robodance.eval.reference import load_reference_motions
from robodance.eval.report import EvalReport, build_report

log = logging.getLogger(__name__)

#: controls a run can add (name -> what the row is); the pipeline's own row is "pipeline".
CONTROLS = {
    "half_beat": "the pipeline's dances scored against the music's beats shifted by half a beat",
    "random_aligned": ("random retrieval, beat-aligned: library moves chosen uniformly at random among the "
                       "feasible placements, still warped onto the beats (seams and limits unchanged)"),
    "random_unaligned": ("library segments chosen at random and not aligned to the music: method random "
                         "with beat alignment off (moves at their authored tempo, back to back from the first beat)"),
    "seam_none": "the pipeline with seam treatment none (plain concatenation; seed 000 Table 2 ablation)",
    "seam_blend": "the pipeline with the blend seam treatment (cross-fade)",
    "seam_srm": "the pipeline with seam srm (seed 000 AFOA: abnormal frames by eq. 3, SRM infill)",
    "seam_srm_all": "the pipeline with seam srm and srm_all_seams (the SRM regenerates a window around every seam)",
}
# sensitivity controls (robodance.eval.controls): the pipeline's dances degraded in one known way
CONTROLS.update({k: f"{what} (for {metrics})" for k, (what, metrics) in TRANSFORM_CONTROLS.items()})
#: controls made from the pipeline's own dances (no generation): half_beat and the transforms
DERIVED_CONTROLS = ("half_beat",) + tuple(TRANSFORM_CONTROLS)
#: older name of the aligned random control (``--controls random``)
CONTROL_ALIASES = {"random": "random_aligned"}
VARIANTS = ("pipeline",) + tuple(CONTROLS)
Progress = Callable[[str], None]


@dataclass(frozen=True, eq=False)
class MotionPair:
    """What one dance looks like to the evaluator: human poses, robot keypoints, beats."""

    song: str
    seed: int
    beats_s: np.ndarray            # (B,) seconds on the poses' clock
    human_m: np.ndarray            # (T, 19, 3) canonical metres
    human_fps: float
    robot_m: np.ndarray | None     # (T', 19, 3) robot-scale keypoints, same clock
    robot_fps: float | None
    robot_source: str
    robot: str = ""                # the robot profile's name
    options: dict | None = None    # ChoreographyOptions.ablation() of the dance (None: not recorded)
    srm_regions: int | None = None # seam "srm": regions the SRM regenerated (None: another seam, or not known)


def _robot_side(dance, *, simulate: bool, progress: Progress | None):
    from robodance.eval.robot_fk import (
        robot_poses_from_sim,
        robot_poses_from_trajectory,
    )

    if simulate:
        from robodance.pipeline import simulate_dance

        rp = robot_poses_from_sim(simulate_dance(dance, progress=progress))
    else:
        rp = robot_poses_from_trajectory(dance.trajectory, dance.profile)
    return rp, float(dance.trajectory.t0_s)


def _align(human_m, human_fps, beats, robot_m, robot_fps, t0_s):
    """Put human, beats and robot on the robot's clock when the trajectory starts at t0 > 0."""
    if t0_s <= 0:
        return human_m, beats
    k = round(t0_s * human_fps)
    return human_m[k:], np.asarray(beats) - k / human_fps


def pair_from_dance(dance, *, song: str, simulate: bool, progress: Progress | None = None) -> MotionPair:
    """A pipeline Dance (robodance.pipeline.make_dance) -> MotionPair (runs the sim if asked)."""
    rp, t0 = _robot_side(dance, simulate=simulate, progress=progress)
    hm, beats = _align(np.asarray(dance.poses.positions_m, dtype=np.float64), dance.poses.fps,
                       dance.analysis.beats_s, rp.positions_m, rp.fps, t0)
    return MotionPair(song=song, seed=int(dance.seed), beats_s=np.asarray(beats, dtype=np.float64),
                      human_m=hm, human_fps=float(dance.poses.fps), robot_m=np.asarray(rp.positions_m, np.float64),
                      robot_fps=rp.fps, robot_source=rp.source, robot=dance.profile.name,
                      options=dance.choreography.options.ablation(), srm_regions=dance.choreography.srm_regions)


def _numbers(value, what: str, *, ndim: int) -> np.ndarray:
    """``value`` (from JSON) as a finite float64 array of ``ndim`` dims, or InputError naming ``what``.

    np.asarray(..., dtype=float) alone would turn strings such as "1.5" into numbers and
    raise a bare ValueError on ragged rows; both are errors in the file, so say so."""
    try:
        a = np.asarray(value)
    except ValueError:
        raise InputError(f"{what} has rows of different lengths") from None
    if a.size and (a.dtype.kind not in "iuf"):          # str, None, bool, nested objects
        raise InputError(f"{what} must hold only numbers")
    a = a.astype(np.float64)
    if a.ndim != ndim:
        raise InputError(f"{what} must be a {'list' if ndim == 1 else 'list of rows'} of numbers, found "
                         + ("an empty list" if a.size == 0 else f"shape {a.shape}"))
    if not np.isfinite(a).all():
        raise InputError(f"{what} holds {int((~np.isfinite(a)).sum())} NaN or infinite values")
    return a


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_choreography(chor, *, profile):
    """The one validation of a loaded ``choreography.json`` (what ``play --out`` writes):
    returns (trajectory, beats_s, seed) or raises InputError saying what is wrong (the caller
    adds the file name). Checked: a JSON object; joint_names unique strings, the profile's
    joints exactly; rate_hz a finite number > 0; positions_rad a (T >= 2, n_joints) table of
    finite numbers; times_s (when present) T finite numbers, increasing, starting at >= 0 and
    spaced 1/rate_hz; beats_s absent/null (no beats) or finite numbers, non-decreasing; seed
    an integer. Every later stage (FK, simulation, metrics) assumes these and otherwise fails
    with a message about the robot model or an internal shape mismatch."""
    from robodance.types import JointTrajectory

    if not isinstance(chor, dict):
        raise InputError(f"must be a JSON object, found {type(chor).__name__}")
    # play --out always writes the trajectory; the old loader silently dropped the robot side
    # (human rows only) when one of these was missing, and '{}' passed as a dance
    missing = [k for k in ("joint_names", "rate_hz", "positions_rad") if k not in chor]
    if missing:
        raise InputError(f"not a robodance choreography file: no {', '.join(missing)}")
    names = chor["joint_names"]
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        raise InputError("joint_names must be a non-empty list of joint name strings")
    dup = sorted({n for n in names if names.count(n) > 1})
    unknown = [n for n in dict.fromkeys(names) if n not in profile.joint_names]
    absent = [n for n in profile.joint_names if n not in names]
    if dup or unknown or absent:
        def few(xs):
            return ", ".join(xs[:4]) + (f" and {len(xs) - 4} more" if len(xs) > 4 else "")

        raise InputError(f"joint_names do not match the {profile.n_joints} joints of robot {profile.name!r}: "
                         + "; ".join(s for s in (f"repeated {few(dup)}" if dup else "",
                                                 f"unknown {few(unknown)}" if unknown else "",
                                                 f"missing {few(absent)}" if absent else "") if s))
    rate = chor["rate_hz"]
    if not (_is_number(rate) and rate > 0):
        raise InputError(f"rate_hz must be a finite number > 0, found {rate!r}")
    q = _numbers(chor["positions_rad"], "positions_rad", ndim=2)
    if q.shape[0] < 2 or q.shape[1] != len(names):
        raise InputError(f"positions_rad must be T >= 2 rows of {len(names)} angles (one per joint_names), "
                         f"found shape {q.shape}")
    t0 = 0.0
    if chor.get("times_s") is not None:
        t = _numbers(chor["times_s"], "times_s", ndim=1)
        if t.size != q.shape[0]:
            raise InputError(f"times_s has {t.size} times but positions_rad {q.shape[0]} rows")
        # the trajectory is uniform at rate_hz (JointTrajectory): only times_s[0] is used, so
        # times that disagree with the rate would be silently ignored (1e-4 s: they are rounded to 1 us)
        if not (np.diff(t) > 0).all() or np.abs(np.diff(t) - 1.0 / rate).max() > 1e-4 or t[0] < 0:
            raise InputError(f"times_s must start at >= 0 s and increase by 1/rate_hz = {1.0 / rate:g} s")
        t0 = float(t[0])
    beats = chor.get("beats_s")
    beats = np.zeros(0) if beats is None else _numbers(beats, "beats_s", ndim=1)
    if (np.diff(beats) < 0).any():
        raise InputError("beats_s must be in increasing order")
    seed = chor.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool):
        raise InputError(f"seed must be an integer, found {seed!r}")
    return JointTrajectory(tuple(names), float(rate), q, t0_s=t0), beats, seed


def load_dance_dir(path: Path, *, robot: str | None = None, simulate: bool = False,
                   progress: Progress | None = None) -> MotionPair:
    """Load ``poses.npz`` + ``choreography.json`` written by ``robodance play --out DIR``.

    The robot side: simulate=True, the stored (limited) joint trajectory played in MuJoCo
    as ``eval SONG`` does (pipeline.simulate_dance: same seed, 1 s settle); False, the FK of
    the trajectory with the base fixed in the stand pose (no physics). Raises InputError
    naming the file and what is wrong for anything that is not such a folder.
    """
    import zipfile

    from robodance.eval.robot_fk import (
        robot_poses_from_sim,
        robot_poses_from_trajectory,
    )
    from robodance.motion.pose import load_npz
    from robodance.motion.skeleton import JOINT_NAMES
    from robodance.robot.profile import load_profile

    path = Path(path)
    if not path.exists():
        raise InputError(f"dance folder {path} does not exist")
    if not path.is_dir():
        raise InputError(f"dance folder {path} is not a folder (give a folder written by 'robodance play SONG --out DIR')")
    pz, cj = path / "poses.npz", path / "choreography.json"
    if not pz.is_file() or not cj.is_file():
        raise InputError(f"dance folder {path} must hold poses.npz and choreography.json "
                         "(write one with 'robodance play SONG --out DIR')")
    # np.load(allow_pickle=False) on a file that is not a zip says it "contains pickled data"
    # and suggests loading it unsafely: wrong and dangerous advice, so check the format first
    if not zipfile.is_zipfile(pz):
        raise InputError(f"{pz}: not a valid .npz file (not a zip archive); rewrite it with 'robodance play SONG --out DIR'")
    poses = load_npz(pz)                          # MotionError naming the file on bad content
    if tuple(poses.joint_names) != tuple(JOINT_NAMES):
        raise InputError(f"{pz}: joint_names {list(poses.joint_names)[:5]}... are not robodance's canonical "
                         f"{len(JOINT_NAMES)}-joint skeleton in order; the metrics need it")
    if poses.positions_m.shape[0] < 2:
        raise InputError(f"{pz}: positions_m has {poses.positions_m.shape[0]} frame(s); a dance needs at least 2")
    try:
        chor = json.loads(cj.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise InputError(f"{cj}: not a robodance choreography file ({e})") from None
    if isinstance(chor, dict) and "poses_sha256" in chor:
        # folders from before the key have none; with it, all three files must be one dance's
        from robodance.fileio import poses_digest

        tie = poses_digest(poses.positions_m)
        rep = _saved_report(path)
        # a report.json without the key beside a choreography.json with it is an older dance's (review)
        rep_tie = tie if rep is None else rep.get("poses_sha256")
        if chor["poses_sha256"] != tie or rep_tie != tie:
            other = cj.name if chor["poses_sha256"] != tie else "report.json"
            raise InputError(f"dance folder {path}: {pz.name} and {other} are of different dances (a write that "
                             "was cut off?); write the folder again with 'robodance play SONG --out DIR'")
    name = robot or (chor.get("robot", "op3") if isinstance(chor, dict) else "op3")
    try:
        if not isinstance(name, str):
            raise InputError(f"robot must be a robot name, found {name!r}")
        prof = load_profile(name)
        traj, beats, seed = check_choreography(chor, profile=prof)
    except InputError as e:                       # ProfileError included: an unknown "robot"
        raise InputError(f"{cj}: {e}") from None
    if round(traj.t0_s * poses.fps) >= poses.positions_m.shape[0] - 1:
        raise InputError(f"{cj}: the trajectory starts at {traj.t0_s:g} s, after the end of {pz.name}")
    if simulate:
        # as pipeline.simulate_dance does for 'eval SONG' (same seed, 1 s settle), so a saved
        # dance and a generated one are scored from the same robot motion
        from robodance.sim.simulate import simulate as run_sim

        if progress:
            progress(f"simulation of {path.name}")
        rp = robot_poses_from_sim(run_sim(traj, prof, seed=seed, settle_s=1.0))
    else:
        rp = robot_poses_from_trajectory(traj, prof)
    hm, beats = _align(np.asarray(poses.positions_m, np.float64), poses.fps, beats, None, None, traj.t0_s)
    opts = chor.get("options")
    opts = opts if isinstance(opts, dict) and set(opts) == {"method", "seam", "beat_align"} else None
    if opts is not None:
        from robodance.choreography.core import METHODS, SEAMS

        if opts["method"] not in METHODS or opts["seam"] not in SEAMS or not isinstance(opts["beat_align"], bool):
            # a list value crashed the grouping (unhashable), and an unknown one read as a real setting
            raise InputError(f"{cj}: options {opts} are not a robodance choreography's (method one of "
                             f"{', '.join(METHODS)}, seam one of {', '.join(SEAMS)}, beat_align true or false)")
    return MotionPair(song=path.name, seed=seed, beats_s=beats, human_m=hm, human_fps=float(poses.fps),
                      robot_m=np.asarray(rp.positions_m, np.float64), robot_fps=rp.fps, robot_source=rp.source,
                      robot=prof.name, options=opts)


def random_options(options=None, *, beat_align: bool = True):
    """Choreography options for the random-retrieval controls: the choreographer's
    "random" method, a uniform choice over the feasible placements (seams and limits
    unchanged). beat_align=True: still warped onto the beats ("random_aligned");
    False: also not aligned to the music ("random_unaligned")."""
    from robodance.choreography import ChoreographyOptions

    base = options if options is not None else ChoreographyOptions()
    return replace(base, method="random", beat_align=beat_align)


def control_options(name: str, options=None):
    """ChoreographyOptions of a generated control (``random_*``, ``seam_*``); None for the
    controls derived from the pipeline's dances (:data:`DERIVED_CONTROLS`)."""
    from robodance.choreography import ChoreographyOptions

    name = CONTROL_ALIASES.get(name, name)
    base = options if options is not None else ChoreographyOptions()
    if name == "random_aligned":
        return random_options(base, beat_align=True)
    if name == "random_unaligned":
        return random_options(base, beat_align=False)
    if name == "seam_srm_all":
        return replace(base, seam="srm", srm_all_seams=True)
    if name.startswith("seam_"):
        return replace(base, seam=name[len("seam_"):], srm_all_seams=False)
    if name in DERIVED_CONTROLS:
        return None
    raise InputError(f"unknown control {name!r}; use {', '.join(CONTROLS)}")


def generate_pairs(songs: Sequence[str | Path], *, seeds: int, robot: str = "op3", simulate: bool = True,
                   options=None, progress: Progress | None = None) -> list[MotionPair]:
    """make_dance for every (song, seed) and the robot side of each."""
    return generate_variants(songs, seeds=seeds, robot=robot, simulate=simulate, variants={"pipeline": options},
                             progress=progress)["pipeline"]


def generate_variants(songs: Sequence[str | Path], *, seeds: int, variants: dict, robot: str = "op3",
                      simulate: bool = True, progress: Progress | None = None,
                      timings: dict[str, float] | None = None, sim_seeds: int = 0,
                      sim_out: dict[str, list[MotionPair]] | None = None,
                      names: Sequence[str] | None = None) -> dict[str, list[MotionPair]]:
    """make_dance for every (variant, song, seed), each song analysed once. Every song is read first
    (a song that cannot be read, or is silent, fails in seconds, not after the others' dances); the
    analyses are made one song at a time (memory does not grow with the number of songs).

    names: the report name of each song (default its file stem; see :func:`source_names`).

    variants: name -> ChoreographyOptions (or None for the defaults). timings (optional):
    filled with the wall-clock seconds spent per variant (and "audio", and "simulation"
    for the sim_seeds extra). sim_seeds / sim_out: with simulate=False, the dances of
    seeds < sim_seeds are also simulated and their simulated pairs appended to
    sim_out[variant] (one generation, both robot sides).
    """
    import time

    from robodance.pipeline import analyze_song, make_dance

    out: dict[str, list[MotionPair]] = {v: [] for v in variants}
    tm = timings if timings is not None else {}
    from robodance.audio.analysis import ANALYSIS_SAMPLE_RATE_HZ
    from robodance.audio.load import load_audio

    t0 = time.perf_counter()
    for song in songs:
        load_audio(song, sample_rate_hz=ANALYSIS_SAMPLE_RATE_HZ)     # its errors now; the samples are dropped
    tm["audio"] = tm.get("audio", 0.0) + time.perf_counter() - t0
    for song, label in zip(songs, names or [Path(str(s)).stem for s in songs]):
        t0 = time.perf_counter()
        _, _, analysis = analyze_song(song, progress=progress)
        tm["audio"] = tm.get("audio", 0.0) + time.perf_counter() - t0
        for name, opts in variants.items():
            t0 = time.perf_counter()
            t_sim = 0.0
            for seed in range(seeds):
                d = make_dance(song, robot=robot, seed=seed, options=opts, analysis=analysis, progress=progress)
                out[name].append(pair_from_dance(d, song=label, simulate=simulate, progress=progress))
                if sim_out is not None and not simulate and seed < sim_seeds:
                    t1 = time.perf_counter()
                    sim_out.setdefault(name, []).append(
                        pair_from_dance(d, song=label, simulate=True, progress=progress))
                    t_sim += time.perf_counter() - t1
            tm[name] = tm.get(name, 0.0) + time.perf_counter() - t0 - t_sim
            if t_sim:
                tm["simulation"] = tm.get("simulation", 0.0) + t_sim
    return out


def transform_pairs(pairs: Sequence[MotionPair], control: str) -> list[MotionPair]:
    """The pipeline's pairs degraded by a sensitivity control (robodance.eval.controls)."""
    out = []
    for p in pairs:
        h, r = apply_control(control, human_m=p.human_m, human_fps=p.human_fps, robot_m=p.robot_m,
                             robot_fps=p.robot_fps, beats_s=p.beats_s, song=p.song, seed=p.seed)
        out.append(replace(p, human_m=h, robot_m=r))
    return out


def evaluate_control(pairs: Sequence[MotionPair], control: str, *, config: EvalConfig,
                     generated: dict[str, list[MotionPair]] | None = None) -> list[DanceEval]:
    """Evaluate one control: derived from the pipeline's ``pairs`` (half_beat, the
    transforms) or, for a generated control, from ``generated[control]``."""
    if control == "half_beat":
        return evaluate_pairs(pairs, variant=control, config=config, shift_fraction=0.5)
    if control in TRANSFORM_CONTROLS:
        return evaluate_pairs(transform_pairs(pairs, control), variant=control, config=config)
    if generated is None or control not in generated:
        raise InputError(f"control {control!r} generates dances: generate them first")
    return evaluate_pairs(generated[control], variant=control, config=config)


def evaluate_pairs(pairs: Sequence[MotionPair], *, variant: str, config: EvalConfig,
                   shift_fraction: float | None = None) -> list[DanceEval]:
    out = []
    for p in pairs:
        beats = p.beats_s if shift_fraction is None else shift_beats(p.beats_s, fraction=shift_fraction)
        d = evaluate_dance(human_m=p.human_m, human_fps=p.human_fps, beats_s=beats, song=p.song,
                           seed=p.seed, robot_m=p.robot_m, robot_fps=p.robot_fps,
                           robot_source=p.robot_source, variant=variant, config=config)
        out.append(replace(d, robot_name=p.robot, choreography=p.options))
    return out


def load_reference(paths=None, *, config: EvalConfig) -> ReferenceFeatures | None:
    motions = load_reference_motions(paths)
    if not motions:
        log.warning("no reference motions found: FID and Div are not computed")
        return None
    return reference_features(motions, config=config)


def source_names(songs: Sequence[Path], dance_dirs: Sequence[Path]) -> list[str]:
    """The report name of each song (file stem) and dance folder (folder name), unique.

    Rows, Multimodality's per-song groups and the beats_<name>.png plots are keyed by this
    name, so two different sources must not share one: a/mono16.wav and b/mono16.wav would
    be scored as one song and one plot would overwrite the other. A shared name gets its
    parent folder ("a/mono16", "b/mono16"), then a counter ("mono16 #2") if that is still
    shared. The same file or folder given twice is refused instead: it would only count
    the same dance twice (use --seeds for more dances of one song).
    """
    seen: dict[Path, str] = {}
    for p, what in [(p, "song") for p in songs] + [(d, "dance folder") for d in dance_dirs]:
        key = p.resolve()
        if key in seen:
            raise InputError(f"{what} {str(p)!r} is given twice"
                             + (" (use --seeds N for more dances of one song)" if what == "song" else ""))
        seen[key] = what
    paths = list(songs) + list(dance_dirs)
    base = [p.stem if i < len(songs) else p.resolve().name for i, p in enumerate(paths)]   # "--dance ." too
    names = [f"{p.resolve().parent.name}/{b}" if base.count(b) > 1 else b for p, b in zip(paths, base)]
    out: list[str] = []
    for n in names:
        out.append(n if n not in out else f"{n} #{sum(m == n for m in names[:len(out)]) + 1}")
    return out


#: Dances per song at most (seed 000's Diversity uses 40; a few seconds each per song).
MAX_SEEDS = 1000


def _srm_said(pairs: Sequence[MotionPair]) -> str:
    """What the SRM did over ``pairs`` made with --seam srm ("" for other seams), for the report's notes."""
    regions = [p.srm_regions for p in pairs if p.srm_regions is not None]
    if not regions:
        return ""
    zeros = sum(r == 0 for r in regions)
    return (f"SRM regenerated {sum(regions)} region(s) over {len(regions)} dance(s)"
            + (f"; {zeros} of them had no abnormal frame and are the plain concatenation (as seam_none)"
               if zeros else ""))


def run_eval(songs: Sequence[str | Path] = (), *, seeds: int = 1, dance_dirs: Sequence[Path] = (),
             robot: str = "op3", simulate: bool = True, options=None, controls: Sequence[str] = (),
             reference_paths=None, config: EvalConfig = EvalConfig(),  # noqa: B008 - frozen dataclass
             progress: Progress | None = None) -> tuple[EvalReport, list[MotionPair]]:
    """Evaluate generated dances (``songs`` x ``seeds``) and/or saved ``dance_dirs``.

    controls: any of :data:`CONTROLS` ("random" = "random_aligned"): "half_beat" (same
    dances, beats shifted by half a beat), "random_aligned" / "random_unaligned" (library
    segments chosen at random, warped onto the beats or not aligned at all), "seam_none" /
    "seam_blend" / "seam_srm" (the seam ablation), and the sensitivity controls of
    :mod:`robodance.eval.controls` (jitter, still, foot_slide, robot_mirror, robot_delay:
    the pipeline's dances degraded in one known way). All but :data:`DERIVED_CONTROLS`
    generate dances and need songs. Returns the report and the pipeline's motion pairs (for plots).
    """
    controls = list(dict.fromkeys(CONTROL_ALIASES.get(c, c) for c in controls))
    bad = [c for c in controls if c not in CONTROLS]
    if bad:
        raise InputError(f"unknown control(s) {bad}; use {', '.join(CONTROLS)} (or 'random')")
    if not songs and not dance_dirs:
        raise InputError("nothing to evaluate: give songs or --dance folders")
    if not 1 <= seeds <= MAX_SEEDS:
        raise InputError(f"--seeds must be 1-{MAX_SEEDS} dances per song, got {seeds}")
    generated = [c for c in controls if c not in DERIVED_CONTROLS]
    if generated and not songs:
        raise InputError(f"the control(s) {generated} generate dances: give songs")
    names = source_names([Path(str(s)) for s in songs], [Path(d) for d in dance_dirs])
    # the saved dances are loaded (and checked) before the songs are generated, so a broken
    # folder fails in a second, not after minutes of generation
    loaded = [replace(load_dance_dir(Path(d), simulate=simulate, progress=progress), song=n)
              for d, n in zip(dance_dirs, names[len(songs):])]
    if songs:
        # how the new dances will be made, checked against the saved ones before minutes of generation
        from robodance.choreography import ChoreographyOptions
        from robodance.robot.profile import load_profile

        _refuse_mixed(loaded + [MotionPair(song=names[0], seed=0, beats_s=np.zeros(0), human_m=np.zeros((0, 0, 3)),
                                           human_fps=1.0, robot_m=None, robot_fps=None, robot_source="",
                                           robot=load_profile(robot).name,
                                           options=(options or ChoreographyOptions()).ablation())])
    # the reference set before the dances are made: a --reference without a readable motion is refused
    # before minutes of generation (second review), after the quick checks above (third)
    if progress:
        progress("reference motions")
    reference = load_reference(reference_paths, config=config)
    variants = {"pipeline": options}
    variants.update({c: control_options(c, options) for c in generated})
    made = generate_variants(songs, seeds=seeds, robot=robot, simulate=simulate, variants=variants,
                             progress=progress, names=names[:len(songs)]) if songs else {"pipeline": []}
    pairs = made["pipeline"] + loaded
    _refuse_mixed(pairs)
    evals = evaluate_pairs(pairs, variant="pipeline", config=config)
    notes = []
    for c in controls:
        evals += evaluate_control(pairs, c, config=config, generated=made)
        did = _srm_said(made.get(c, []))
        notes.append(f"{c}: {CONTROLS[c]}." + (f" The {did}." if did else ""))
    made_with: dict[tuple, list[MotionPair]] = {}
    for p in pairs:
        made_with.setdefault(_how_made(p), []).append(p)
    for (rob, opts), group in made_with.items():
        how = ("choreography not recorded (a dance folder written before robodance recorded it)" if opts is None
               else "choreography " + ", ".join(f"{k}={v}" for k, v in opts))
        did = _srm_said(group)          # --seam srm: what the SRM did (on the built-in library, often nothing)
        notes.append(f"pipeline dances ({len(group)}): robot {rob}; {how}" + (f"; the {did}" if did else "") + ".")
    src = {p.robot_source for p in pairs if p.robot_m is not None}
    if src:
        notes.append("robot side from " + ", ".join(
            {"sim": "MuJoCo simulation (FK of simulated qpos, free base)",
             "trajectory": "FK of the commanded joint trajectory (base fixed, no physics)"}[s] for s in sorted(src)))
    for d, n in zip(dance_dirs, names[len(songs):]):
        if _saved_verdict(Path(d)) == "FAIL":
            notes.append(f"dance folder {n}: its play report says FAIL (the robot would not have been "
                         "given it); it is scored all the same")
    return build_report(evals, reference=reference, config=config, notes=notes,
                        reference_default=reference_paths is None), pairs


def _how_made(p: MotionPair) -> tuple:
    """(robot, sorted ablation switches or None when not recorded): dances with the same key are one setting."""
    return p.robot, None if p.options is None else tuple(sorted(p.options.items()))


def _refuse_mixed(pairs: Sequence[MotionPair]) -> None:
    """One "pipeline" row averages its dances: dances made on different robots or with different
    choreography switches (a saved --no-beat-align dance beside a default one) would be averaged
    into it and the report could not say which was which (QA, session 12). Dances whose folder
    records no switches are let through (the notes say so)."""
    kinds: dict[tuple, list[str]] = {}
    for p in pairs:
        kinds.setdefault(_how_made(p), []).append(f"{p.song} seed {p.seed}")
    known = {k: v for k, v in kinds.items() if k[1] is not None}
    robots = {k[0] for k in kinds}
    if len(known) > 1 or len(robots) > 1:
        said = "; ".join(f"{', '.join(v[:3])}{' ...' if len(v) > 3 else ''}: robot {rob}, "
                         + ("switches not recorded" if opts is None else ", ".join(f"{a}={b}" for a, b in opts))
                         for (rob, opts), v in kinds.items())
        raise InputError(f"these dances were made differently and would be averaged into one row ({said}); "
                         "evaluate each robot and choreography setting in its own run")


def _saved_report(folder: Path) -> dict | None:
    """A dance folder's report.json (written by play --out), if readable."""
    from robodance.fileio import json_object

    return json_object(folder / "report.json")


def _saved_verdict(folder: Path) -> str | None:
    """The verdict in a dance folder's report.json (written by play --out), if readable."""
    rep = _saved_report(folder)
    return rep.get("verdict") if rep is not None else None
