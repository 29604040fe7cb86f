"""What `pip install .` ships: every data file the packages read at run time is in pyproject's
package-data, so a wheel install (README's first command) has its houses, splits, vocabulary,
generated directions and checkpoints, not only an editable one (which is what tox tests)."""

from __future__ import annotations

import subprocess
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PACKAGE_DATA: dict[str, list[str]] = PYPROJECT["tool"]["setuptools"]["package-data"]
PACKAGES = sorted(p.rstrip("*") for p in PYPROJECT["tool"]["setuptools"]["packages"]["find"]["include"])


def tracked_files(package: str) -> list[Path]:
    """The package's files as a clean checkout holds them: git's list, or a walk without caches."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", package], cwd=ROOT, capture_output=True, check=True)
        names = [n for n in out.stdout.decode().split("\0") if n]
    except (OSError, subprocess.CalledProcessError):
        names = [str(p.relative_to(ROOT)) for p in (ROOT / package).rglob("*")
                 if p.is_file() and "__pycache__" not in p.parts]
    return [ROOT / n for n in names]


def shipped_data(package: str) -> set[Path]:
    """The files setuptools adds as package data: each pattern globbed in the package's folder."""
    return {p for pattern in PACKAGE_DATA.get(package, []) for p in (ROOT / package).glob(pattern) if p.is_file()}


def test_the_packages_are_the_ones_the_layout_names():
    assert PACKAGES == ["agents", "benchmark", "envs"]


@pytest.mark.parametrize("package", PACKAGES)
def test_every_data_file_of_a_package_is_shipped(package):
    data = [p for p in tracked_files(package) if p.suffix != ".py"]
    assert data, f"{package}/ has no data files: is this a checkout?"
    missing = sorted(str(p.relative_to(ROOT)) for p in data if p not in shipped_data(package))
    assert not missing, f"not in pyproject.toml's [tool.setuptools.package-data] {package!r}: {missing}"


@pytest.mark.parametrize("package", PACKAGES)
def test_every_package_data_pattern_matches_a_file(package):
    stale = [pattern for pattern in PACKAGE_DATA.get(package, [])
             if not any(p.is_file() for p in (ROOT / package).glob(pattern))]
    assert not stale, f"package-data patterns of {package!r} that match nothing: {stale}"


def test_the_loaders_read_shipped_files():
    """Each loader's path is a shipped file: a loader reading outside the packages would pass in
    a checkout and fail after `pip install .`."""
    from agents.follownet import CHECKPOINT_DIR
    from envs import language
    from envs.language import direction_files
    from envs.tasks import splits
    from envs.world import house

    shipped = {p.resolve() for p in set().union(*(shipped_data(p) for p in PACKAGES))}
    paths = [splits.table_path(), language.vocab_path(), direction_files.directions_dir() / "paper.json",
             *(house.house_path(name) for name in house.shipped_houses()),
             *(splits.generated_dir() / f"{name}.json.gz" for name in ("gen-train-v0", "gen-unseen-v0")),
             *(CHECKPOINT_DIR / f"{agent}-paper-s0.pt" for agent in ("follownet", "no-attention"))]
    assert house.shipped_houses() == ["paper-house1", "paper-house2"]
    not_shipped = [str(p) for p in paths if p.resolve() not in shipped]
    assert not not_shipped, f"loaded but not package data: {not_shipped}"
