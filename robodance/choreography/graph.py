"""The "graph" planner: seed 002 §3.2.2 motion-graph retrieval on the beat grid.

The music is cut into phrases of 1-2 bars that start and end on bar starts (a pickup before
the first bar, irregular bars and metres the moves do not fit, such as 3/4, get shorter
pieces at a phrasing penalty). Every (move, beat ratio c) spanning ``k = n_beats * c`` whole
music beats, k <= max(2 bars, 4 beats), is a candidate node at a phrase start.
Each node is scored with the seed's matching terms, and a seeded beam search over the
directed motion graph (nodes = placed moves, edges = connectable consecutive moves)
picks the sequence with the best total score:

    node  = bars * ( w_rhythm    * R       (eq. 15: rhythm match in [0, 1], over time-scale
                                           s in 0.90..1.10 step 0.05 and shift f0)
                   + w_intensity * BC      (eq. 17: Bhattacharyya coefficient in [0, 1] of the
                                           music and motion intensity histograms)
                   - w_speed * |log2(time_warp)| )
            - w_still  * [some music bar of the placement holds still]   (as rule.py)
            - w_phrase * [does not end on a bar start]
            - w_phrase * [starts off a bar start and crosses one]

    edge  = - w_conn   * D / (k * J * CONN_SCALE_M)   (eq. 16: window distance between the
                                        last k frames of the previous move and the first
                                        k frames of the next, metres)
            - w_recent * [move used in the last ``variety_window`` segments]
            - w_reuse  * (times the move was used earlier in the dance)
    hold  = - w_hold (to the next bar start), - w_hold - w_still for a whole-bar hold

(``bars = k / beats_per_bar``, so a 2-bar move and two 1-bar moves compete fairly.)
Music rhythm F_R^Mc of eq. 15 is a bump on every beat of the grid plus one on every
off-beat eighth weighted by its onset strength relative to the beats; motion rhythm
F_R^Mo is a bump on every kinematic beat (local minimum of keypoint speed) of the move,
mapped to music beats by the beat ratio. Both live on a grid of GRID_PER_BEAT samples per
music beat, so the time-scale s absorbs up to 10 % of tempo drift inside the phrase and
f0 up to a quarter beat of offset. The move itself is then warped onto the real beats
(:mod:`.warp`) like every other method; s and f0 only score the match. Intensity
histograms of eq. 17: music = onset strength averaged over one beat / its 95th percentile
over the song, motion = mean keypoint speed averaged over one move beat, at the played
speed, / the library's 95th percentile, both binned into N_BINS over 0..1.5.

Edges whose mean window distance exceeds ``CONNECT_MAX_M`` are absent from the graph
(eq. 16 "connectable"); a back-to-back repeat of the same move costs ``w_repeat`` (so it
happens only when nothing else fits). The search is a beam search (an equivalent of the
seed's depth-first traversal with pruning): hypotheses advance phrase by phrase, and at
every beat only the ``beam_width`` best hypotheses (one per last move and recent history)
survive. Seeded diversity: every move gets a preference ``temperature * N(0, 1)`` per
block of NOISE_BLOCK_BARS bars, drawn from the caller's ``numpy.random.Generator`` and
added per bar to its node score (the same seed gives the same dance, different seeds
differ; noise per bar, not per transition, so it does not favour short phrases).

Per-move features (kinematic beats, rhythm curves over all scales/shifts, speed samples,
connectivity windows) are computed once per library and cached.
"""

from __future__ import annotations

import hashlib
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from robodance.choreography.energy import EnergyScale
from robodance.choreography.rule import (
    BEAT_RATIOS,
    STILL_TRAVEL_M,
    Plan,
    _stillest_bar_travel,
)
from robodance.types import Move

log = logging.getLogger(__name__)

#: Time-scales of the rhythm match (seed 002 §3.2.2: 0.9 to 1.1 in steps of 0.05).
SCALES = tuple(round(0.9 + 0.05 * i, 2) for i in range(5))
#: Samples per music beat of the normalised rhythm grid of eq. 15.
GRID_PER_BEAT = 8
#: Shifts f0 of eq. 15, in grid samples (up to a quarter beat either way).
SHIFTS = tuple(range(-GRID_PER_BEAT // 4, GRID_PER_BEAT // 4 + 1))
#: Gaussian width of a rhythm point on the grid, samples (1/8 beat).
RHYTHM_SIGMA = 1.0
#: Window length k of eq. 16, authored frames.
CONN_WINDOW = 6
#: Mean joint distance (m) that costs one unit of w_conn.
CONN_SCALE_M = 0.05
#: Mean joint distance (m) above which two moves are not connectable (no graph edge).
CONNECT_MAX_M = 0.15
#: Histogram bins of eq. 17 over normalised intensity 0..INTENSITY_MAX.
N_BINS = 8
INTENSITY_MAX = 1.5
#: Playback speed-ups at which the motion intensity histograms are tabulated (1/24 octave
#: steps over the whole allowed time-warp range 1/8..8); the nearest one is used.
WARP_STEPS_PER_OCTAVE = 24
WARP_LEVELS = 2.0 ** (np.arange(-3 * WARP_STEPS_PER_OCTAVE, 3 * WARP_STEPS_PER_OCTAVE + 1) / WARP_STEPS_PER_OCTAVE)
#: Music bars over which the seeded per-move preference noise stays the same.
NOISE_BLOCK_BARS = 4


@dataclass(frozen=True)
class GraphWeights:
    """Score weights of the graph planner (see module docstring)."""

    rhythm: float = 2.0
    intensity: float = 2.0
    conn: float = 1.0
    speed: float = 3.0
    phrase: float = 1.5
    recent: float = 1.0
    hold: float = 3.0
    still: float = 6.0
    repeat: float = 10.0
    reuse: float = 0.6


@dataclass(frozen=True)
class RhythmMatch:
    """Result of eq. 15: normalised score in [0, 1] and the maximising time-scale and shift."""

    score: float
    scale: float
    shift: float


# ----------------------------------------------------------------------------- equations


def keypoint_speed(positions_m: np.ndarray, *, fps: float) -> np.ndarray:
    """(T,) float64 mean keypoint speed (m/s) of ``positions_m`` (T, J, 3) at ``fps``.

    Central differences inside, one-sided at the ends."""
    p = np.asarray(positions_m, dtype=np.float64)
    if p.shape[0] < 2:
        return np.zeros(p.shape[0])
    v = np.gradient(p, 1.0 / float(fps), axis=0)
    return np.linalg.norm(v, axis=-1).mean(axis=-1)


def kinematic_beats(positions_m: np.ndarray, *, fps: float, min_dip: float = 0.15) -> np.ndarray:
    """(P,) float64 frame indices of the motion's rhythm points (seed 002 §3.2.2).

    Rhythm points are the local minima of the (3-frame smoothed) mean keypoint speed
    (kinematic beats: where the motion stops and turns), kept only where the speed dips by at
    least ``min_dip`` times the motion's peak speed below the highest speed on either side
    before the next minimum. The first and last frames (rest in the neutral pose) are
    excluded. positions_m: (T, J, 3) metres.
    """
    sp = keypoint_speed(positions_m, fps=fps)
    if sp.size < 5 or sp.max() <= 1e-9:
        return np.zeros(0)
    sm = np.convolve(np.pad(sp, 1, mode="edge"), np.ones(3) / 3.0, mode="valid")
    inner = np.arange(1, sm.size - 1)
    is_min = (sm[inner] <= sm[inner - 1]) & (sm[inner] < sm[inner + 1])
    cand = inner[is_min]
    if cand.size == 0:
        return np.zeros(0)
    # prominence: highest speed between this minimum and its neighbouring minima (or the ends)
    bounds = np.concatenate(([0], cand, [sm.size - 1]))
    thr = min_dip * sm.max()
    keep = []
    for n, f in enumerate(cand):
        left = sm[bounds[n]:f + 1].max()
        right = sm[f:bounds[n + 2] + 1].max()
        if min(left, right) - sm[f] >= thr:
            keep.append(f)
    return np.asarray(keep, dtype=np.float64)


def rhythm_curve(points: np.ndarray, *, x: np.ndarray, weights: np.ndarray | None = None,
                 sigma: float = RHYTHM_SIGMA) -> np.ndarray:
    """Rhythm signal F_R at positions ``x`` (..., L): the max over rhythm ``points`` (P,) of
    ``weight * exp(-(x - p)^2 / (2 sigma^2))``, in [0, 1]; zeros when there are no points.
    Same units for x, points and sigma (grid samples)."""
    pts = np.asarray(points, dtype=np.float64).ravel()
    xx = np.asarray(x, dtype=np.float64)
    if pts.size == 0:
        return np.zeros(xx.shape)
    w = np.ones(pts.size) if weights is None else np.asarray(weights, dtype=np.float64).ravel()
    g = np.exp(-0.5 * ((xx[..., None] - pts) / sigma) ** 2) * w
    return g.max(axis=-1)


def _eq15_terms(music: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """sum_f Mc(f) * Mo(f) / (Mc(f) + Mo(f)) over the last axis (0 where both are 0)."""
    den = music + motion
    return np.sum(np.where(den > 1e-12, music * motion / np.maximum(den, 1e-12), 0.0), axis=-1)


def motion_rhythm_table(points: np.ndarray, *, length: int, scales: Sequence[float] = SCALES,
                        shifts: Sequence[float] = SHIFTS, sigma: float = RHYTHM_SIGMA) -> np.ndarray:
    """(S * F0, L) float64: F_R^Mo(s * f + f0) of eq. 15 for every scale s and shift f0
    (scale-major order) at f = 0 .. length-1; ``points`` (P,) rhythm points in grid samples."""
    f = np.arange(length, dtype=np.float64)
    x = np.asarray([s * f + f0 for s in scales for f0 in shifts])
    return rhythm_curve(points, x=x, sigma=sigma)


def rhythm_match(music: np.ndarray, motion_points: np.ndarray, *, scales: Sequence[float] = SCALES,
                 shifts: Sequence[float] = SHIFTS, sigma: float = RHYTHM_SIGMA) -> RhythmMatch:
    """Seed 002 eq. 15, rhythm matching degree of a music and a motion segment:

        max_{s, f0} sum_{f=1}^{L} F_R^Mc(f) F_R^Mo(s f + f0) / (F_R^Mc(f) + F_R^Mo(s f + f0))

    music: (L,) float64 music rhythm signal F_R^Mc in [0, 1] on the grid. motion_points:
    (P,) float64 the motion's rhythm points in the same grid samples (F_R^Mo is their
    Gaussian bumps, :func:`rhythm_curve`). The score is divided by sum_f F_R^Mc(f) / 2 (its
    value when the motion matches the music exactly), so 1 is a perfect match, 0 none.
    """
    mc = np.asarray(music, dtype=np.float64)
    table = motion_rhythm_table(motion_points, length=mc.size, scales=scales, shifts=shifts, sigma=sigma)
    raw = _eq15_terms(mc[None], table)
    best = int(np.argmax(raw))
    norm = 0.5 * float(mc.sum())
    return RhythmMatch(score=float(raw[best] / norm) if norm > 0 else 0.0,
                       scale=float(scales[best // len(shifts)]), shift=float(shifts[best % len(shifts)]))


def window_distance(prev_m: np.ndarray, next_m: np.ndarray, *, window: int = CONN_WINDOW) -> float:
    """Seed 002 eq. 16: D(f_i, f_j) = sum_{l=0}^{k-1} diff(f_{i-k+1+l}, f_{j+l}) with f_i the
    last frame of ``prev_m`` (T1, J, 3), f_j the first frame of ``next_m`` (T2, J, 3) and
    diff the sum over joints of the Euclidean distance, metres. k = min(window, T1, T2)."""
    a = np.asarray(prev_m, dtype=np.float64)
    b = np.asarray(next_m, dtype=np.float64)
    k = int(min(window, a.shape[0], b.shape[0]))
    return float(np.linalg.norm(a[a.shape[0] - k:] - b[:k], axis=-1).sum())


def bhattacharyya(p: np.ndarray, q: np.ndarray) -> float:
    """Seed 002 eq. 17: D = sum_f sqrt(p(f) / sum p * q(f) / sum q), the Bhattacharyya
    coefficient of two non-negative histograms (N,) (1 identical shape, 0 disjoint;
    0 when either is all zero)."""
    a = np.clip(np.asarray(p, dtype=np.float64), 0.0, None)
    b = np.clip(np.asarray(q, dtype=np.float64), 0.0, None)
    sa, sb = a.sum(axis=-1, keepdims=True), b.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.sqrt(np.where(sa > 0, a / sa, 0.0) * np.where(sb > 0, b / sb, 0.0)).sum(axis=-1)
    return float(out) if np.ndim(out) == 0 else out


def box_mean(x: np.ndarray, width: int) -> np.ndarray:
    """(N,) float64 centred moving mean of ``x`` (N,) over ``width`` samples (edge-padded);
    the intensity envelopes of eq. 17 are one beat wide."""
    a = np.asarray(x, dtype=np.float64).ravel()
    w = max(int(width), 1)
    if a.size == 0 or w == 1:
        return a.copy()
    pad = np.pad(a, (w // 2, w - 1 - w // 2), mode="edge")
    c = np.concatenate(([0.0], np.cumsum(pad)))
    return (c[w:] - c[:-w]) / w


def intensity_histogram(values: np.ndarray, *, n_bins: int = N_BINS, vmax: float = INTENSITY_MAX) -> np.ndarray:
    """(n_bins,) float64 counts of normalised intensity ``values`` clipped to [0, vmax]."""
    v = np.clip(np.asarray(values, dtype=np.float64).ravel(), 0.0, vmax)
    return np.histogram(v, bins=n_bins, range=(0.0, vmax))[0].astype(np.float64)


# ----------------------------------------------------------------------------- per-move features


@dataclass(frozen=True, eq=False)
class _Features:
    """Per-library features, computed once (see :func:`_library_features`)."""

    nodes: tuple[tuple[int, float, int], ...]   # (move, beat ratio, span in music beats)
    tables: dict[int, tuple[np.ndarray, np.ndarray]]  # span -> (node ids (N,), (N, S*F0, L) eq. 15 tables)
    speed_hist: np.ndarray                      # (M, Q, N_BINS) motion intensity histograms at warp WARP_LEVELS[q]
    conn: np.ndarray                            # (M+1, M+1) mean eq. 16 distance m; index M = neutral/hold
    beat_frac: np.ndarray                       # (M,) how many kinematic beats exist (diagnostics)
    still_travel: dict                          # beats per bar -> (N,) stillest-bar keypoint travel m per node


_CACHE: dict[bytes, _Features] = {}
_CACHE_MAX = 16


def _library_key(library: Sequence[Move], neutral: np.ndarray) -> bytes:
    h = hashlib.blake2b(digest_size=16)
    for mv in library:
        h.update(f"{mv.name}|{mv.tempo_bpm!r}|{mv.n_beats}|{mv.fps!r}|".encode())
        h.update(np.ascontiguousarray(mv.positions_m, dtype=np.float32).tobytes())
    h.update(np.ascontiguousarray(neutral, dtype=np.float32).tobytes())
    return h.digest()


def _library_features(library: Sequence[Move], neutral: np.ndarray) -> _Features:
    key = _library_key(library, neutral)
    feat = _CACHE.get(key)
    if feat is not None:
        return feat
    n = len(library)
    nodes: list[tuple[int, float, int]] = []
    by_span: dict[int, list[tuple[int, np.ndarray]]] = {}
    speeds = []
    n_points = np.zeros(n)
    for m, mv in enumerate(library):
        fpb = (mv.positions_m.shape[0] - 1) / mv.n_beats          # authored frames per move beat
        speeds.append(box_mean(keypoint_speed(mv.positions_m, fps=mv.fps), int(round(fpb))))
        kb = kinematic_beats(mv.positions_m, fps=mv.fps) / fpb     # move-beat units
        n_points[m] = kb.size
        for c in BEAT_RATIOS:
            k_f = mv.n_beats * c
            k = int(round(k_f))
            if abs(k - k_f) > 1e-9 or k < 1:
                continue
            nodes.append((m, c, k))
            table = motion_rhythm_table(kb * c * GRID_PER_BEAT, length=k * GRID_PER_BEAT)
            by_span.setdefault(k, []).append((len(nodes) - 1, table))
    tables = {k: (np.asarray([i for i, _ in v], dtype=np.int64), np.stack([t for _, t in v]))
              for k, v in by_span.items()}
    ref = float(np.percentile(np.concatenate(speeds), 95)) or 1.0
    edges = np.linspace(0.0, INTENSITY_MAX, N_BINS + 1)
    speed_hist = np.zeros((n, WARP_LEVELS.size, N_BINS))
    for m, sp in enumerate(speeds):
        srt = np.sort(sp / ref)
        below = np.searchsorted(srt, edges[None, :] / WARP_LEVELS[:, None], side="left")  # (Q, N_BINS+1)
        cnt = np.diff(below, axis=1).astype(np.float64)
        cnt[:, -1] += srt.size - below[:, -1]          # faster than the top edge: top bin
        speed_hist[m] = cnt
    # eq. 16 between every end window and every start window; row/column n is the neutral pose
    nj = library[0].positions_m.shape[1]
    neutral_win = np.repeat(np.asarray(neutral, dtype=np.float64)[None], CONN_WINDOW, axis=0)
    ends = [np.asarray(mv.positions_m[-CONN_WINDOW:], dtype=np.float64) for mv in library] + [neutral_win]
    starts = [np.asarray(mv.positions_m[:CONN_WINDOW], dtype=np.float64) for mv in library] + [neutral_win]
    conn = np.zeros((n + 1, n + 1))
    for a, e in enumerate(ends):
        for b, s in enumerate(starts):
            k = min(e.shape[0], s.shape[0])
            conn[a, b] = window_distance(e, s, window=CONN_WINDOW) / (k * nj)
    feat = _Features(nodes=tuple(nodes), tables=tables, speed_hist=speed_hist, conn=conn, beat_frac=n_points, still_travel={})
    if len(_CACHE) >= _CACHE_MAX:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = feat
    log.debug("graph features: %d nodes, %d moves, kinematic beats per move %.1f (mean)",
              len(nodes), n, float(n_points.mean()) if n else 0.0)
    return feat


# ----------------------------------------------------------------------------- music features


def _music_rhythm(beats_s: np.ndarray, onset_at) -> np.ndarray:
    """(B-1,) float64 weight of the off-beat eighth in each inter-beat interval: its onset
    strength relative to the mean onset on the beats, clipped to [0, 1]."""
    off = 0.5 * (beats_s[:-1] + beats_s[1:])
    on_beat = onset_at(beats_s)
    ref = float(np.mean(on_beat)) if on_beat.size else 0.0
    if ref <= 1e-12:
        return np.zeros(off.size)
    return np.clip(onset_at(off) / ref, 0.0, 1.0)


def _segment_music_curve(i: int, k: int, off_w: np.ndarray) -> np.ndarray:
    """(k * GRID_PER_BEAT,) F_R^Mc of music beats i .. i+k: a unit bump on every beat,
    an off-beat bump weighted by ``off_w``."""
    r = GRID_PER_BEAT
    x = np.arange(k * r, dtype=np.float64)
    beat_pts = np.arange(k + 1) * r
    mc = rhythm_curve(beat_pts, x=x)
    off_pts = np.arange(k) * r + r / 2
    return np.maximum(mc, rhythm_curve(off_pts, x=x, weights=off_w[i:i + k]))


# ----------------------------------------------------------------------------- planner


def plan_graph(beats_s: np.ndarray, is_downbeat: np.ndarray, beats_per_bar: int, beat_energy: np.ndarray,
               scale: EnergyScale, library: list[Move], *, onset_strength: np.ndarray, frame_rate_hz: float,
               rng: np.random.Generator, temperature: float, max_time_warp: float, variety_window: int,
               neutral_pose_m: np.ndarray, weights: GraphWeights = GraphWeights(), beam_width: int = 8,
               still_placements: frozenset[tuple[str, float, int]] = frozenset()) -> list[Plan]:
    """Plans covering beats 0..B-1 of ``beats_s`` (B,) float64 s, B >= 2 (same contract as
    :func:`robodance.choreography.rule.plan_aligned`).

    is_downbeat: (B,) bool bar starts. beat_energy: (B-1,) float64 per-interval energy (only
    for each plan's ``level``). onset_strength: (F,) music intensity at ``frame_rate_hz``
    (eq. 17 and the off-beat weights of eq. 15). neutral_pose_m: (J, 3) m, the pose before the
    first and after a hold (eq. 16 of the first move). still_placements: as in plan_aligned.
    """
    beats = np.asarray(beats_s, dtype=np.float64)
    last = beats.size - 1
    boundary = np.asarray(is_downbeat, dtype=bool).copy()
    boundary[last] = True
    bpb = int(beats_per_bar)
    feat = _library_features(library, neutral_pose_m)
    n_moves = len(library)
    hold_id = n_moves

    onset = np.asarray(onset_strength, dtype=np.float64).ravel()
    onset = np.where(np.isfinite(onset), np.maximum(onset, 0.0), 0.0)
    fr = float(frame_rate_hz) if math.isfinite(frame_rate_hz) and frame_rate_hz > 0 else 1.0
    period_frames = int(round(float(np.median(np.diff(beats))) * fr)) if beats.size > 1 else 1
    env = box_mean(onset, period_frames)                  # intensity envelope, one beat wide
    ref = float(np.percentile(env, 95)) if env.size else 0.0
    onset_n = env / ref if ref > 0 else np.zeros_like(env)
    if env.size:
        bins = np.clip((np.clip(onset_n, 0.0, INTENSITY_MAX) / INTENSITY_MAX * N_BINS).astype(np.int64), 0, N_BINS - 1)
        hist_csum = np.concatenate((np.zeros((1, N_BINS)), np.cumsum(np.eye(N_BINS)[bins], axis=0)))
    else:
        hist_csum = np.zeros((1, N_BINS))

    def onset_at(t: np.ndarray) -> np.ndarray:
        if onset.size == 0:
            return np.zeros(np.shape(t))
        return onset[np.clip(np.rint(np.asarray(t) * fr).astype(np.int64), 0, onset.size - 1)]

    def music_hist(t0: float, t1: float) -> np.ndarray:
        nf = hist_csum.shape[0] - 1
        if nf == 0:
            return np.ones(N_BINS)
        i0 = min(max(int(math.floor(t0 * fr)), 0), nf - 1)
        i1 = min(max(int(math.ceil(t1 * fr)), i0 + 1), nf)
        return hist_csum[i1] - hist_csum[i0]

    off_w = _music_rhythm(beats, onset_at)
    cum_e = np.concatenate(([0.0], np.cumsum(beat_energy)))
    max_log = math.log2(max_time_warp)
    travel = feat.still_travel.get(bpb)
    if travel is None:
        travel = np.asarray([_stillest_bar_travel(library[m], beat_ratio=c, beats_per_bar=bpb)
                             for (m, c, _k) in feat.nodes])
        feat.still_travel[bpb] = travel
    node_still = (travel < STILL_TRAVEL_M) | np.asarray(
        [(library[m].name, c, bpb) in still_placements for (m, c, _k) in feat.nodes], dtype=bool)
    node_move = np.asarray([m for (m, _c, _k) in feat.nodes], dtype=np.int64)
    node_ratio = np.asarray([c for (_m, c, _k) in feat.nodes], dtype=np.float64)
    # bar number of every beat, for the seeded per-move preference of each block of bars
    beats_bar = np.maximum(np.cumsum(boundary) - 1, 0)
    n_blocks = int(beats_bar[-1]) // NOISE_BLOCK_BARS + 1
    pref = float(temperature) * rng.standard_normal((n_moves, n_blocks))
    move_dur = np.asarray([mv.n_beats * mv.beat_period_s for mv in library])
    max_span = max(2 * bpb, 4)
    conn_cost = weights.conn * feat.conn / CONN_SCALE_M
    conn_cost = np.where(feat.conn > CONNECT_MAX_M, np.inf, conn_cost)   # not connectable: no edge
    down_idx = np.flatnonzero(boundary)

    # ---- node scores of every phrase start (bar starts, and beat 0 for a pickup)
    def candidates(i: int):
        """(targets (C,), moves (C,), ratios (C,), warps (C,), node scores (C,)) at beat i."""
        later = down_idx[down_idx > i]
        nb = int(later[0])
        tg, mv_ids, ratios, warps, scores = [], [], [], [], []
        for k, (node_ids, tables) in feat.tables.items():
            j = i + k
            if j > last or k > max_span:
                continue
            dur = beats[j] - beats[i]
            ms = node_move[node_ids]
            warp = move_dur[ms] / dur
            lw = np.abs(np.log2(warp))
            ok = lw <= max_log
            if not ok.any():
                continue
            idx = np.flatnonzero(ok)
            mc = _segment_music_curve(i, k, off_w)
            norm = 0.5 * float(mc.sum())
            r = _eq15_terms(mc[None, None], tables[idx]).max(axis=1) / norm if norm > 0 else np.zeros(idx.size)
            mh = music_hist(beats[i], beats[j])
            bars = k / bpb
            pen = 0.0
            if not boundary[j]:
                pen += weights.phrase
            if not boundary[i] and boundary[i + 1:j].any():
                pen += weights.phrase
            nid = node_ids[idx]
            m_sel = node_move[nid]
            w_sel = warp[idx]
            q = np.clip(np.rint(np.log2(w_sel) * WARP_STEPS_PER_OCTAVE).astype(np.int64) + 3 * WARP_STEPS_PER_OCTAVE,
                        0, WARP_LEVELS.size - 1)
            bc = bhattacharyya(mh[None], feat.speed_hist[m_sel, q])
            sc = bars * (weights.rhythm * r + weights.intensity * bc - weights.speed * lw[idx]
                         + pref[m_sel, min(int(beats_bar[i]) // NOISE_BLOCK_BARS, pref.shape[1] - 1)]) - pen
            sc = sc - np.where(node_still[nid] & (k >= bpb), weights.still, 0.0)
            tg.append(np.full(idx.size, j))
            mv_ids.append(m_sel)
            ratios.append(node_ratio[nid])
            warps.append(w_sel)
            scores.append(sc)
        # hold (idle sway) to the next bar start
        hold_s = -weights.hold - (weights.still if nb - i >= bpb else 0.0)
        tg.append(np.array([nb]))
        mv_ids.append(np.array([hold_id]))
        ratios.append(np.array([0.0]))
        warps.append(np.array([1.0]))
        scores.append(np.array([hold_s]))
        tg_a = np.concatenate(tg).astype(np.int64)
        groups = [(int(t), np.flatnonzero(tg_a == t)) for t in np.unique(tg_a)]
        return (groups, np.concatenate(mv_ids).astype(np.int64), np.concatenate(ratios),
                np.concatenate(warps), np.concatenate(scores))

    # ---- beam search over the motion graph, phrase by phrase
    # a hypothesis: (total score, last node id (move or hold), recent moves tuple, back-pointer)
    # back-pointer: (previous pointer, (start beat, end beat, move id, ratio, warp)) linked list
    # uses: (M+1,) int32 how often each move was used so far (the hold's entry stays 0)
    beams: dict[int, list[tuple]] = {0: [(0.0, hold_id, (), None, np.zeros(n_moves + 1, dtype=np.int32))]}
    while True:
        pending = [p for p in beams if p < last]
        if not pending:
            break
        i = min(pending)
        hyps = beams.pop(i)
        groups, mv_ids, ratios, warps, node = candidates(i)
        is_move = mv_ids != hold_id
        conn_i = conn_cost[:, mv_ids]                          # (M+1, C)
        for score, prev, recent, ptr, uses in hyps:
            if isinstance(uses, tuple):                        # materialise lazily: (parent uses, move)
                parent, m_used = uses
                uses = parent.copy()
                uses[m_used] += 1
            trans = node - conn_i[prev] - weights.reuse * uses[mv_ids]
            if not np.isfinite(trans[is_move]).any():          # nothing connectable: allow all
                trans = node - np.where(np.isfinite(conn_i[prev]), conn_i[prev], 10.0)
            if recent:
                used = np.zeros(n_moves + 1, dtype=bool)
                if variety_window > 0:
                    used[list(recent[-variety_window:])] = True
                used[hold_id] = False
                trans = trans - weights.recent * used[mv_ids]
                if prev == recent[-1]:                         # no back-to-back repeat
                    trans = trans - weights.repeat * (mv_ids == prev)
            # tiny seeded jitter only breaks exact ties (the diversity is the per-move preference)
            trans = trans + 1e-6 * rng.random(trans.size)
            for t_j, sel in groups:
                ok = sel[np.isfinite(trans[sel])]
                if ok.size == 0:
                    continue
                top = ok[np.argsort(-trans[ok], kind="stable")[:beam_width]]
                bucket = beams.setdefault(t_j, [])
                for c in top:
                    m = int(mv_ids[c])
                    new_recent = recent + ((m,) if m != hold_id else ())
                    new_uses = (uses, m) if m != hold_id else uses
                    bucket.append((score + float(trans[c]), m, new_recent[-max(variety_window, 1):],
                                   (ptr, (i, t_j, m, float(ratios[c]), float(warps[c]))), new_uses))
        for p in list(beams):
            if p > i:
                beams[p] = _prune(beams[p], beam_width)
    final = max(beams[last], key=lambda h: h[0])
    steps = []
    ptr = final[3]
    while ptr is not None:
        ptr, step = ptr
        steps.append(step)
    steps.reverse()

    plans: list[Plan] = []
    for a, b, m, c, warp in steps:
        level = scale.level((cum_e[b] - cum_e[a]) / (b - a))
        if m == hold_id:
            if plans and plans[-1].move is None:                # merge consecutive holds
                prev_p = plans.pop()
                a = prev_p.start_beat
                level = scale.level((cum_e[b] - cum_e[a]) / (b - a))
            plans.append(Plan(a, b, None, 0.0, 1.0, level))
        else:
            plans.append(Plan(a, b, m, c, warp, level))
    log.debug("graph plan: %d segments, score %.2f", len(plans), final[0])
    return plans


def _prune(hyps: list, width: int) -> list:
    """The ``width`` best hypotheses, one per (last node, recent moves)."""
    best: dict[tuple[int, tuple[int, ...]], tuple] = {}
    for h in hyps:
        key = (h[1], h[2])
        if key not in best or h[0] > best[key][0]:
            best[key] = h
    return sorted(best.values(), key=lambda h: -h[0])[:width]
