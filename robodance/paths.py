"""Where the shipped assets live, both in a checkout and after ``pip install .``.

The assets (``sim/`` MJCF, ``hardware/`` profiles, ``models/`` weights) sit at the
top of the repository; the build copies them into the installed package as
``robodance/_assets/{sim,hardware,models}`` (see pyproject.toml). This module
finds whichever exists.
"""

from __future__ import annotations

import os
from pathlib import Path

_PKG = Path(__file__).resolve().parent


def asset_dir(name: str) -> Path:
    """Return the directory of asset group ``name`` ('sim', 'hardware' or 'models')."""
    if name not in ("sim", "hardware", "models"):
        raise ValueError(f"unknown asset group {name!r}")
    installed = _PKG / "_assets" / name
    if installed.is_dir():
        return installed
    checkout = _PKG.parent / name
    if checkout.is_dir():
        return checkout
    raise FileNotFoundError(
        f"robodance asset folder {name!r} not found (looked in {installed} and {checkout}); "
        "reinstall robodance with 'pip install .'"
    )


def package_data(*parts: str) -> Path:
    """Path of a data file inside the package itself (``robodance/data/...``)."""
    return _PKG.joinpath("data", *parts)


def model_file(name: str) -> Path | None:
    """Path of the shipped weights ``models/name``, or None when the models/ folder or the file is absent."""
    try:
        p = asset_dir("models") / name
    except FileNotFoundError:
        return None
    return p if p.is_file() else None


def user_path(text: str) -> Path:
    """argparse type for the user's paths: ``~`` is expanded also where the shell does not
    (``--log=~/run.json``)."""
    if not text.strip():
        import argparse

        # Path("") is the current folder: --out '' would write over files there
        raise argparse.ArgumentTypeError("empty path")
    return Path(os.path.expanduser(text))
