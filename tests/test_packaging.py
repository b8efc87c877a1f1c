"""A non-editable install must carry the code and the sim/, models/, hardware/ assets."""

from __future__ import annotations

import tomllib

from tests.conftest import REPO


def test_every_subpackage_is_listed_in_pyproject():
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = set()
    for d in (REPO / "robodance").rglob("*"):
        if d.is_dir() and "__pycache__" not in d.parts and any(d.glob("*.py")):
            found.add(".".join(d.relative_to(REPO).parts))
    found.add("robodance")
    missing = found - listed
    assert not missing, f"add these packages to [tool.setuptools] packages in pyproject.toml: {sorted(missing)}"
    for asset in ("sim", "models", "hardware"):
        assert f"robodance._assets.{asset}" in listed


def test_assets_are_found():
    from robodance.paths import asset_dir

    for asset in ("sim", "models", "hardware"):
        assert asset_dir(asset).is_dir()
    assert any(asset_dir("hardware").glob("*.toml"))
    assert any(asset_dir("sim").glob("*.xml"))
