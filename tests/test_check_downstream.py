"""Which downstream tool keeps which toon channel: RiggedFigure (skinned, animated, no normal texture) baked with each
storage, run through glTF-Transform's CLI and gltfpack (and toonprep's own --compress), and judged by
``toonprep check --against``. The table in docs/compression.md must be exactly what this measures.

Run ``python tests/test_check_downstream.py`` to print the table in its markdown form.
"""

from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

import downstream
import pytest

from toonprep.check import check_document
from toonprep.gltf import load
from toonprep.gltf.encode_compressed import Compression
from toonprep.pipeline import apply_steps, pipeline_from_dict

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "compression.md"
MODEL = "RiggedFigure.glb"

#: row label -> bake-outline-normals options
ROWS = {
    "`_OUTLINE_NORMAL` (`--preset threejs`)": {"preset": "threejs"},
    "`TANGENT` (`--preset tangent`)": {"preset": "tangent"},
    "`COLOR_0`, tangent space (`--preset liltoon`)": {"preset": "liltoon"},
    "`COLOR_0`, object space (`--target color --space object`)": {"target": "color", "space": "object"},
    "`TEXCOORD_0`, object space (`--target uv:0 --space object`)": {"target": "uv:0", "space": "object"},
    "`TEXCOORD_3`, tangent space (`--preset unity-uv --fill-sets`)": {"preset": "unity-uv", "fill_sets": True},
}
ADJACENCY_ROW = "adjacency buffer (`build-adjacency`, in extras)"
EDGES_ROW = "feature-edge lines (`extract-edges`, `*_toonprep_edges` meshes)"
RAMP_ROW = "ramp texture (`embed-ramp`, in material extras)"
#: which findings a row is about: the words that mark them
TOPICS = {ADJACENCY_ROW: "adjacency", EDGES_ROW: "feature-edge", RAMP_ROW: "ramp texture"}
#: column label -> (tool, arguments with {i} and {o}) or ("toonprep", compression method)
COLUMNS = {
    "gltf-transform copy": ("gltf-transform", ["copy", "{i}", "{o}"]),
    "gltf-transform weld": ("gltf-transform", ["weld", "{i}", "{o}"]),
    "gltf-transform meshopt": ("gltf-transform", ["meshopt", "{i}", "{o}"]),
    "gltf-transform draco": ("gltf-transform", ["draco", "{i}", "{o}"]),
    "gltfpack": ("gltfpack", ["-i", "{i}", "-o", "{o}"]),
    "gltfpack -noq": ("gltfpack", ["-i", "{i}", "-o", "{o}", "-noq"]),
    "gltfpack -cc": ("gltfpack", ["-i", "{i}", "-o", "{o}", "-cc"]),
    "gltfpack -ke": ("gltfpack", ["-i", "{i}", "-o", "{o}", "-ke"]),
    "toonprep --compress meshopt": ("toonprep", "meshopt"),
    "toonprep --compress draco": ("toonprep", "draco"),
}


def _verdict(findings: list[dict], row: str) -> str:
    """The table cell of ``row`` for one check report: ``kept`` or what happened, in a word or two."""
    codes = set()
    for f in findings:
        line = f["message"]
        topic = next((r for r, word in TOPICS.items() if word in line), None)
        if topic != (row if row in TOPICS else None) or f["kind"] != "loss" or "no toonprep steps" in line:
            continue
        if "TANGENT is gone" in line:
            codes.add("frame dropped")
        elif "gone" in line:
            codes.add("dropped")
        elif "no longer matches" in line:
            codes.add("stale")
        elif "no vertex at their position" in line:
            codes.add("moved")
        else:
            codes.add("altered")
    return "; ".join(sorted(codes)) or "kept"


def _through(tool: str, args, baked: Path, out: Path) -> None:
    if tool == "toonprep":
        load(baked).save(out, compress=Compression(args))
    else:
        downstream.run(tool, *[a.format(i=baked, o=out) for a in args])


def measure(models_dir: Path, work: Path) -> dict[str, dict[str, str]]:
    """row -> column -> verdict."""
    table: dict[str, dict[str, str]] = {row: {} for row in [*ROWS, *TOPICS]}
    files = [(row, [{"name": "bake-outline-normals", **options}, {"name": "build-adjacency"}])
             for row, options in ROWS.items()]
    files.append((EDGES_ROW, [{"name": "extract-edges"}, {"name": "embed-ramp", "material": "Default-effect"}]))
    for r, (row, steps) in enumerate(files):
        doc = load(models_dir / MODEL)
        apply_steps(doc, pipeline_from_dict({"step": steps}))
        baked = work / f"row{r}.glb"
        doc.save(baked)
        for c, (column, (tool, args)) in enumerate(COLUMNS.items()):
            out = work / f"row{r}_col{c}.glb"
            _through(tool, args, baked, out)
            findings = check_document(load(out), load(baked))["findings"]
            for judged in [row] + ([ADJACENCY_ROW] if r == 0 else []) + ([RAMP_ROW] if row == EDGES_ROW else []):
                table[judged][column] = _verdict(findings, judged)
    return table


def markdown(table: dict[str, dict[str, str]]) -> str:
    columns = list(COLUMNS)
    lines = ["| channel | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
    for row, cells in table.items():
        lines.append(f"| {row} | " + " | ".join(cells[c] for c in columns) + " |")
    return "\n".join(lines)


def documented() -> str:
    text = DOC.read_text(encoding="utf-8")
    match = re.search(r"<!-- downstream-table -->\n(.*?)\n<!-- /downstream-table -->", text, re.S)
    assert match, "docs/compression.md has no downstream table markers"
    return match.group(1).strip()


def test_documented_table_is_what_the_tools_do(models_dir, tmp_path):
    for tool in downstream.TOOLS:
        downstream.require(tool)
    table = measure(models_dir, tmp_path)
    assert markdown(table) == documented()
    # the case the issue started from: gltfpack drops the custom attribute, glTF-Transform keeps it
    assert table["`_OUTLINE_NORMAL` (`--preset threejs`)"]["gltfpack"] == "dropped"
    assert table["`_OUTLINE_NORMAL` (`--preset threejs`)"]["gltf-transform meshopt"] == "kept"
    assert all(table[row]["toonprep --compress meshopt"] == "kept" for row in table)


if __name__ == "__main__":
    models = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT.parents[0] / "shared" / "models"
    with tempfile.TemporaryDirectory() as work:
        pytest.skip = lambda message: sys.exit(message)  # type: ignore[assignment]
        print(markdown(measure(models, Path(work))))
