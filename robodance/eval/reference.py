"""Reference (real) motions for FID: the dance clips in ``../shared/data/motion/``.

The AIST++ protocol compares generated features against every real dance of the
dataset (dance-metrics.md §1 step 4). robodance has no AIST++; its reference set is
the real mocap dances beside the repository (see ``shared/data/README.md``):

* ``cmu/cmu_55_01_dance.npz`` (CMU 55_01, 15 s),
* ``deepmimic/humanoid3d_dance_a.txt``, ``humanoid3d_dance_b.txt`` (1.6 s, 2.5 s loops),
* ``bandai-1/data/dataset-1_dance-short_normal_001.bvh`` (63 s; CC BY-NC, evaluation only).

About 82 s of real dance in all, most of it one 63 s clip. Long clips are cut into
windows of the generated dances' clip length (20 s) with a hop of
``EvalConfig.reference_hop_s`` (1 s; the public-code setting ``fid_public=True`` keeps
the old half-window hop), and every window is also used mirrored left-right
(:func:`mirror_canonical`, ``EvalConfig.reference_mirror``). Mirroring is the standard
augmentation of motion-capture sets (Holden, Komura and Saito, "Phase-functioned neural
networks for character control", SIGGRAPH 2017, double their data by mirroring; a dance
danced with the other hand leading is still the same kind of dance), and robodance's
own move library is left-right symmetric in the same way. Overlapping windows are
strongly correlated, so the set's effective size stays a handful of clips: FID then
uses a shrunk (Ledoit-Wolf) covariance (:mod:`robodance.eval.distribution`), and the
report states the reference's own split-half FID as the floor
(:func:`robodance.eval.evaluate.reference_floor`). Compare FID only within one report.
"""

from __future__ import annotations

import logging
import os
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


_MIRROR_PAIRS = (("l_shoulder", "r_shoulder"), ("l_elbow", "r_elbow"), ("l_wrist", "r_wrist"),
                 ("l_hip", "r_hip"), ("l_knee", "r_knee"), ("l_ankle", "r_ankle"), ("l_toe", "r_toe"))


def mirror_canonical(positions_m: np.ndarray, *, plane_y_m: float | None = None) -> np.ndarray:
    """Left-right mirror of a canonical motion: y -> 2·y0 - y and every l_/r_ joint swapped.

    positions_m: (T, 19, 3) canonical metres (Z up, facing +X, left +Y). plane_y_m: the
    mirror plane's y (default: the first-frame pelvis y, so the motion stays in place).
    Returns a new (T, 19, 3) float64 array; mirroring twice gives the input back.
    """
    from robodance.motion.skeleton import JOINT_INDEX, N_JOINTS

    p = np.asarray(positions_m, dtype=np.float64)
    if p.ndim != 3 or p.shape[1:] != (N_JOINTS, 3):
        raise InputError(f"mirror needs canonical poses (T, {N_JOINTS}, 3), got {p.shape}")
    y0 = float(p[0, JOINT_INDEX["pelvis"], 1]) if plane_y_m is None else float(plane_y_m)
    perm = list(range(N_JOINTS))
    for a, b in _MIRROR_PAIRS:
        perm[JOINT_INDEX[a]], perm[JOINT_INDEX[b]] = JOINT_INDEX[b], JOINT_INDEX[a]
    out = p[:, perm].copy()
    out[..., 1] = 2.0 * y0 - out[..., 1]
    return out


def shared_data_dir() -> Path:
    """The shared data folder (may not exist): ``$ROBODANCE_SHARED_DATA``, else ``../shared/data`` from
    the repository root of an editable install, else the first ``shared/data`` in the current folder
    or one above it (a ``pip install .`` lives in site-packages, far from the repository)."""
    env = os.environ.get("ROBODANCE_SHARED_DATA")
    if env:
        if not Path(env).expanduser().is_dir():
            log.warning("ROBODANCE_SHARED_DATA=%s is not a folder: no reference motions there", env)
        return Path(env).expanduser()

    def holds_clips(d: Path) -> bool:      # a folder named shared/data that is not ours is passed over
        return any((d / "motion" / c).is_file() for c in DEFAULT_REFERENCE)

    beside_repo = Path(__file__).resolve().parents[3] / "shared" / "data"
    if holds_clips(beside_repo):
        return beside_repo
    here = Path.cwd()
    for d in (here, *here.parents):
        if holds_clips(d / "shared" / "data"):
            return d / "shared" / "data"
    return beside_repo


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
        if named:
            # asked for by name: FID against nothing is not what the user wanted (QA: a warning, exit 0)
            raise InputError(f"no motion files in --reference {', '.join(str(p) for p in paths)} "
                             "(BVH, DeepMimic .txt or .npz); give the clips or folders that hold them")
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
    if named and not out:
        raise InputError(f"none of the {len(files)} file(s) in --reference {', '.join(str(p) for p in paths)} "
                         "is a motion robodance can read (see the warnings above)")
    return out
