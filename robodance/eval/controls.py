"""Sensitivity controls: the pipeline's own dances, degraded in one known way.

The generated controls (half_beat, random_aligned, random_unaligned, the seam ablation;
:mod:`robodance.eval.run`) cannot move every metric: half_beat keeps the motion, and
random segments come from the same library, so motion-only metrics (FID, Div, PFC,
foot skating) and the human-vs-robot SSIM barely change. These controls show that
each such metric can see what it is meant to see. Each one takes the pipeline's
(human, robot) motions and degrades exactly one property:

==============  =========================================================  ==========================
control         what it degrades                                           metrics it is for
==============  =========================================================  ==========================
jitter          white noise (1 cm std per joint, axis and frame) added     FID_k, PFC, foot skating
                to every pose: high-frequency shake, feet no longer still
still           the first pose held, plus a slow 3 mm sway: a near-static  Div_k/Div_g, FID, BAS, BHR
                "dance" with no beat-related motion
foot_slide      the whole body glides back and forth at 0.6 m/s (diagonal  foot-skating ratio (PFC)
                in the floor plane, ±0.15 m, 1 s period) while the dance's
                own footwork is unchanged: planted feet slide
robot_mirror    the robot's motion mirrored left-right (its left arm does  SSIM (front view)
                what the human's right arm does): wrong retargeting
robot_delay     the robot's motion half a beat late (first pose held):    SSIM, robot BAS/BHR
                for motion that repeats every beat the robot is in
                antiphase with the human dance and off the beats
==============  =========================================================  ==========================

Robot-side amplitudes are given at human scale: they are multiplied by the robot's
standing height / :data:`robodance.eval.evaluate.HUMAN_HEIGHT_M`, so after the
evaluator scales the robot to human height the degradation is the same size. Noise is
drawn from a generator seeded by (song, seed, control), so every run is repeatable.
"""

from __future__ import annotations

import zlib

import numpy as np

from robodance.errors import InputError

JITTER_STD_M = 0.01
STILL_SWAY_RMS_M = 0.003
STILL_SWAY_SMOOTH_S = 0.2
SLIDE_SPEED_M_S = 0.6
SLIDE_AMPLITUDE_M = 0.15
ROBOT_DELAY_BEATS = 0.5
HUMAN_HEIGHT_M = 1.7

#: control -> (what it degrades, metrics it is for); the names run.py exposes
TRANSFORM_CONTROLS = {
    "jitter": ("the pipeline's poses (human and robot) plus white noise, 1 cm std per joint, axis and frame",
               "FID_k, PFC, foot skating"),
    "still": ("a near-static dance: the pipeline's first pose held, plus a slow 3 mm sway (human and robot)",
              "Div_k/Div_g, FID, BAS, Beat Hit Rate"),
    "foot_slide": (("the pipeline's dance gliding back and forth at 0.6 m/s (±0.15 m, diagonal in the floor "
                    "plane) while the footwork is unchanged, so planted feet slide (human and robot)"),
                   "foot-skating ratio, PFC"),
    "robot_mirror": ("the robot's motion mirrored left-right (human unchanged): wrong retargeting",
                     "SSIM"),
    "robot_delay": (("the robot's motion half a beat (the median beat interval) late, first pose held "
                     "(human unchanged)"),
                    "SSIM, robot BAS and Beat Hit Rate"),
}


def control_rng(song: str, seed: int, control: str) -> np.random.Generator:
    """The repeatable generator of one (song, seed, control)."""
    return np.random.default_rng([zlib.crc32(f"{song}|{control}".encode()), int(seed) & 0xFFFFFFFF])


def _poses(p: np.ndarray) -> np.ndarray:
    a = np.asarray(p, dtype=np.float64)
    if a.ndim != 3 or a.shape[2] != 3 or a.shape[0] < 1:
        raise InputError(f"controls need poses (T, J, 3), got shape {a.shape}")
    return a


def jitter(positions_m: np.ndarray, *, rng: np.random.Generator, std_m: float = JITTER_STD_M) -> np.ndarray:
    """Degrades smoothness and foot stillness; for FID_k (kinetic energies rise), PFC and
    foot skating (the feet shake while in contact).

    positions_m: (T, J, 3) metres. Adds i.i.d. Gaussian noise of ``std_m`` to every
    coordinate of every frame (white, so all of it above the motion's own band).
    Returns (T, J, 3) float64.
    """
    p = _poses(positions_m)
    return p + rng.normal(0.0, std_m, size=p.shape)


def still(positions_m: np.ndarray, *, fps: float, rng: np.random.Generator, sway_rms_m: float = STILL_SWAY_RMS_M,
          smooth_s: float = STILL_SWAY_SMOOTH_S) -> np.ndarray:
    """Degrades the dance into (almost) no dance; for Div_k/Div_g (all dances alike),
    FID (far from real dance), BAS and Beat Hit Rate (no motion beats tied to the music).

    positions_m: (T, J, 3) metres at ``fps``. Every frame is the first pose plus
    independent per-joint noise low-passed by a Gaussian of ``smooth_s`` s and scaled to
    ``sway_rms_m`` RMS (kept non-zero so speed minima, and so BAS, still exist).
    Returns (T, J, 3) float64.
    """
    from scipy.ndimage import gaussian_filter1d

    p = _poses(positions_m)
    if not fps > 0:
        raise InputError(f"still needs a frame rate > 0, got {fps}")
    n = rng.standard_normal(p.shape)
    if p.shape[0] > 1:
        n = gaussian_filter1d(n, smooth_s * fps, axis=0, mode="reflect")
    rms = float(np.sqrt(np.mean(n ** 2)))
    n *= sway_rms_m / rms if rms > 0 else 0.0
    return np.repeat(p[:1], p.shape[0], axis=0) + n


def triangle_wave(t_s: np.ndarray, *, speed_m_s: float, amplitude_m: float) -> np.ndarray:
    """Displacement (m) of a back-and-forth glide at constant ``speed_m_s`` between
    ±``amplitude_m``, starting at 0 and moving forward: period 4·amplitude/speed."""
    period = 4.0 * amplitude_m / speed_m_s
    ph = np.mod(np.asarray(t_s, dtype=np.float64) / period + 0.25, 1.0)
    return amplitude_m * (4.0 * np.abs(ph - 0.5) - 1.0) * -1.0


def foot_slide(positions_m: np.ndarray, *, fps: float, speed_m_s: float = SLIDE_SPEED_M_S,
               amplitude_m: float = SLIDE_AMPLITUDE_M) -> np.ndarray:
    """Degrades foot contact; for the foot-skating ratio (and PFC): the whole body
    glides while the dance's footwork, so its contact pattern, is unchanged.

    positions_m: (T, J, 3) metres, Z up, at ``fps``. Every joint is shifted by a
    triangle wave (:func:`triangle_wave`) along (1, 1)/√2 in the floor plane. The
    diagonal makes the legacy criterion (|mean(v_x, v_y)|, LODGE) see the full
    0.6/√2 m/s per axis: 1.4 cm per 30 fps frame against its 1 cm threshold.
    Returns (T, J, 3) float64.
    """
    p = _poses(positions_m)
    if not fps > 0:
        raise InputError(f"foot_slide needs a frame rate > 0, got {fps}")
    d = triangle_wave(np.arange(p.shape[0]) / fps, speed_m_s=speed_m_s, amplitude_m=amplitude_m)
    out = p.copy()
    out[..., 0] += (d / np.sqrt(2.0))[:, None]
    out[..., 1] += (d / np.sqrt(2.0))[:, None]
    return out


def robot_mirror(robot_m: np.ndarray) -> np.ndarray:
    """Degrades retargeting fidelity; for SSIM: the robot's (T, 19, 3) canonical
    keypoints mirrored left-right about its first-frame pelvis
    (:func:`robodance.eval.reference.mirror_canonical`). Symmetric moves stay the same,
    so SSIM drops only as far as the dance is asymmetric."""
    from robodance.eval.reference import mirror_canonical

    return mirror_canonical(_poses(robot_m))


def beat_delay_s(beats_s: np.ndarray, *, beats: float = ROBOT_DELAY_BEATS) -> float:
    """``beats`` x the median interval of (B,) beat times, seconds (0 with fewer than 2 beats)."""
    b = np.asarray(beats_s, dtype=np.float64)
    return float(beats * np.median(np.diff(b))) if b.size >= 2 else 0.0


def delay(positions_m: np.ndarray, *, fps: float, delay_s: float) -> np.ndarray:
    """Degrades timing; for SSIM (robot vs human frame by frame) and the robot's BAS /
    Beat Hit Rate: (T, J, 3) at ``fps`` shifted ``delay_s`` later, the first pose held
    for the first frames (length unchanged). Returns float64."""
    p = _poses(positions_m)
    k = min(p.shape[0], max(0, round(delay_s * fps)))
    if k == 0:
        return p.copy()
    return np.concatenate([np.repeat(p[:1], k, axis=0), p[: p.shape[0] - k]], axis=0)


def robot_scale(robot_m: np.ndarray) -> float:
    """Robot standing height / human height: multiplies human-scale amplitudes."""
    from robodance.eval.robot_fk import standing_height_m

    h = standing_height_m(robot_m)
    return h / HUMAN_HEIGHT_M if h > 1e-6 else 1.0


def apply_control(name: str, *, human_m: np.ndarray, human_fps: float, robot_m: np.ndarray | None,
                  robot_fps: float | None, beats_s: np.ndarray, song: str,
                  seed: int) -> tuple[np.ndarray, np.ndarray | None]:
    """The (human, robot) motions of control ``name`` (:data:`TRANSFORM_CONTROLS`).

    human_m: (T, 19, 3) canonical metres at human_fps; robot_m: (T', 19, 3) robot-scale
    keypoints at robot_fps, or None; beats_s: (B,) the music's beats, seconds (for
    robot_delay). Returns new arrays (inputs untouched).
    """
    if name not in TRANSFORM_CONTROLS:
        raise InputError(f"unknown transform control {name!r}; use {', '.join(TRANSFORM_CONTROLS)}")
    rng = control_rng(song, seed, name)
    h = _poses(human_m)
    r = None if robot_m is None else _poses(robot_m)
    if name == "jitter":
        h2 = jitter(h, rng=rng)
        r2 = None if r is None else jitter(r, rng=rng, std_m=JITTER_STD_M * robot_scale(r))
    elif name == "still":
        h2 = still(h, fps=human_fps, rng=rng)
        r2 = None if r is None else still(r, fps=float(robot_fps), rng=rng,
                                          sway_rms_m=STILL_SWAY_RMS_M * robot_scale(r))
    elif name == "foot_slide":
        h2 = foot_slide(h, fps=human_fps)
        if r is None:
            r2 = None
        else:
            s = robot_scale(r)
            r2 = foot_slide(r, fps=float(robot_fps), speed_m_s=SLIDE_SPEED_M_S * s,
                            amplitude_m=SLIDE_AMPLITUDE_M * s)
    elif name == "robot_mirror":
        h2, r2 = h.copy(), None if r is None else robot_mirror(r)
    else:  # robot_delay
        h2, r2 = h.copy(), None if r is None else delay(r, fps=float(robot_fps), delay_s=beat_delay_s(beats_s))
    return h2, r2
