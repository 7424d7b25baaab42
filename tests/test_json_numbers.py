"""glTF JSON numbers that Python's json module reads but JSON cannot hold: ``NaN`` / ``Infinity`` tokens (not JSON)
and a number beyond a double's range (``1e400``, valid JSON, read as inf). Written back they became ``Infinity``:
an output no glTF reader parses. Each is one error line and exit 2, no output; every finite number survives."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cli.main import main
from toonprep.errors import ToonprepError
from toonprep.gltf import load
from toonprep.gltf.build import add_mesh, new_document
from toonprep.gltf.container import dump_json


def triangle_file(tmp_path, extra: str) -> str:
    doc = new_document("numbers")
    add_mesh(doc, "T", {"POSITION": np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)},
             np.array([[0, 1, 2]], np.uint32))
    doc.save(tmp_path / "t.gltf")
    text = (tmp_path / "t.gltf").read_text()
    assert text.count('"asset": {') == 1
    (tmp_path / "t.gltf").write_text(text.replace('"asset": {', '"asset": {"extras": {"n": ' + extra + '}, ', 1))
    return str(tmp_path / "t.gltf")


@pytest.mark.parametrize("token", ["1e400", "-2.5E+999", "NaN", "Infinity", "-Infinity"])
def test_numbers_json_cannot_hold_are_refused_in_one_line(tmp_path, capsys, token):
    path = triangle_file(tmp_path, token)
    assert main(["bake-outline-normals", path, "-o", str(tmp_path / "out.gltf")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("toonprep: error: glTF JSON ") and token.lstrip("-")[:3] in err[0]
    assert not (tmp_path / "out.gltf").exists()


@pytest.mark.parametrize("token", ["7.219114E-16", "1e308", "-0.0", "123456789012345678901234567890", "4.9e-324"])
def test_finite_numbers_keep_their_value(tmp_path, token):
    path = triangle_file(tmp_path, token)
    assert main(["bake-outline-normals", path, "-o", str(tmp_path / "out.gltf")]) == 0
    written = json.loads((tmp_path / "out.gltf").read_text())["asset"]["extras"]["n"]
    expected = json.loads(token)
    assert written == expected and type(written) is type(expected)
    assert math.copysign(1.0, written) == math.copysign(1.0, expected)
    assert load(tmp_path / "out.gltf").json["asset"]["extras"]["n"] == expected


def test_a_non_finite_number_is_never_written():
    with pytest.raises(ToonprepError, match="NaN or infinite"):
        dump_json({"asset": {"version": "2.0"}, "accessors": [{"min": [float("nan")]}]})
