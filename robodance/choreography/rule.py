"""The "rule" planner: which move plays on which beats.

Greedy left-to-right over the beat grid. At beat ``i`` every (move, beat ratio c) with
c in {0.5, 1, 2} spanning ``k = n_beats * c`` whole music beats is a candidate, scored

    score = - w_speed  * |log2(time_warp)|           (prefer authored speed)
            - w_energy * |move.energy - music level|  (energy of music beats i..i+k)
            - w_phrase * [segment does not end on a bar start or the last beat]
            - w_phrase * [segment starts off a bar start and crosses one]
            - w_long   * max(0, bars - 2)              (phrases of 1-2 bars)
            - w_recent * [move used in the last ``variety_window`` segments]
            - w_still  * [some music bar of the placement holds still (< 3 cm travel)]
            - w_cut    * [only the first j < n_beats move beats play (a fill to the bar)]
            - w_cut_gap * (m from the cut's last pose to the move's end pose)

where time_warp = authored duration / music duration (> 1 plays faster). Candidates
with |log2(time_warp)| > log2(max_time_warp) are infeasible, and so is a segment that starts off
a bar start and crosses one without ending on one: off the bar (after a pickup, or a move that ran
into the bar), the next segment ends by the next bar start or on a later one, so the phrases fall
back onto the bars at once. (The penalty alone lost to the many crossing candidates in the softmax:
after a pickup of three beats every phrase started a beat early for half a minute, QA sweep, session
11; banning every crossing left only holds to re-phase 3/4 bars, 8 % of the song.) The previous move is
never repeated back-to-back (unless it is the only one that fits). Off the bar, where no
whole move ends on the next bar start clearly better than a hold, the first j < n_beats move
beats of a move fill up to it (scored as above, less w_cut and w_cut_gap per metre between its
last pose and the move's end pose, the gap the seam on the bar start must close): moves are 2, 4
and 8 beats, so a 5/4 or 7/4 bar had no fill but a hold, a beat of every bar (14 % of a 120-bpm
song; now 1-3 % at 70-170 bpm, session 13). Without the gap term the seams were faster (p99
keypoint speed +9-13 % in 5/4 and 7/4; with it +2 %); 4/4 dances are unchanged but for their
rare holds, 3/4 ones get a cut on up to 2 % of their beats. A "hold" (idle
sway) up to the next bar start competes with score -w_hold, and a one-beat hold is the last
resort. The choice is drawn from softmax(score / temperature) with the caller's
``numpy.random.Generator``, so a seed fixes the dance.

Seed 002 §3.2.2 (rhythm matching over time-scales 0.9-1.1, eq. 15; connectivity eq. 16;
intensity matching eq. 17) is the later "graph" method; this is its rule-based precursor.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from robodance.choreography.energy import EnergyCurve, EnergyScale
from robodance.types import Move

BEAT_RATIOS = (0.5, 1.0, 2.0)


@dataclass(frozen=True)
class RuleWeights:
    """Score weights of the rule planner (see module docstring)."""

    speed: float = 3.0
    energy: float = 1.0
    phrase: float = 1.5
    long: float = 0.5
    recent: float = 1.0
    hold: float = 3.0
    still: float = 6.0
    cut: float = 2.0
    cut_gap: float = 2.0


#: A placement is "still" when, over some music bar it covers, no keypoint travels this far (m).
STILL_TRAVEL_M = 0.03


def stillest_bar_travel(signal: np.ndarray, *, n_beats: int, beat_ratio: float, beats_per_bar: int) -> float:
    """Least travel (max over channels of peak-to-peak) of ``signal`` over any music bar of a
    move played at ``beat_ratio`` music beats per move beat (bars may start on any music beat).

    signal: (T, ...) the move's frames (keypoints in m, or joint angles in rad), T spanning
    ``n_beats`` move beats. Used to keep every bar of the dance moving.
    """
    p = np.asarray(signal).reshape(signal.shape[0], -1)
    fpb = (p.shape[0] - 1) / max(n_beats, 1)             # frames per move beat
    stride = fpb / beat_ratio                             # frames per music beat
    w = int(round(beats_per_bar * stride))
    if w >= p.shape[0] - 1:
        return float(np.ptp(p, axis=0).max())
    starts = np.arange(0.0, p.shape[0] - 1 - w + 1e-9, stride)
    return float(min(np.ptp(p[int(round(a)):int(round(a)) + w + 1], axis=0).max() for a in starts))


def _stillest_bar_travel(mv: Move, *, beat_ratio: float, beats_per_bar: int) -> float:
    """:func:`stillest_bar_travel` of the move's keypoints (m)."""
    return stillest_bar_travel(mv.positions_m, n_beats=mv.n_beats, beat_ratio=beat_ratio,
                               beats_per_bar=beats_per_bar)


@functools.lru_cache(maxsize=4096)
def _cut_gap_m(mv: Move, j: int) -> float:
    """How far (m, the farthest keypoint) the move's pose at move beat ``j`` is from its last
    pose: the distance the seam after a move cut there must close."""
    from robodance.choreography.warp import sample_move

    p = sample_move(mv, np.asarray([j, mv.n_beats], dtype=np.float64) * 60.0 / mv.tempo_bpm)
    return float(np.linalg.norm(p[0] - p[1], axis=-1).max())


@dataclass(frozen=True)
class Plan:
    """One planned stretch: beats [start_beat, end_beat] of the grid, or time span when unaligned."""

    start_beat: int
    end_beat: int
    move: int | None          # index into the library; None for a hold
    beat_ratio: float         # music beats per move beat; 0.0 for a hold
    time_warp: float          # authored duration / played duration; 1.0 for a hold
    level: int                # music energy level 1..3
    start_s: float = math.nan  # set only by the unaligned planner
    end_s: float = math.nan
    move_beats: int | None = None  # move beats played when the move is cut short (None: all of them)


def _softmax_pick(rng: np.random.Generator, scores: np.ndarray, temperature: float) -> int:
    z = (scores - scores.max()) / max(temperature, 1e-6)
    p = np.exp(z)
    return int(rng.choice(scores.size, p=p / p.sum()))


def plan_aligned(beats_s: np.ndarray, is_downbeat: np.ndarray, beats_per_bar: int, beat_energy: np.ndarray,
                 scale: EnergyScale, library: list[Move], *, rng: np.random.Generator, temperature: float,
                 max_time_warp: float, variety_window: int, weights: RuleWeights = RuleWeights(),
                 still_placements: frozenset[tuple[str, float, int]] = frozenset(),
                 cut_fills: bool = True) -> list[Plan]:
    """Plans covering beats 0..B-1 of ``beats_s`` (B,) float64 s, B >= 2.

    cut_fills: offer the first beats of a move as a fill to the bar (see the module
    docstring); the random ablation control leaves them out, so it stays a draw of whole moves.

    still_placements: extra (move name, beat ratio, beats per bar) that hold still for a
    bar on the target robot (the caller measures them, e.g. on retargeted joint angles);
    they are penalised like placements whose keypoints hold still.

    is_downbeat: (B,) bool bar starts. beat_energy: (B-1,) float64 energy of each
    inter-beat interval (:mod:`robodance.choreography.energy` units).
    """
    last = beats_s.size - 1
    boundary = is_downbeat.copy()
    boundary[last] = True
    cum_e = np.concatenate(([0.0], np.cumsum(beat_energy)))
    max_log = math.log2(max_time_warp)
    # every bar should move: a placement with a music bar that holds the pose is penalised
    still = {(m, c): (mv.name, c, beats_per_bar) in still_placements
             or _stillest_bar_travel(mv, beat_ratio=c, beats_per_bar=beats_per_bar) < STILL_TRAVEL_M
             for m, mv in enumerate(library) for c in BEAT_RATIOS}
    plans: list[Plan] = []
    history: list[int] = []

    def timing(mv: Move, n_move_beats: int, k: int) -> tuple[float, float, int] | None:
        """(|log2 warp|, warp, music level) of ``n_move_beats`` of ``mv`` over music beats i..i+k; None
        when that plays it faster or slower than max_time_warp allows (whole moves and cut fills alike)."""
        warp = n_move_beats * (60.0 / mv.tempo_bpm) / (beats_s[i + k] - beats_s[i])
        lw = abs(math.log2(warp))
        if lw > max_log:
            return None
        return lw, warp, scale.level((cum_e[i + k] - cum_e[i]) / k)

    i = 0
    while i < last:
        cands: list[tuple[float, int | None, float, int, float, int | None]] = []  # score, move, c, k, warp, j
        for m, mv in enumerate(library):
            for c in BEAT_RATIOS:
                k_f = mv.n_beats * c
                k = int(round(k_f))
                if abs(k - k_f) > 1e-9 or k < 1 or i + k > last:
                    continue
                crosses = not boundary[i] and boundary[i + 1:i + k].any()
                if crosses and not boundary[i + k]:
                    continue                        # off the bar: end by the next bar start, or on a later one
                fit = timing(mv, mv.n_beats, k)
                if fit is None:
                    continue
                lw, warp, level = fit
                s = -weights.speed * lw - weights.energy * abs(mv.energy - level)
                if not boundary[i + k]:
                    s -= weights.phrase
                if crosses:
                    s -= weights.phrase
                s -= weights.long * max(0.0, k / beats_per_bar - 2.0)
                if m in history[-variety_window:]:
                    s -= weights.recent
                if still[(m, c)] and k >= beats_per_bar:
                    s -= weights.still
                cands.append((s, m, c, k, warp, None))
        nxt = i + 1 + int(np.argmax(boundary[i + 1:]))
        # cuts only where no whole move fills to the bar start clearly better than a hold (by half
        # w_cut; review: one poor whole fill, the 2-beat move at double time, blocked every cut in 5/4
        # below 105 bpm, and a fill just above a hold lost to it in the softmax a third of the time)
        fill = max((cd[0] for cd in cands if cd[3] == nxt - i and (not history or cd[1] != history[-1])),
                   default=-math.inf)
        if cut_fills and not boundary[i] and fill < -weights.hold + 0.5 * weights.cut:
            k = nxt - i
            for m, mv in enumerate(library):              # the first j move beats, to the bar start
                for c in BEAT_RATIOS:
                    j = int(round(k / c))
                    if abs(j * c - k) > 1e-9 or not 1 <= j < mv.n_beats:
                        continue
                    fit = timing(mv, j, k)
                    if fit is None:
                        continue
                    lw, warp, level = fit
                    s = (-weights.speed * lw - weights.energy * abs(mv.energy - level) - weights.cut
                         - weights.cut_gap * _cut_gap_m(mv, j))
                    if m in history[-variety_window:]:
                        s -= weights.recent
                    cands.append((s, m, c, k, warp, j))
        fresh = [cd for cd in cands if not history or cd[1] != history[-1]]
        if fresh:
            cands = fresh
        if not boundary[i]:
            cands.append((-weights.hold, None, 0.0, nxt - i, 1.0, None))
        if not cands:
            cands.append((-weights.hold, None, 0.0, 1, 1.0, None))
        pick = cands[_softmax_pick(rng, np.asarray([cd[0] for cd in cands]), temperature)]
        _, m, c, k, warp, j = pick
        level = scale.level((cum_e[i + k] - cum_e[i]) / k)
        if m is None and plans and plans[-1].move is None:  # merge consecutive holds
            prev = plans.pop()
            plans.append(Plan(prev.start_beat, i + k, None, 0.0, 1.0,
                              scale.level((cum_e[i + k] - cum_e[prev.start_beat]) / (i + k - prev.start_beat))))
        else:
            plans.append(Plan(i, i + k, m, c, warp, level, move_beats=j))
        if m is not None:
            history.append(m)
        i += k
    return plans


def plan_unaligned(start_s: float, end_s: float, curve: EnergyCurve, scale: EnergyScale, library: list[Move], *,
                   rng: np.random.Generator, temperature: float, variety_window: int,
                   weights: RuleWeights = RuleWeights()) -> list[Plan]:
    """Plans for ``beat_align=False``: moves back to back at their authored tempo from ``start_s``.

    No beat mapping, no warping (time_warp = 1): each move lasts n_beats * 60 / tempo_bpm s.
    Moves are chosen by energy and variety only; the time left before ``end_s`` that no
    move fits in is a hold. start_beat/end_beat are -1 (filled in by the caller).
    """
    plans: list[Plan] = []
    history: list[int] = []
    durs = np.asarray([mv.n_beats * 60.0 / mv.tempo_bpm for mv in library])
    t = start_s
    while True:
        cands = []
        levels = scale.levels(curve.mean(np.full(durs.size, t), t + durs))
        for m, mv in enumerate(library):
            dur = float(durs[m])
            if t + dur > end_s + 1e-6:
                continue
            level = int(levels[m])
            s = -weights.energy * abs(mv.energy - level)
            if m in history[-variety_window:]:
                s -= weights.recent
            cands.append((s, m, dur, level))
        fresh = [cd for cd in cands if not history or cd[1] != history[-1]]
        cands = fresh or cands
        if not cands:
            break
        s, m, dur, level = cands[_softmax_pick(rng, np.asarray([cd[0] for cd in cands]), temperature)]
        plans.append(Plan(-1, -1, m, 1.0, 1.0, level, start_s=t, end_s=t + dur))
        history.append(m)
        t += dur
    if end_s - t > 1e-6:
        plans.append(Plan(-1, -1, None, 0.0, 1.0, scale.level(curve.mean1(t, end_s)), start_s=t, end_s=end_s))
    return plans
