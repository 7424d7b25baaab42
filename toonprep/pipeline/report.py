"""The run report: the data (``report.json``, also what ``run --json`` prints) and a self-contained ``index.html``.

Report data::

    {"toonprep": version, "pipeline", "output", "executor", "seconds",
     "counts": {"new", "changed", "cached", "failed", "retried"}, "written", "failed",
     "pictures": "N rendered" | "none: <why>" | "not asked for", "validator": "<command>" | "not installed" | ...,
     "files": [one result per asset, see toonprep.pipeline.batch; plus "validator": {"errors", "warnings",
               "codes"} and "changes": ["step: figures", ...] where known]}

The page needs no network: styles and the filter script are inline, pictures lie beside it (``images/``, PNG,
named by each asset's cache key so unchanged assets keep theirs). Pictures no row uses any more are removed.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

from .. import __version__
from ..errors import ToonprepError
from .cache import Cache
from .validator import find_validator, validate_files

STATUSES = ("new", "changed", "cached", "failed")


def step_changes(steps: list[dict[str, Any]]) -> list[str]:
    """One line per step with the figures its command prints (the report's ``totals``)."""
    lines = []
    for step in steps:
        report = step.get("report") or {}
        totals = report.get("totals") if isinstance(report, dict) else None
        if isinstance(totals, dict) and totals:
            figures = ", ".join(f"{value} {key.replace('_', ' ')}" for key, value in totals.items())
        else:
            figures = "done"
        lines.append(f"{step.get('step')}: {figures}")
    return lines


def finish_report(
    results: list[dict[str, Any]],
    folder: Path | None,
    cache: Cache | None,
    meta: dict[str, Any],
    pictures_wanted: bool = False,
) -> dict[str, Any]:
    """Complete the results (step figures; validator verdicts when ``folder`` is given and a validator is
    installed), write the report into ``folder`` (if given) and return the report data."""
    for result in results:
        if "steps" in result:
            result["changes"] = step_changes(result["steps"])
    validator = _validate(results, cache) if folder is not None else "not asked for"
    counts = {status: sum(r["status"] == status for r in results) for status in STATUSES}
    counts["retried"] = sum(1 for r in results if r.get("retried"))
    data = {"toonprep": __version__, **meta, "counts": counts, "written": counts["new"] + counts["changed"],
            "failed": counts["failed"], "pictures": _pictures_note(results, pictures_wanted),
            "validator": validator, "files": results}
    if folder is not None:
        write_report(folder, data)
    return data


def _validate(results: list[dict[str, Any]], cache: Cache | None) -> str:
    """Validator verdicts for every output (cached assets keep the verdict recorded with them)."""
    command = find_validator()
    if command is None:
        return "not installed (npm install --prefix tools/validator, or a gltf-validator command on PATH)"
    todo = [r for r in results if r["status"] != "failed" and "validator" not in r]
    try:
        found = validate_files([Path(r["output"]).absolute() for r in todo], command)
    except ToonprepError as err:
        return f"failed: {err}"
    for result in todo:
        verdict = found.get(str(Path(result["output"]).absolute()))
        if verdict is not None:
            result["validator"] = verdict
            if cache is not None:
                cache.update_result(Path(result["output"]), validator=verdict)
    return " ".join(Path(part).name for part in command)


def _pictures_note(results: list[dict[str, Any]], wanted: bool) -> str:
    if not wanted:
        return "not asked for"
    rendered = sum("picture" in r for r in results)
    errors = [r["picture_error"] for r in results if "picture_error" in r]
    if rendered == 0 and errors:
        return f"none: {errors[0]}"
    return f"{rendered} rendered" + (f", {len(errors)} failed" if errors else "")


def write_report(folder: Path, data: dict[str, Any]) -> None:
    """``folder/report.json`` and ``folder/index.html`` (together, all or none); unused pictures in ``folder/images``
    go."""
    from ..gltf.atomic import write_files_atomic

    folder = Path(folder)
    write_files_atomic({folder / "report.json": json.dumps(data, indent=2, default=str).encode() + b"\n",
                        folder / "index.html": render_html(data, folder).encode()})
    used = {Path(r["picture"]).name for r in data["files"] if r.get("picture")}
    images = folder / "images"
    if images.is_dir():
        for path in images.glob("*.png"):
            if path.name not in used:
                path.unlink(missing_ok=True)


_STYLE = """
body{font:14px/1.4 system-ui,sans-serif;margin:1.5em;color:#222;background:#fafafa}
h1{font-size:1.3em;margin:0 0 .3em} .meta{color:#555;margin:.2em 0}
.filters{margin:1em 0} .filters button{margin-right:.4em;padding:.3em .8em;border:1px solid #999;border-radius:4px;
background:#fff;cursor:pointer} .filters button.on{background:#333;color:#fff}
table{border-collapse:collapse;width:100%;background:#fff} td,th{border-bottom:1px solid #ddd;padding:.4em .6em;
text-align:left;vertical-align:top} th{background:#eee}
.status{font-weight:600;padding:.1em .5em;border-radius:3px;color:#fff}
.s-new{background:#2a7ab0}.s-changed{background:#b07a2a}.s-cached{background:#777}.s-failed{background:#b02a2a}
.error{color:#b02a2a;font-family:monospace} .muted{color:#888;overflow-wrap:anywhere} ul{margin:0;padding-left:1.1em}
img{display:block;max-width:360px} figure{margin:0} figcaption{color:#888;font-size:.85em}
.valid{color:#2a8a2a} .invalid{color:#b02a2a}
"""

_SCRIPT = """
function show(status){
  document.querySelectorAll('.filters button').forEach(b=>b.classList.toggle('on',b.dataset.filter===status));
  document.querySelectorAll('tr.asset').forEach(r=>{r.hidden=!(status==='all'||r.dataset.status===status);});
}
document.querySelectorAll('.filters button').forEach(b=>b.addEventListener('click',()=>show(b.dataset.filter)));
"""


def render_html(data: dict[str, Any], folder: Path) -> str:
    """The report page (see the module docstring); picture paths are made relative to ``folder``."""
    e = html.escape
    counts = data["counts"]
    buttons = [f'<button data-filter="all" class="on">all ({len(data["files"])})</button>']
    buttons += [f'<button data-filter="{s}">{s} ({counts[s]})</button>' for s in STATUSES]
    rows = [_row(result, folder) for result in data["files"]]
    retried = f", {counts['retried']} retried after a worker died" if counts["retried"] else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>toonprep run report</title>
<style>{_STYLE}</style></head><body>
<h1>toonprep run: {e(str(data.get("pipeline", "")))}</h1>
<p class="meta">{data["written"]} written ({counts["new"]} new, {counts["changed"]} changed), {counts["cached"]} cached,
{counts["failed"]} failed{retried} &middot; {e(str(data.get("seconds", "")))} s on {e(str(data.get("executor", "")))}
&middot; toonprep {e(data["toonprep"])}</p>
<p class="meta" id="pictures-note">Pictures (input | output, hull outline from the lighting normals | from the baked
outline channel, one camera): {e(data["pictures"])}</p>
<p class="meta" id="validator-note">Khronos glTF-Validator: {e(str(data["validator"]))}</p>
<div class="filters">{"".join(buttons)}</div>
<table><thead><tr><th>status</th><th>before | after</th><th>asset</th><th>what the steps changed</th>
<th>validator</th></tr></thead>
<tbody>
{"".join(rows)}
</tbody></table>
<script>{_SCRIPT}</script>
</body></html>
"""


def _row(result: dict[str, Any], folder: Path) -> str:
    e = html.escape
    status = result["status"]
    where = []
    if result.get("worker"):
        where.append(f"worker {result['worker']}")
    if "seconds" in result and status != "cached":
        where.append(f"{result['seconds']:.2f} s")
    if result.get("retried"):
        where.append(f"retried after {result['retried']} worker death(s)")
    asset = (f'<b>{e(Path(result["input"]).name)}</b><br><span class="muted">{e(result["input"])} &rarr; '
             f'{e(result["output"])}</span>')
    if status != "failed":
        asset += f'<br><span class="reason">{e(result.get("reason", ""))}</span>'
    if where:
        asset += f'<br><span class="muted where">{e("; ".join(where))}</span>'
    if status == "failed":
        changes = f'<span class="error">{e(result["error"])}</span>'
    else:
        items = [e(line) for line in result.get("changes", [])] + [
            f'<span class="muted">{e(note)}</span>' for note in result.get("notes", [])]
        changes = "<ul>" + "".join(f"<li>{item}</li>" for item in items) + "</ul>" if items else ""
    verdict = result.get("validator")
    if verdict is None:
        valid = '<span class="muted">&ndash;</span>'
    elif verdict["errors"] == 0 and verdict["warnings"] == 0:
        valid = '<span class="valid">valid</span>'
    else:
        css = "invalid" if verdict["errors"] else "valid"
        codes = ", ".join(verdict["codes"][:4])
        valid = (f'<span class="{css}">{verdict["errors"]} errors, {verdict["warnings"]} warnings</span>'
                 f'<br><span class="muted">{e(codes)}</span>')
    if result.get("picture"):
        relative = Path(result["picture"]).absolute().relative_to(folder.absolute()).as_posix()
        picture = (f'<figure><img src="{e(relative)}" alt="before and after: {e(Path(result["input"]).name)}">'
                   "<figcaption>before: outline from the lighting normals | after: from the baked channel"
                   "</figcaption></figure>")
    else:
        picture = f'<span class="muted">{e(result.get("picture_error", "no picture"))}</span>'
    return (f'<tr class="asset" data-status="{status}"><td><span class="status s-{status}">{status}</span></td>'
            f"<td>{picture}</td><td>{asset}</td><td>{changes}</td><td>{valid}</td></tr>\n")
