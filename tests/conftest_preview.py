"""pytest plugin for the previewer's reference images: ``--update-references`` and the comparison rule.

Reference PNGs live in tests/references/. A test renders its picture and calls the ``reference`` fixture's
function with a name; the picture matches when

* at most 0.5% of its pixels differ from the reference by more than 24 levels (of 255) in some channel, and
* the mean absolute difference over all channels is at most 1 level,

which absorbs the antialiasing and rounding differences between Mesa builds and GPU drivers but not a changed
shader, colour, camera or outline. ``pytest --update-references`` rewrites the references from the current renderer
(for intentional changes: look at the new pictures before committing them).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

REFERENCES = Path(__file__).resolve().parent / "references"
OUTLIER_LEVELS = 24
OUTLIER_FRACTION = 0.005
MEAN_LEVELS = 1.0


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--update-references",
        action="store_true",
        default=False,
        help="rewrite tests/references/*.png from the current previewer instead of comparing with them",
    )


def compare_images(image: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """(fraction of pixels off by more than OUTLIER_LEVELS in some channel, mean absolute difference)."""
    difference = np.abs(image.astype(np.int16) - reference.astype(np.int16))
    return float((difference.max(axis=2) > OUTLIER_LEVELS).mean()), float(difference.mean())


@pytest.fixture
def reference(request: pytest.FixtureRequest, tmp_path: Path) -> Callable[[str, np.ndarray], None]:
    """``check(name, image)``: compare an (H, W, 4) uint8 image with tests/references/<name>.png (or rewrite it)."""
    from toonprep.preview.images import decode_image, encode_png

    update = request.config.getoption("--update-references", default=False)

    def check(name: str, image: np.ndarray) -> None:
        path = REFERENCES / f"{name}.png"
        if update:
            REFERENCES.mkdir(exist_ok=True)
            path.write_bytes(encode_png(image))
            return
        assert path.is_file(), f"no reference {path}: run pytest --update-references and look at the picture"
        expected = decode_image(path.read_bytes())
        assert image.shape == expected.shape, f"{name}: size {image.shape} != reference {expected.shape}"
        outliers, mean = compare_images(image, expected)
        if outliers > OUTLIER_FRACTION or mean > MEAN_LEVELS:
            actual = tmp_path / f"{name}.png"
            actual.write_bytes(encode_png(image))
            pytest.fail(f"{name}: {outliers:.2%} pixels off by > {OUTLIER_LEVELS} levels (limit "
                        f"{OUTLIER_FRACTION:.1%}), mean difference {mean:.2f} (limit {MEAN_LEVELS}); "
                        f"new picture: {actual}")

    return check
