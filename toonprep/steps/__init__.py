"""Document transforms, one module per step. Each defines ``NAME``, an ``Options`` dataclass and
``apply(doc, options) -> dict`` (the per-primitive report), and records itself in ``asset.extras.toonprep``.

``STEPS`` maps step names (as used on the command line and in pipeline files) to their modules; modules are
imported only when a step is used.
"""

from __future__ import annotations

import dataclasses
import importlib
import types
import typing
from typing import Any

from ..errors import ToonprepError

STEPS: dict[str, str] = {
    "bake-outline-normals": "toonprep.steps.bake_outline_normals",
    "bake-masks": "toonprep.steps.bake_masks",
    "build-adjacency": "toonprep.steps.build_adjacency",
    "extract-edges": "toonprep.steps.extract_edges",
    "transfer-normals": "toonprep.steps.transfer_normals",
    "edit-normals": "toonprep.steps.edit_normals",
    "embed-ramp": "toonprep.steps.embed_ramp",
}


def step_module(name: str) -> types.ModuleType:
    """The module of step ``name``; an unknown name is a :class:`ToonprepError` listing the known ones."""
    if name not in STEPS:
        raise ToonprepError(f"unknown step {name!r}; known steps: {', '.join(sorted(STEPS))}")
    return importlib.import_module(STEPS[name])


def options_from_dict(name: str, values: dict[str, Any]) -> Any:
    """Build step ``name``'s ``Options`` from a plain dict (a pipeline file's table), checking keys and types.

    Keys may use ``-`` or ``_``. Lists become tuples where the field is a tuple.
    """
    options_type = step_module(name).Options
    fields = {f.name: f for f in dataclasses.fields(options_type)}
    hints = typing.get_type_hints(options_type)
    converted: dict[str, Any] = {}
    for key, value in values.items():
        field = key.replace("-", "_")
        if field not in fields:
            raise ToonprepError(f"step {name!r} has no option {key!r}; options: {', '.join(sorted(fields))}")
        converted[field] = _coerce(name, field, hints.get(field), value)
    try:
        return options_type(**converted)
    except (TypeError, ValueError) as err:
        raise ToonprepError(f"step {name!r}: {err}") from None


def _coerce(step: str, field: str, hint: Any, value: Any) -> Any:
    if isinstance(value, list):
        value = tuple(value)
    allowed = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    plain = [t for t in allowed if t in (bool, int, float, str, type(None))]
    if not plain or len(plain) != len(allowed):
        return value  # structured or Literal types: the step checks them
    if isinstance(value, bool) and bool not in plain:
        raise ToonprepError(f"step {step!r} option {field!r} must be {' or '.join(t.__name__ for t in plain)}")
    if isinstance(value, int) and not isinstance(value, bool) and float in plain and int not in plain:
        return float(value)
    if not isinstance(value, tuple(plain)):
        raise ToonprepError(f"step {step!r} option {field!r} must be {' or '.join(t.__name__ for t in plain)}")
    return value
