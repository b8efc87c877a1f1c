"""choreograph(): a song's analysis and a move library in, a beat-synchronous dance out.

Steps (method "rule"):
1. beat grid with bars (:func:`robodance.choreography.grid.beat_grid`), with fallbacks;
2. music energy per beat normalised per song into 3 levels (:mod:`.energy`);
3. greedy seeded choice of (move, beat ratio) per phrase (:mod:`.rule`);
4. each move time-warped onto the segment's real beat times (:mod:`.warp`);
5. pieces concatenated on the output frame grid, seams cross-faded, starting from and
   returning to the neutral pose (:mod:`.seams`).
"""

from __future__ import annotations

import logging
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np

from robodance.choreography.energy import EnergyCurve, energy_scale, frame_energy
from robodance.choreography.grid import beat_grid
from robodance.choreography.rule import Plan, RuleWeights, plan_aligned, plan_unaligned
from robodance.choreography.seams import Piece, assemble, idle_sway
from robodance.choreography.warp import monotone_cubic, move_time_knots, sample_move
from robodance.errors import InputError, MotionError
from robodance.motion.skeleton import N_JOINTS
from robodance.types import Move, MusicAnalysis, PoseSequence

log = logging.getLogger(__name__)

METHODS = ("rule", "random", "graph")
PLANNED_METHODS = ("alignment", "mdn")
SEAMS = ("blend", "none")
NO_BEAT = ("tempo", "sway")
#: Beat period of the idle sway when the song has no beat grid at all.
IDLE_PERIOD_S = 1.0


@dataclass(frozen=True)
class ChoreographyOptions:
    """Knobs of :func:`choreograph`, including the ablation switches.

    method: "rule" (moves scored by tempo, energy, phrasing and variety), or "random"
        (the control of the evaluation: every feasible placement equally likely, with
        the same beat fitting, warping and seams), or "graph" (seed 002 §3.2.2 motion-graph
        retrieval, :mod:`.graph`; with beat_align=False it falls back to the unaligned
        planner); "alignment"/"mdn" are planned.
    seam: "blend" (cross-fade ``seam_blend_s`` around every seam and at the ends) or
        "none" (plain concatenation, for the ablation).
    beat_align: True warps every move onto the music's beats; False plays every move
        at its authored tempo, back to back from the first beat (the ablation).
    seam_blend_s: width of each cross-fade window, seconds.
    temperature: softmax temperature of the seeded move choice (lower = greedier).
    max_time_warp: largest playback speed-up (and inverse slow-down) allowed after
        beat mapping: 1.5 allows 0.67x..1.5x. Because the beat ratios 0.5/1/2 are an
        octave apart, any >= sqrt(2) leaves every move a feasible ratio.
    variety_window: a move used in the last this-many segments is penalised.
    idle_sway_rad: upper-body roll amplitude of holds and of the no-beat idle sway.
    no_beat: what to dance when the song has fewer than 2 beats: "tempo" (moves on a
        steady grid at ``analysis.tempo_bpm`` when it is 30-300 bpm, else sway) or
        "sway" (only the gentle idle sway). Either way a warning is logged.
    """

    method: str = "rule"
    seam: str = "blend"
    beat_align: bool = True
    seam_blend_s: float = 0.2
    temperature: float = 0.5
    max_time_warp: float = 1.5
    variety_window: int = 3
    idle_sway_rad: float = 0.05
    no_beat: str = "tempo"

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise InputError for an unknown method/seam or an out-of-range number."""
        if self.method not in METHODS:
            extra = " (planned, not implemented yet)" if self.method in PLANNED_METHODS else ""
            raise InputError(f"choreography method {self.method!r}{extra} is not available; "
                             f"use one of: {', '.join(METHODS)}")
        if self.no_beat not in NO_BEAT:
            raise InputError(f"no_beat {self.no_beat!r} is unknown; use one of: {', '.join(NO_BEAT)}")
        if self.seam not in SEAMS:
            raise InputError(f"seam {self.seam!r} is unknown; use one of: {', '.join(SEAMS)}")
        checks = [("seam_blend_s", self.seam_blend_s, 0.0, 5.0), ("temperature", self.temperature, 1e-3, 100.0),
                  ("max_time_warp", self.max_time_warp, 1.0, 8.0), ("variety_window", self.variety_window, 0, 100),
                  ("idle_sway_rad", self.idle_sway_rad, 0.0, 0.5)]
        for name, val, lo, hi in checks:
            if not (isinstance(val, numbers.Real) and math.isfinite(val) and lo <= val <= hi):
                raise InputError(f"ChoreographyOptions.{name}={val!r} is out of range; expected {lo}..{hi}")


@dataclass(frozen=True)
class SegmentChoice:
    """One stretch of the dance: which move plays on which part of the music.

    kind: "intro" (neutral before the first beat), "move", "hold" (idle sway on beats
    no move fits), "outro" (neutral after the last beat).
    start_s/end_s: music time of the stretch, seconds. start_beat/end_beat: indices into
    ``Choreography.beats_s`` of its first and last beat (-1 where there is none; for
    ``beat_align=False`` the nearest beats). beat_ratio: music beats per move beat
    (0.5 double-time, 1, 2 half-time; 0 for non-moves). time_warp: authored duration /
    played duration (> 1 = faster than authored; 1 for non-moves). energy: music energy
    level 1..3 of the stretch; move_energy: the move's own level.
    """

    kind: str
    start_s: float
    end_s: float
    start_beat: int
    end_beat: int
    move_name: str | None
    beat_ratio: float
    time_warp: float
    energy: int
    move_energy: int | None = None


@dataclass(frozen=True, eq=False)
class Choreography:
    """A dance for one song.

    poses: the dance at the requested fps, frames at t = i / fps covering 0..duration_s.
    segments: contiguous, covering [0, poses' end). beats_s: (B,) float64 the beat grid
    danced to (the song's beats, or the fallback grid); downbeats_s: (D,) float64 bar
    starts. beat_source: "analysis" | "tempo" | "none". notes: warnings for the user.
    """

    poses: PoseSequence
    segments: tuple[SegmentChoice, ...]
    beats_s: np.ndarray
    downbeats_s: np.ndarray
    beat_source: str
    seed: int
    options: ChoreographyOptions
    notes: tuple[str, ...] = ()


def _validate_library(library: Sequence[Move]) -> list[Move]:
    moves = list(library)
    if not moves:
        raise InputError("the move library is empty; expected at least one Move "
                         "(load the built-in library with robodance.motion.library.load_library())")
    for mv in moves:
        pos = np.asarray(mv.positions_m)
        where = f"move {mv.name!r}"
        if pos.ndim != 3 or pos.shape[1:] != (N_JOINTS, 3) or pos.shape[0] < 2:
            raise MotionError(f"{where}: expected positions_m of shape (T>=2, {N_JOINTS}, 3), found {pos.shape}")
        if not np.isfinite(pos).all():
            raise MotionError(f"{where}: positions_m contains NaN or inf; fix or drop the move")
        if not (math.isfinite(mv.tempo_bpm) and mv.tempo_bpm > 0 and mv.n_beats >= 1
                and math.isfinite(mv.fps) and mv.fps > 0):
            raise MotionError(f"{where}: expected tempo_bpm > 0, n_beats >= 1, fps > 0; found "
                              f"{mv.tempo_bpm!r}, {mv.n_beats!r}, {mv.fps!r}")
        expected = round(mv.n_beats * 60.0 / mv.tempo_bpm * mv.fps) + 1
        if abs(pos.shape[0] - expected) > 1:
            raise MotionError(f"{where}: {mv.n_beats} beats at {mv.tempo_bpm} bpm and {mv.fps} fps need "
                              f"{expected} frames (last frame on the next beat), found {pos.shape[0]}")
    return moves


def default_neutral_pose(library: Sequence[Move]) -> np.ndarray:
    """(J, 3) float32 neutral pose: ``robodance.motion.pose.neutral_pose()`` if available,
    else the mean of the library's start and end poses (moves start and end near neutral)."""
    try:
        from robodance.motion.pose import neutral_pose
    except ImportError:
        neutral_pose = None
    if neutral_pose is not None:
        pose = np.asarray(neutral_pose(), dtype=np.float32)
        if pose.shape == (N_JOINTS, 3):
            return pose
        log.warning("robodance.motion.pose.neutral_pose() has shape %s, expected (%d, 3); "
                    "using the library's mean start/end pose", pose.shape, N_JOINTS)
    ends = np.concatenate([np.stack([m.start_pose, m.end_pose]) for m in library])
    return ends.mean(axis=0).astype(np.float32)


def _nearest_beat(beats: np.ndarray, t: float) -> int:
    if beats.size == 0:
        return -1
    return int(np.argmin(np.abs(beats - t)))


def choreograph(analysis: MusicAnalysis, library: Sequence[Move], *, seed: int, fps: float,
                options: ChoreographyOptions | None = None,
                neutral_pose_m: np.ndarray | None = None,
                still_placements: frozenset[tuple[str, float, int]] = frozenset()) -> Choreography:
    """Build a dance for ``analysis`` from ``library``, deterministic for a given ``seed``.

    still_placements: (move name, beat ratio, beats per bar) known to hold still for a
    whole bar on the target robot (see :func:`robodance.choreography.rule.stillest_bar_travel`);
    the planner avoids them.

    fps: output frame rate (frames at i / fps, i = 0 .. ceil(duration_s * fps) - 1).
    neutral_pose_m: (J, 3) metres, the pose the dance starts from and returns to
    (default :func:`default_neutral_pose`). Raises InputError for a bad fps, duration,
    option or empty library, MotionError for a malformed move.
    """
    opts = options or ChoreographyOptions()
    opts.validate()  # cheap; also covers options mutated after construction
    if not (isinstance(fps, numbers.Real) and math.isfinite(fps) and fps > 0):
        raise InputError(f"fps must be a positive number of frames per second, found {fps!r}")
    if not (isinstance(seed, numbers.Integral) and seed >= 0):
        raise InputError(f"seed must be a non-negative integer, found {seed!r}")
    dur = float(analysis.duration_s)
    if not (math.isfinite(dur) and dur > 0):
        raise InputError(f"the song's duration_s must be positive, found {analysis.duration_s!r}")
    moves = _validate_library(library)
    neutral = (np.asarray(neutral_pose_m, dtype=np.float32) if neutral_pose_m is not None
               else default_neutral_pose(moves))
    if neutral.shape != (N_JOINTS, 3):
        raise InputError(f"neutral_pose_m must have shape ({N_JOINTS}, 3), found {neutral.shape}")

    rng = np.random.default_rng(int(seed))
    grid = beat_grid(analysis, tempo_fallback=opts.no_beat == "tempo")
    notes = list(grid.notes)
    n_frames = max(1, math.ceil(dur * fps - 1e-9))
    end_s = max(dur, (n_frames - 1) / fps)
    fr = float(analysis.frame_rate_hz) if math.isfinite(analysis.frame_rate_hz) and analysis.frame_rate_hz > 0 else 1.0
    curve = EnergyCurve(frame_energy(analysis), frame_rate_hz=fr)
    beats = grid.beats_s

    def neutral_piece(t0: float, t1: float) -> Piece:
        return Piece(t0, t1, lambda t: np.repeat(neutral[None], t.size, axis=0))

    def sway_piece(t0: float, t1: float, g: np.ndarray) -> Piece:
        return Piece(t0, t1, lambda t: idle_sway(neutral, t, grid_s=g, amplitude_rad=opts.idle_sway_rad))

    pieces: list[Piece] = []
    segs: list[SegmentChoice] = []

    if beats.size < 2:
        g = np.arange(0.0, end_s + 2 * IDLE_PERIOD_S, IDLE_PERIOD_S)
        pieces.append(sway_piece(0.0, end_s, g))
        segs.append(SegmentChoice("hold", 0.0, end_s, -1, -1, None, 0.0, 1.0, 2))
        if grid.source != "none":
            msg = f"only {beats.size} beat(s) fit in the {dur:.2f} s song; the robot will only sway gently"
            notes.append(msg)
            log.warning(msg)
    else:
        beat_e = curve.mean(beats[:-1], beats[1:])
        scale = energy_scale(beat_e)
        if beats[0] > 0:
            pieces.append(neutral_piece(0.0, float(beats[0])))
            segs.append(SegmentChoice("intro", 0.0, float(beats[0]), -1, 0, None, 0.0, 1.0,
                                      scale.level(curve.mean1(0.0, float(beats[0])))))
        # "random": all score weights zero, so the softmax draw is uniform over placements
        weights = RuleWeights(*(0.0 for _ in fields(RuleWeights))) if opts.method == "random" else RuleWeights()
        if opts.method == "graph" and opts.beat_align:
            from robodance.choreography.graph import plan_graph

            plans = plan_graph(beats, grid.is_downbeat(), grid.beats_per_bar, beat_e, scale, moves,
                               onset_strength=analysis.onset_strength, frame_rate_hz=fr, rng=rng,
                               temperature=opts.temperature, max_time_warp=opts.max_time_warp,
                               variety_window=opts.variety_window, neutral_pose_m=neutral,
                               still_placements=still_placements)
        elif opts.beat_align:
            plans = plan_aligned(beats, grid.is_downbeat(), grid.beats_per_bar, beat_e, scale, moves, rng=rng,
                                 temperature=opts.temperature, max_time_warp=opts.max_time_warp,
                                 variety_window=opts.variety_window, weights=weights,
                                 still_placements=still_placements)
        else:
            if opts.method == "graph":
                msg = ("method 'graph' matches moves to beats; with beat_align=False the moves are "
                       "chosen by the unaligned rule planner instead")
                notes.append(msg)
                log.info(msg)
            plans = plan_unaligned(float(beats[0]), float(beats[-1]), curve, scale, moves, rng=rng,
                                   temperature=opts.temperature, variety_window=opts.variety_window,
                                   weights=weights)
        for p in plans:
            p_piece, seg = _realise(p, moves, beats, sway_piece)
            pieces.append(p_piece)
            segs.append(seg)
        if end_s > beats[-1]:
            pieces.append(neutral_piece(float(beats[-1]), end_s))
            segs.append(SegmentChoice("outro", float(beats[-1]), end_s, beats.size - 1, -1, None, 0.0, 1.0,
                                      scale.level(curve.mean1(float(beats[-1]), end_s))))

    positions = assemble(pieces, n_frames=n_frames, fps=float(fps), seam=opts.seam, blend_s=opts.seam_blend_s,
                         neutral_m=neutral)
    n_moves = sum(s.kind == "move" for s in segs)
    log.info("choreographed %.1f s: %d segments (%d moves) on %d beats (%s), seed %d",
             dur, len(segs), n_moves, beats.size, grid.source, int(seed))
    return Choreography(poses=PoseSequence(positions_m=positions, fps=float(fps)), segments=tuple(segs),
                        beats_s=beats.copy(), downbeats_s=grid.downbeats_s.copy(), beat_source=grid.source,
                        seed=int(seed), options=opts, notes=tuple(notes))


def _realise(p: Plan, moves: list[Move], beats: np.ndarray, sway_piece) -> tuple[Piece, SegmentChoice]:
    """The Piece and SegmentChoice of one plan."""
    aligned = p.start_beat >= 0
    t0 = float(beats[p.start_beat]) if aligned else p.start_s
    t1 = float(beats[p.end_beat]) if aligned else p.end_s
    b0 = p.start_beat if aligned else _nearest_beat(beats, t0)
    b1 = p.end_beat if aligned else _nearest_beat(beats, t1)
    if p.move is None:
        return sway_piece(t0, t1, beats), SegmentChoice("hold", t0, t1, int(b0), int(b1), None, 0.0, 1.0, int(p.level))
    mv = moves[p.move]
    if aligned:
        kt, ktau = move_time_knots(beats, start_beat=p.start_beat, beat_ratio=p.beat_ratio,
                                   n_move_beats=mv.n_beats, move_beat_period_s=60.0 / mv.tempo_bpm)
        piece = Piece(t0, t1, lambda t, mv=mv, kt=kt, ktau=ktau: sample_move(mv, monotone_cubic(t, kt, ktau)))
    else:
        piece = Piece(t0, t1, lambda t, mv=mv, t0=t0: sample_move(mv, t - t0))
    seg = SegmentChoice("move", t0, t1, int(b0), int(b1), mv.name, float(p.beat_ratio), float(p.time_warp),
                        int(p.level), int(mv.energy))
    return piece, seg
