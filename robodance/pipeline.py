"""The one way through robodance: song -> dance -> robot trajectory -> simulation report.

    analysis   = audio.analyze_file(song)                      (seed 002 §2.1, §3.2.1)
    moves      = motion.load_library()
    chor       = choreography.choreograph(analysis, moves, ...) (seed 000 §3, seed 002 §3.2)
    raw        = robot.retarget(chor.poses, profile)            (seed 002 eq. 10)
    clear      = robot.avoid_self_collision(raw, profile)       (arms kept off the body)
    trajectory = robot.enforce_limits(clear, profile, beats)      (beat-preserving limits)
    sim        = sim.simulate(trajectory, profile)              (MuJoCo checks)

Used by the CLI (``play``, ``check``, ``eval``) and by tests; every stage is real.
Progress goes through an optional ``progress(stage_name)`` callback: this module
never prints.
"""

from __future__ import annotations

import functools
import logging
import numbers
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from robodance.errors import InputError
from robodance.robot.profile import RobotProfile, load_profile
from robodance.types import JointTrajectory, LimitReport, MusicAnalysis, PoseSequence

log = logging.getLogger(__name__)

#: Frame rate of the generated pose sequence (choreography and retargeting).
POSE_FPS = 50.0
#: Re-repairs of self-contacts that the limits stage brought back (each: repair + limits).
MAX_COLLISION_PASSES = 2
#: Other draws of a dance's seeded move choices tried when its arms sweep too little.
MAX_REDRAWS = 3

Progress = Callable[[str], None]


@dataclass(frozen=True, eq=False)
class Dance:
    """A generated dance for one song and one robot, ready to simulate or stream."""

    song_path: Path | None          # the user's song, None for the built-in demo
    audio_path: Path                # a playable audio file of the song (the demo is written out)
    analysis: MusicAnalysis
    choreography: object            # robodance.choreography.Choreography
    poses: PoseSequence             # canonical skeleton, POSE_FPS
    raw_trajectory: JointTrajectory # retargeted, at POSE_FPS, before collision repair and limits
    trajectory: JointTrajectory     # limited, at the control rate: what may be streamed
    limit_report: LimitReport
    profile: RobotProfile
    seed: int
    timings_s: dict[str, float] = field(default_factory=dict)


@contextmanager
def _timed(timings: dict[str, float], name: str, progress: Progress | None) -> Iterator[None]:
    if progress is not None:
        progress(name)
    t0 = time.perf_counter()
    try:
        yield
    finally:
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0


def choreography_options(*, method: str | None = None, seam: str | None = None,
                         beat_align: bool = True):
    """ChoreographyOptions from the CLI's ablation switches (None: the default options)."""
    if method is None and seam is None and beat_align:
        return None
    from dataclasses import replace as _replace

    from robodance.choreography import ChoreographyOptions

    kw: dict[str, object] = {"beat_align": beat_align}
    if method is not None:
        kw["method"] = method
    if seam is not None:
        kw["seam"] = seam
    try:
        return _replace(ChoreographyOptions(), **kw)
    except (TypeError, ValueError) as e:
        raise InputError(f"invalid choreography option: {e}") from None


def resolve_song(song: str | Path | None) -> tuple[Path | None, Path]:
    """(user song path or None, playable audio path). Writes the demo song when song is None."""
    if song is None:
        import getpass

        from robodance.audio.demo import write_demo_wav

        out = write_demo_wav(Path(tempfile.gettempdir()) / f"robodance-demo-song-{getpass.getuser()}.wav")
        return None, out
    p = Path(song)
    if not p.exists():
        raise InputError(f"song file {str(p)!r} does not exist")
    if p.is_dir():
        raise InputError(f"song path {str(p)!r} is a directory, expected an audio file (wav, mp3, ogg, flac)")
    return p, p


def analyze_song(song: str | Path | None, *, tracker: str = "auto", progress: Progress | None = None,
                 timings: dict[str, float] | None = None) -> tuple[Path | None, Path, MusicAnalysis]:
    """Load and analyse a song (the demo song when None); ``tracker``: robodance.audio.analysis.TRACKERS."""
    from robodance.audio.analysis import analyze_file

    timings = {} if timings is None else timings
    with _timed(timings, "audio", progress):
        song_path, audio_path = resolve_song(song)
        analysis = analyze_file(audio_path, tracker=tracker)
    return song_path, audio_path, analysis


def make_dance(
    song: str | Path | None,
    *,
    robot: str | Path | RobotProfile = "op3",
    seed: int = 0,
    rate_hz: float | None = None,
    options: object | None = None,
    analysis: MusicAnalysis | None = None,
    tracker: str = "auto",
    progress: Progress | None = None,
) -> Dance:
    """Generate a dance for ``song`` on ``robot``: every stage up to the limited trajectory.

    ``rate_hz`` is the control rate (default: the profile's bus rate). ``options`` is a
    ``robodance.choreography.ChoreographyOptions`` (ablation switches). ``analysis`` may be
    passed in to skip re-analysing the same song; ``tracker`` picks the beat tracker.
    """
    # validate the cheap inputs before any heavy stage runs
    profile = robot if isinstance(robot, RobotProfile) else load_profile(robot)
    from robodance.sim.simulate import check_model

    check_model(profile)            # a model that will not load or fit the profile, before the song is read
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, found {seed!r}")
    rate = float(rate_hz if rate_hz is not None else profile.bus.rate_hz)
    if not 1.0 <= rate <= 1000.0:
        raise InputError(f"control rate must be between 1 and 1000 Hz, got {rate:g}")
    if song is not None and analysis is None:
        resolve_song(song)

    from robodance.choreography import choreograph
    from robodance.motion.library import load_library
    from robodance.report import MIN_ARM_RANGE_FRACTION, motion_range
    from robodance.robot.collision import avoid_self_collision, contact_frames
    from robodance.robot.limits import enforce_limits
    from robodance.robot.retarget import retarget

    timings: dict[str, float] = {}
    if analysis is None:
        song_path, audio_path, analysis = analyze_song(song, tracker=tracker, progress=progress, timings=timings)
    else:
        song_path, audio_path = resolve_song(song)

    library = load_library()
    still = robot_still_placements(profile)

    def one_draw(draw: int):
        with _timed(timings, "choreography", progress):
            chor = choreograph(analysis, library, seed=seed, fps=POSE_FPS, options=options,
                               still_placements=still, draw=draw)
        with _timed(timings, "retarget", progress):
            raw = retarget(chor.poses, profile)
        with _timed(timings, "self_collision", progress):
            clear, collision_changes = avoid_self_collision(raw, profile)
        with _timed(timings, "limits", progress):
            # the choreography's beats include its fallback grid for songs with no detected beat
            traj, report = enforce_limits(clear, profile, beats_s=chor.beats_s, rate_hz=rate)
        # the limits stage reshapes the path between keyframes, which can bring an arm back
        # onto the body: verify the streamed trajectory and repair it again where it does
        for attempt in range(MAX_COLLISION_PASSES + 1):
            with _timed(timings, "self_collision", progress):
                # verified at half the repair's clearances: only a path that nearly touches is redone
                near = contact_frames(traj, profile, clearance_m=0.002, forearm_clearance_m=0.01, stride=2)
                if near.size == 0:
                    break
                if attempt == MAX_COLLISION_PASSES:
                    log.warning("%d frames still bring an arm within 2-10 mm of the body after %d repairs; "
                                "the simulation's self_collision check decides", near.size, attempt)
                    break
                clear, more = avoid_self_collision(traj, profile)
                collision_changes += more
            with _timed(timings, "limits", progress):
                traj, report = enforce_limits(clear, profile, beats_s=chor.beats_s, rate_hz=rate)
        return chor, raw, traj, replace(report, changes=collision_changes + tuple(report.changes))

    # A dance must sweep at least half of the arms' usable range (the report's check). The
    # choice of moves is seeded; a short song's few moves can miss it, so up to
    # MAX_REDRAWS other draws of the same (song, seed) are tried and the widest kept.
    with _each_warning_once("robodance.choreography.grid", "robodance.choreography.core"):
        chor, raw, traj, report = one_draw(0)
        best = motion_range(traj, profile).get("arms", 1.0)
        for draw in range(1, MAX_REDRAWS + 1):
            if best >= MIN_ARM_RANGE_FRACTION or chor.beats_s.size < 2:
                break
            log.info("the arms sweep %.2f of their range (< %.2f); drawing the choreography again (%d)",
                     best, MIN_ARM_RANGE_FRACTION, draw)
            cand = one_draw(draw)
            arms = motion_range(cand[2], profile).get("arms", 1.0)
            if arms > best:
                (chor, raw, traj, report), best = cand, arms
    return Dance(
        song_path=song_path, audio_path=audio_path, analysis=analysis, choreography=chor,
        poses=chor.poses, raw_trajectory=raw, trajectory=traj, limit_report=report,
        profile=profile, seed=seed, timings_s=timings,
    )


class _Once(logging.Filter):
    def __init__(self) -> None:
        super().__init__()
        self.seen: set[tuple[str, int, str]] = set()

    def filter(self, record: logging.LogRecord) -> bool:
        key = (record.name, record.levelno, record.getMessage())
        if key in self.seen:
            return False
        self.seen.add(key)
        return True


@contextmanager
def _each_warning_once(*loggers: str) -> Iterator[None]:
    """Each distinct message of ``loggers`` once: the choreography is drawn again (up to
    MAX_REDRAWS) for a narrow dance, and every draw repeated the song's warnings."""
    f = _Once()
    for name in loggers:
        logging.getLogger(name).addFilter(f)
    try:
        yield
    finally:
        for name in loggers:
            logging.getLogger(name).removeFilter(f)


@functools.lru_cache(maxsize=8)
def robot_still_placements(profile: RobotProfile) -> frozenset[tuple[str, float, int]]:
    """(move, beat ratio, beats per bar) placements of the built-in moves that leave some bar
    without motion on ``profile``'s joints: motion the robot cannot show (a torso lean with
    no waist, a twist about the upper arm with no shoulder yaw) does not count. Measured on
    the retargeted joint angles against the report's bar-motion threshold, with a margin
    for what the limits stage may shrink."""
    from robodance.choreography.rule import BEAT_RATIOS, stillest_bar_travel
    from robodance.motion.library import load_library
    from robodance.report import MIN_BAR_MOTION_RAD
    from robodance.robot.retarget import retarget

    moves = load_library()
    # one retarget call over the whole library (every move starts and ends in the neutral
    # pose, so chaining them adds no seams), sliced back per move
    fps = moves[0].fps
    if any(mv.fps != fps for mv in moves):
        raise ValueError("library moves must share one frame rate")
    q_all = retarget(PoseSequence(np.concatenate([mv.positions_m for mv in moves]), fps), profile).positions_rad
    bounds = np.cumsum([0] + [mv.positions_m.shape[0] for mv in moves])
    out = set()
    for mv, a, b in zip(moves, bounds[:-1], bounds[1:]):
        q = q_all[a:b]
        for c in BEAT_RATIOS:
            for bpb in range(2, 8):
                if stillest_bar_travel(q, n_beats=mv.n_beats, beat_ratio=c, beats_per_bar=bpb) < 1.5 * MIN_BAR_MOTION_RAD:
                    out.add((mv.name, c, bpb))
    return frozenset(out)


def simulate_dance(dance: Dance, *, progress: Progress | None = None):
    """Run ``dance.trajectory`` in MuJoCo; returns robodance.sim.simulate.SimResult."""
    from robodance.sim.simulate import simulate

    with _timed(dance.timings_s, "simulation", progress):
        return simulate(dance.trajectory, dance.profile, seed=dance.seed, settle_s=1.0)
