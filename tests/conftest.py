"""Shared fixtures: the corpus of real models (skipped when ../shared/models is absent) and tiny built meshes."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
sys.path.insert(0, str(TESTS))  # so tests can `import validator` and `import meshes`

MODELS = TESTS.parents[1] / "shared" / "models"
CORPUS = sorted(p for p in MODELS.rglob("*") if p.suffix.lower() in (".glb", ".gltf")) if MODELS.is_dir() else []


def corpus_ids() -> list[str]:
    return [str(p.relative_to(MODELS)) for p in CORPUS]


@pytest.fixture(scope="session")
def models_dir() -> Path:
    if not MODELS.is_dir():
        pytest.skip(f"real model corpus not found at {MODELS}")
    return MODELS


@pytest.fixture(scope="session")
def renderer():
    """The shared offscreen renderer; skips without an EGL context, fails instead under TOONPREP_REQUIRE_GL=1 (CI)."""
    import os

    from toonprep.errors import ToonprepError
    from toonprep.preview.renderer import get_renderer

    try:
        return get_renderer()
    except ToonprepError as err:
        if os.environ.get("TOONPREP_REQUIRE_GL") == "1":
            pytest.fail(f"TOONPREP_REQUIRE_GL=1 but no EGL OpenGL context: {err}")
        pytest.skip(f"no EGL OpenGL context on this machine: {err}")


def corpus_params():
    """pytest params for every corpus model (one skipped param when the corpus is absent)."""
    if not CORPUS:
        return [pytest.param(None, marks=pytest.mark.skip(reason=f"real model corpus not found at {MODELS}"))]
    return [pytest.param(p, id=str(p.relative_to(MODELS))) for p in CORPUS]


from conftest_preview import pytest_addoption  # noqa: E402,F401  (pytest --update-references)
