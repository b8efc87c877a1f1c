"""SSIM of front and side skeleton projections (seed 002 §4.2, eq. 18).

Seed 002 projects each frame's skeleton onto a 2-D plane (front view, side view),
draws it as an image, and scores generated against real frames with

    SSIM(x, y) = (2 μx μy + C1)(2 σxy + C2) / ((μx² + μy² + C1)(σx² + σy² + C2))      (eq. 18)

robodance uses it for *paired* motions: a human-skeleton dance against the robot's
simulated motion of the same dance (the cost of retargeting, limits and physics),
or any two motions on the same clock. Local statistics use the standard Gaussian
window (σ = 1.5 px, 11 × 11, Wang et al. 2004), C1 = (0.01 L)², C2 = (0.03 L)², L = 1.

Each motion is normalised by itself so different body sizes compare: centred on its
first-frame pelvis (horizontally) and the floor (its lowest first-frame point), and
scaled by its first-frame standing height. Root translation is kept.
Front view (camera at +X looking back at the dancer, whose left is then on the
image's right): u = +Y, v = Z. Side view (camera on the dancer's right, -Y): u = X,
v = Z.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter

from robodance.errors import MotionError
from robodance.eval.smpl import resample
from robodance.motion.skeleton import PARENTS

C1 = (0.01 * 1.0) ** 2
C2 = (0.03 * 1.0) ** 2
VIEWS = ("front", "side")


def ssim(x: np.ndarray, y: np.ndarray, *, window: str = "gaussian", sigma_px: float = 1.5) -> float:
    """SSIM of two images (seed 002 eq. 18), dynamic range L = 1.

    x, y: (H, W) float arrays in [0, 1]. ``window="gaussian"``: mean of the local SSIM
    map (Gaussian window σ = 1.5 px, truncated at 11 × 11); ``window="global"``: eq. 18
    once with whole-image statistics (population variances).
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 2:
        raise MotionError(f"SSIM needs two images of the same 2-D shape, got {x.shape} and {y.shape}")
    if window == "global":
        mx, my = x.mean(), y.mean()
        vx, vy = x.var(), y.var()
        cxy = ((x - mx) * (y - my)).mean()
        return float(((2 * mx * my + C1) * (2 * cxy + C2)) / ((mx ** 2 + my ** 2 + C1) * (vx + vy + C2)))
    if window != "gaussian":
        raise MotionError(f"unknown SSIM window {window!r}; use 'gaussian' or 'global'")
    trunc = 5.0 / sigma_px          # radius 5 px -> 11 x 11
    g = lambda a: gaussian_filter(a, sigma_px, mode="reflect", truncate=trunc)  # noqa: E731
    mx, my = g(x), g(y)
    vx = g(x * x) - mx * mx
    vy = g(y * y) - my * my
    cxy = g(x * y) - mx * my
    m = ((2 * mx * my + C1) * (2 * cxy + C2)) / ((mx ** 2 + my ** 2 + C1) * (vx + vy + C2))
    return float(m.mean())


def normalise_skeleton(positions_m: np.ndarray) -> np.ndarray:
    """(T, J, 3) canonical -> same, centred on the first-frame pelvis/floor, unit standing height."""
    p = np.asarray(positions_m, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise MotionError(f"expected poses (T, J, 3), got {p.shape}")
    floor = p[0, :, 2].min()
    height = p[0, :, 2].max() - floor
    if not height > 1e-6:
        raise MotionError("first frame has zero height; cannot normalise the skeleton for SSIM")
    origin = np.array([p[0, 0, 0], p[0, 0, 1], floor])
    return (p - origin) / height


def render_skeleton(points_uv: np.ndarray, *, parents: tuple[int, ...] = PARENTS, size_px: int = 64,
                    extent: tuple[float, float, float, float] = (-0.8, 0.8, -0.15, 1.45),
                    line_px: float = 1.5) -> np.ndarray:
    """Rasterise skeletons as anti-aliased bone lines.

    points_uv: (N, J, 2) normalised image-plane coordinates (u right, v up).
    extent: (u_min, u_max, v_min, v_max) mapped onto the square image.
    Returns (N, size_px, size_px) float32 in [0, 1], row 0 at the top.
    """
    pts = np.asarray(points_uv, dtype=np.float64)
    u0, u1, v0, v1 = extent
    px = (pts[..., 0] - u0) / (u1 - u0) * (size_px - 1)
    py = (v1 - pts[..., 1]) / (v1 - v0) * (size_px - 1)
    bones = [(j, pj) for j, pj in enumerate(parents) if pj >= 0 and j < pts.shape[1]]
    a = np.stack([np.stack([px[:, pj], py[:, pj]], -1) for j, pj in bones], axis=1)   # (N, B, 2)
    b = np.stack([np.stack([px[:, j], py[:, j]], -1) for j, pj in bones], axis=1)
    yy, xx = np.mgrid[0:size_px, 0:size_px]
    grid = np.stack([xx.ravel(), yy.ravel()], -1).astype(np.float64)                  # (P, 2)
    out = np.empty((pts.shape[0], size_px * size_px), dtype=np.float32)
    for n in range(pts.shape[0]):
        ab = b[n] - a[n]                                          # (B, 2)
        l2 = np.maximum((ab ** 2).sum(-1), 1e-12)
        ap = grid[:, None, :] - a[n][None]                        # (P, B, 2)
        t = np.clip((ap * ab[None]).sum(-1) / l2[None], 0.0, 1.0)
        d = np.linalg.norm(ap - t[..., None] * ab[None], axis=-1).min(axis=1)
        out[n] = np.clip(line_px - d + 0.5, 0.0, 1.0)
    return out.reshape(-1, size_px, size_px)


def project(positions_m: np.ndarray, view: str) -> np.ndarray:
    """(T, J, 3) normalised canonical -> (T, J, 2) image-plane (u, v) for 'front' or 'side'."""
    p = np.asarray(positions_m)
    if view == "front":
        return np.stack([p[..., 1], p[..., 2]], -1)
    if view == "side":
        return np.stack([p[..., 0], p[..., 2]], -1)
    raise MotionError(f"unknown view {view!r}; use 'front' or 'side'")


def skeleton_ssim(a_m: np.ndarray, b_m: np.ndarray, *, fps_a: float, fps_b: float, sample_hz: float = 10.0,
                  size_px: int = 64, views: tuple[str, ...] = VIEWS) -> dict[str, float]:
    """Mean SSIM of front/side skeleton images of two paired motions (seed 002 eq. 18).

    a_m, b_m: (T_a, 19, 3), (T_b, 19, 3) canonical metres at fps_a / fps_b, on the same
    clock (frame 0 at t = 0). Both are normalised (see module doc), sampled at
    ``sample_hz`` over their common span, drawn at ``size_px`` and compared frame by
    frame. Returns {"front": ..., "side": ..., "mean": ...}.
    """
    a = resample(normalise_skeleton(a_m), fps_in=fps_a, fps_out=sample_hz)
    b = resample(normalise_skeleton(b_m), fps_in=fps_b, fps_out=sample_hz)
    n = min(a.shape[0], b.shape[0])
    if n < 1:
        raise MotionError("motions do not overlap in time; cannot compute SSIM")
    a, b = a[:n], b[:n]
    out: dict[str, float] = {}
    for v in views:
        ia = render_skeleton(project(a, v), size_px=size_px)
        ib = render_skeleton(project(b, v), size_px=size_px)
        out[v] = float(np.mean([ssim(x, y) for x, y in zip(ia, ib)]))
    out["mean"] = float(np.mean([out[v] for v in views]))
    return out
