"""Distribution metrics over feature vectors: FID, Diversity, Multimodality.

Definitions: ``reference/dance-metrics.md`` §4 (Bailando ``utils/metrics_new.py``):

* both feature sets are z-scored with the **reference** mean and std (np.std, ddof 0,
  + 1e-10);
* FID = ‖μ_g - μ_r‖² + Tr(Σ_g + Σ_r - 2 (Σ_g Σ_r)^½) with ``np.cov(rowvar=False)``
  (N-1), ``scipy.linalg.sqrtm`` with its imaginary part dropped, and εI (1e-5,
  Bailando; FACT uses 1e-6) added to both covariances when the root is not finite
  (seed 000 eq. 12, seed 002 eq. 19);
* Div = 2/(N(N-1)) Σ_{i<j} ‖f_i - f_j‖ over z-scored features.

Shrinkage (robodance's default, ``EvalConfig.fid_public=False``): with a reference of
a few dozen strongly overlapping windows against 72 (32) dimensions, ``np.cov`` is
rank-deficient and the Fréchet term is dominated by noise. Both covariances are then
replaced by the Ledoit-Wolf estimate (O. Ledoit and M. Wolf, "A well-conditioned
estimator for large-dimensional covariance matrices", J. Multivariate Anal. 88, 2004;
the same estimator as scikit-learn's ``sklearn.covariance.ledoit_wolf``, re-implemented
here): Σ* = (1-α) Σ + α (tr Σ / D) I with the data-driven α of the paper. No public dance
metric code does this; ``fid_public=True`` keeps the public computation.

Seed 000's "Diversity" (§4.2 (3)) is the mean feature distance between 40 randomly
sampled generated dances; its "Multimodality" is the mean distance between dances
generated for the *same* music (Dancing2Music protocol). Both are implemented over
z-scored features with a fixed random generator for the sampling.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import scipy.linalg

from robodance.errors import InputError

STD_EPS = 1e-10


def _mat(x, what: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2:
        raise InputError(f"{what}: expected a (N, D) feature matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{what}: features contain NaN or infinite values")
    return a


#: a reference column with a std below this never varies in the reference
DEGENERATE_STD = 1e-6


def normalize(reference: np.ndarray, *others: np.ndarray, floor_degenerate: bool = False) -> tuple[np.ndarray, ...]:
    """Z-score ``reference`` and every other (N_i, D) set with the reference mean/std.

    floor_degenerate (robodance's default outside ``fid_public``): a column the reference
    never varies (std < :data:`DEGENERATE_STD`; e.g. the legacy geometric features 5/6,
    never set in the real clips) is divided by the median std of the other columns
    instead of 1e-10, so one feature a generated set shows and the reference does not
    cannot swamp FID and Div by 10^20 (the public code does not guard this).
    Returns (reference_z, *others_z), float64.
    """
    ref = _mat(reference, "reference features")
    mean = ref.mean(axis=0)
    std = ref.std(axis=0)
    if floor_degenerate:
        bad = std < DEGENERATE_STD
        if bad.any() and not bad.all():
            std = np.where(bad, np.median(std[~bad]), std)
    out = [(ref - mean) / (std + STD_EPS)]
    for o in others:
        o = _mat(o, "features")
        if o.shape[1] != ref.shape[1]:
            raise InputError(f"feature dimension mismatch: reference {ref.shape[1]}, other {o.shape[1]}")
        out.append((o - mean) / (std + STD_EPS))
    return tuple(out)


def _sqrtm(m: np.ndarray) -> np.ndarray:
    """scipy.linalg.sqrtm without its warnings (the protocol checks finiteness itself)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = scipy.linalg.sqrtm(m)
    return np.asarray(r[0] if isinstance(r, tuple) else r)


def ledoit_wolf_alpha(x: np.ndarray) -> float:
    """Ledoit-Wolf (2004) shrinkage intensity α in [0, 1] of a (N, D) sample.

    With X the centred rows, S = XᵀX/N, μ = tr S / D: α = min(b², d²) / d² where
    d² = ‖S - μI‖²_F and b² = (1/N²) Σ_k ‖x_k x_kᵀ - S‖²_F = (Σ_k ‖x_k‖⁴ - N ‖S‖²_F) / N²
    (the paper's Lemma 3.2/3.3 estimators). 0 for a sample whose S is already μI.
    """
    a = _mat(x, "features")
    n, dim = a.shape
    if n < 2:
        return 0.0
    xc = a - a.mean(axis=0)
    s = xc.T @ xc / n
    mu = np.trace(s) / dim
    d2 = float(((s - mu * np.eye(dim)) ** 2).sum())
    if d2 <= 0:
        return 0.0
    b2 = float(((xc ** 2).sum(axis=1) ** 2).sum() - n * (s ** 2).sum()) / n ** 2
    return float(min(max(b2, 0.0), d2) / d2)


def shrunk_cov(x: np.ndarray) -> np.ndarray:
    """Ledoit-Wolf shrunk covariance of a (N, D) sample: (1-α) C + α (tr C / D) I,
    C = np.cov(rowvar=False) (N-1), α = :func:`ledoit_wolf_alpha`. (D, D) float64."""
    a = _mat(x, "features")
    c = np.atleast_2d(np.cov(a, rowvar=False))
    alpha = ledoit_wolf_alpha(a)
    return (1.0 - alpha) * c + alpha * (np.trace(c) / c.shape[0]) * np.eye(c.shape[0])


def frechet_distance(generated: np.ndarray, reference: np.ndarray, *, eps: float = 1e-5,
                     shrinkage: bool = False) -> float:
    """FID between two (N, D) feature sets (already normalised as wanted).

    Each set needs N >= 2 rows for a covariance. ``eps``: the εI fallback (1e-5 as
    Bailando, 1e-6 as FACT). ``shrinkage``: both covariances by :func:`shrunk_cov`
    (Ledoit-Wolf) instead of ``np.cov`` (the public code).
    """
    g = _mat(generated, "generated features")
    r = _mat(reference, "reference features")
    if g.shape[0] < 2 or r.shape[0] < 2:
        raise InputError(f"FID needs at least 2 samples per set, got {g.shape[0]} generated and {r.shape[0]} reference")
    mu_g, mu_r = g.mean(axis=0), r.mean(axis=0)
    if shrinkage:
        s_g, s_r = shrunk_cov(g), shrunk_cov(r)
    else:
        s_g = np.atleast_2d(np.cov(g, rowvar=False))
        s_r = np.atleast_2d(np.cov(r, rowvar=False))
    diff = mu_g - mu_r
    covmean = _sqrtm(s_g.dot(s_r))
    if not np.isfinite(covmean).all():
        off = np.eye(s_g.shape[0]) * eps
        covmean = _sqrtm((s_g + off).dot(s_r + off))
    if np.iscomplexobj(covmean):
        covmean = covmean.real
    return float(diff.dot(diff) + np.trace(s_g) + np.trace(s_r) - 2.0 * np.trace(covmean))


def fid(generated: np.ndarray, reference: np.ndarray, *, eps: float = 1e-5, shrinkage: bool = False,
        floor_degenerate: bool = False) -> float:
    """FID_k / FID_g of the protocol: z-score both with the reference stats, then Fréchet
    (``shrinkage``: Ledoit-Wolf covariances, and ``floor_degenerate`` (:func:`normalize`),
    robodance's defaults; both False: the public code)."""
    r, g = normalize(reference, generated, floor_degenerate=floor_degenerate)
    return frechet_distance(g, r, eps=eps, shrinkage=shrinkage)


def average_pairwise_distance(features: np.ndarray) -> float:
    """2/(N(N-1)) Σ_{i<j} ‖f_i - f_j‖₂ of a (N, D) set (Bailando calculate_avg_distance)."""
    f = _mat(features, "features")
    n = f.shape[0]
    if n < 2:
        return float("nan")
    from scipy.spatial.distance import pdist

    return float(pdist(f, metric="euclidean").sum() / (n * (n - 1) / 2.0))


def diversity(generated: np.ndarray, reference: np.ndarray, *, floor_degenerate: bool = False) -> float:
    """Div_k / Div_g: mean pairwise distance of the generated set, z-scored with reference
    stats (``floor_degenerate``: see :func:`normalize`)."""
    _, g = normalize(reference, generated, floor_degenerate=floor_degenerate)
    return average_pairwise_distance(g)


def diversity_seed000(features: np.ndarray, *, reference: np.ndarray | None = None, n_samples: int = 40,
                      seed: int = 0, floor_degenerate: bool = False) -> float:
    """Seed 000 §4.2 (3) Diversity: mean distance among ``n_samples`` randomly drawn dances.

    features: (N, D) one row per generated dance (robodance uses the concatenated
    kinetic + geometric vector). Sampled without replacement (all rows when N <=
    n_samples) with ``numpy.random.default_rng(seed)``; z-scored with ``reference``
    stats when given, else with the generated set's own.
    """
    f = _mat(features, "features")
    f = normalize(reference if reference is not None else f, f, floor_degenerate=floor_degenerate)[1]
    rng = np.random.default_rng(seed)
    if f.shape[0] > n_samples:
        f = f[rng.choice(f.shape[0], size=n_samples, replace=False)]
    return average_pairwise_distance(f)


def multimodality(features_by_song: Mapping[str, np.ndarray] | Sequence[np.ndarray], *,
                  reference: np.ndarray | None = None, floor_degenerate: bool = False) -> float:
    """Multimodality: mean over songs of the mean pairwise distance between the dances of
    that song (seed 000 §4.2 (3); Dancing2Music). Songs with fewer than 2 dances are
    skipped; NaN when none has 2.

    features_by_song: song -> (n_i, D). Z-scored with ``reference`` stats when given,
    else with the pooled generated features.
    """
    groups = list(features_by_song.values()) if isinstance(features_by_song, Mapping) else list(features_by_song)
    groups = [_mat(g, "features") for g in groups]
    if not groups:
        return float("nan")
    pooled = np.concatenate(groups, axis=0)
    ref = reference if reference is not None else pooled
    vals = []
    for g in groups:
        if g.shape[0] >= 2:
            vals.append(average_pairwise_distance(normalize(ref, g, floor_degenerate=floor_degenerate)[1]))
    return float(np.mean(vals)) if vals else float("nan")
