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
    g = lambda a: gaussian_filter(a, sigma_px, mode="reflect", truncate=trunc)
    mx, my = g(x), g(y)
    vx = g(x * x) - mx * mx
    vy = g(y * y) - my * my
    cxy = g(x * y) - mx * my
    m = ((2 * mx * my + C1) * (2 * cxy + C2)) / ((mx ** 2 + my ** 2 + C1) * (vx + vy + C2))
    return float(m.mean())


def ssim_map_batch(x: np.ndarray, y: np.ndarray, *, sigma_px: float = 1.5) -> np.ndarray:
    """Local SSIM maps (eq. 18, Gaussian window) of (N, H, W) image stacks, frame by frame."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    trunc = 5.0 / sigma_px
    g = lambda a: gaussian_filter(a, (0, sigma_px, sigma_px), mode="reflect", truncate=trunc)
    mx, my = g(x), g(y)
    vx = g(x * x) - mx * mx
    vy = g(y * y) - my * my
    cxy = g(x * y) - mx * my
    return ((2 * mx * my + C1) * (2 * cxy + C2)) / ((mx ** 2 + my ** 2 + C1) * (vx + vy + C2))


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
                    line_px: int = 3) -> np.ndarray:
    """Rasterise skeletons as bone lines ``line_px`` pixels wide (all frames at once).

    points_uv: (N, J, 2) normalised image-plane coordinates (u right, v up).
    extent: (u_min, u_max, v_min, v_max) mapped onto the square image.
    Each bone is sampled every half pixel, the samples set their pixel to 1, and a
    ``line_px`` x ``line_px`` maximum filter widens the lines.
    Returns (N, size_px, size_px) float32 in {0, 1}, row 0 at the top.
    """
    from scipy.ndimage import maximum_filter

    pts = np.asarray(points_uv, dtype=np.float64)
    u0, u1, v0, v1 = extent
    px = (pts[..., 0] - u0) / (u1 - u0) * (size_px - 1)
    py = (v1 - pts[..., 1]) / (v1 - v0) * (size_px - 1)
    bones = [(j, pj) for j, pj in enumerate(parents) if pj >= 0 and j < pts.shape[1]]
    child = np.array([j for j, _ in bones])
    par = np.array([pj for _, pj in bones])
    n_s = 2 * size_px
    w = np.linspace(0.0, 1.0, n_s)[None, None, :]                       # (1, 1, S)
    xs = px[:, par, None] * (1 - w) + px[:, child, None] * w              # (N, B, S)
    ys = py[:, par, None] * (1 - w) + py[:, child, None] * w
    xi = np.rint(xs).astype(np.int64).reshape(pts.shape[0], -1)
    yi = np.rint(ys).astype(np.int64).reshape(pts.shape[0], -1)
    ok = (xi >= 0) & (xi < size_px) & (yi >= 0) & (yi < size_px)
    img = np.zeros((pts.shape[0], size_px, size_px), dtype=np.float32)
    frame = np.broadcast_to(np.arange(pts.shape[0])[:, None], xi.shape)
    img[frame[ok], yi[ok], xi[ok]] = 1.0
    if line_px > 1:
        img = maximum_filter(img, size=(1, line_px, line_px), mode="constant")
    return img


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
        out[v] = float(np.mean(ssim_map_batch(ia, ib).mean(axis=(1, 2))))
    out["mean"] = float(np.mean([out[v] for v in views]))
    return out
