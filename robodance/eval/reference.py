"""Reference (real) motions for FID: the dance clips in ``../shared/data/motion/``.

The AIST++ protocol compares generated features against every real dance of the
dataset (dance-metrics.md §1 step 4). robodance has no AIST++; its reference set is
the real mocap dances beside the repository (see ``shared/data/README.md``):

* ``cmu/cmu_55_01_dance.npz`` (CMU 55_01, 15 s),
* ``deepmimic/humanoid3d_dance_a.txt``, ``humanoid3d_dance_b.txt`` (1.6 s, 2.5 s loops),
* ``bandai-1/data/dataset-1_dance-short_normal_001.bvh`` (63 s; CC BY-NC, evaluation only).

Long clips are cut into overlapping windows (:func:`robodance.eval.evaluate.reference_features`),
so the set has a few dozen rows at most: far fewer than the 72 feature dimensions, a
rank-deficient covariance, noisy FID. Compare FID only within one report.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from robodance.errors import InputError

log = logging.getLogger(__name__)

DEFAULT_REFERENCE = (
    "cmu/cmu_55_01_dance.npz",
    "deepmimic/humanoid3d_dance_a.txt",
    "deepmimic/humanoid3d_dance_b.txt",
    "bandai-1/data/dataset-1_dance-short_normal_001.bvh",
)
MOTION_SUFFIXES = (".npz", ".bvh", ".txt", ".json")


def shared_data_dir() -> Path:
    """``../shared/data`` from the repository root (may not exist)."""
    return Path(__file__).resolve().parents[3] / "shared" / "data"


def default_reference_paths() -> list[Path]:
    """The default real dance clips that exist on this machine (may be empty)."""
    root = shared_data_dir() / "motion"
    return [root / p for p in DEFAULT_REFERENCE if (root / p).is_file()]


def _expand(paths) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            out += sorted(q for q in p.rglob("*") if q.suffix.lower() in MOTION_SUFFIXES and q.is_file()
                          and not q.name.startswith("LICENSE"))
        elif p.is_file():
            out.append(p)
        else:
            raise InputError(f"reference motion {str(p)!r} does not exist; pass motion files or folders")
    return out


def load_reference_motions(paths=None) -> list[tuple[str, np.ndarray, float]]:
    """Load reference motions onto the canonical skeleton.

    paths: files or folders (None: :func:`default_reference_paths`). Returns a list of
    (name, (T, 19, 3) float64 metres, fps). Files the importers cannot read are skipped
    with a warning when they came from a folder, and raise when named directly.
    """
    named = paths is not None
    files = _expand(paths) if named else default_reference_paths()
    if not files:
        return []
    try:
        from robodance.motion import load_motion
    except ImportError as e:  # pragma: no cover - the importers ship with robodance
        raise InputError(f"motion importers unavailable ({e}); cannot load reference motions") from None
    out = []
    for f in files:
        try:
            seq = load_motion(f)
        except Exception as e:  # noqa: BLE001 - report and go on for folder contents
            if named and f in [Path(p) for p in paths]:
                raise InputError(f"cannot load reference motion {f}: {e}") from None
            log.warning("skipping reference %s: %s", f, e)
            continue
        out.append((f.stem, np.asarray(seq.positions_m, dtype=np.float64), float(seq.fps)))
    return out
