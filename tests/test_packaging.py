"""The wheel holds every package and data file: `pip install .` (not editable) must run what the tree runs."""

from __future__ import annotations

import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_is_listed():
    """A package folder missing from pyproject's list is missing from the wheel (toonprep.paint once was)."""
    mapping = {source: name for name, source in PROJECT["package-dir"].items()}
    found = set()
    for source, name in mapping.items():
        for init in (ROOT / source).rglob("__init__.py"):
            relative = init.parent.relative_to(ROOT / source)
            found.add(".".join([name, *relative.parts]))
    assert found - set(PROJECT["packages"]) == set()


def test_every_shader_file_is_package_data():
    patterns = PROJECT["package-data"]["toonprep.shaders"]
    shaders = ROOT / "shaders"
    files = {p for p in shaders.rglob("*") if p.is_file() and "node_modules" not in p.parts}
    packaged = {p for pattern in patterns for p in shaders.glob(pattern)}  # setuptools' globs: "*" stays in a folder
    assert sorted(str(p.relative_to(shaders)) for p in files - packaged) == []


def test_every_data_file_of_the_package_is_package_data():
    source = ROOT / "toonprep"
    missing = []
    for path in source.rglob("*"):
        if not path.is_file() or path.suffix in (".py", ".pyc") or "__pycache__" in path.parts:
            continue
        owner = next(p for p in path.parents if (p / "__init__.py").exists())
        name = ".".join(["toonprep", *owner.relative_to(source).parts])
        patterns = PROJECT["package-data"].get(name, [])
        if path not in {p for pattern in patterns for p in owner.glob(pattern)}:
            missing.append(str(path.relative_to(ROOT)))
    assert missing == []
