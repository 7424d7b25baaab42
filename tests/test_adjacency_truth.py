"""Every adjacency slot toonprep writes, checked against the brute-force definition (issue 10).

The definition, written here without any toonprep kernel: vertices are one position when their coordinates are
bit-identical (``-0.0 == +0.0``); a triangle is degenerate when two corners share a position or its cross product
is zero; two non-degenerate triangles are neighbours across an edge when both run it, in opposite directions.
A slot with exactly one such neighbour holds that neighbour's corner opposite the edge; a slot with none holds the
border value; at a non-manifold edge (3+ triangles) the slot holds the border value or one valid neighbour, and the
choice is mutual. Degenerate triangles are never a neighbour and have border values on all three edges.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
from conftest import corpus_params

from toonprep.gltf import load
from toonprep.gltf.build import add_mesh, new_document
from toonprep.steps import build_adjacency, extract_edges


def brute_force_slots(positions: np.ndarray, triangles: np.ndarray, border: str) -> list[list[set[int]]]:
    """For each triangle and edge, the set of values the slot may hold, and the neighbours it may name.

    Returns ``allowed[t][e]`` = set of allowed slot values. Built with dicts over byte keys, O(m) Python.
    """
    canonical = positions.astype(positions.dtype) + positions.dtype.type(0.0)
    keys = [row.tobytes() for row in canonical]
    p64 = positions.astype(np.float64)
    half_edges: dict[tuple[bytes, bytes], list[tuple[int, int]]] = defaultdict(list)
    degenerate = []
    for t, (a, b, c) in enumerate(triangles.tolist()):
        ka, kb, kc = keys[a], keys[b], keys[c]
        cross = np.cross(p64[b] - p64[a], p64[c] - p64[a])
        bad = ka == kb or kb == kc or kc == ka or not np.any(cross != 0.0)
        degenerate.append(bad)
        if not bad:
            for e, (u, v) in enumerate(((ka, kb), (kb, kc), (kc, ka))):
                half_edges[(u, v)].append((t, e))
    allowed = []
    for t, corners in enumerate(triangles.tolist()):
        row = []
        for e in range(3):
            own = corners[(e + 2) % 3] if border == "opposite" else corners[e]
            if degenerate[t]:
                row.append({own})
                continue
            u, v = keys[corners[e]], keys[corners[(e + 1) % 3]]
            same = half_edges[(u, v)]
            reverse = half_edges[(v, u)]
            total = len(same) + len(reverse)
            if total == 1:
                row.append({own})
            elif total == 2:
                # a proper manifold edge: the neighbour if it runs the edge the other way, else a winding conflict
                row.append({triangles[reverse[0][0], (reverse[0][1] + 2) % 3]} if reverse else {own})
            else:
                row.append({own} | {int(triangles[n, (f + 2) % 3]) for n, f in reverse})
        allowed.append(row)
    return allowed, degenerate, keys


def check_primitive(positions: np.ndarray, triangles: np.ndarray, adjacency: np.ndarray, border: str) -> None:
    """Assert every slot of ``adjacency`` (m,6) against :func:`brute_force_slots`, and mutuality at fans."""
    allowed, degenerate, keys = brute_force_slots(positions, triangles, border)
    assert adjacency.shape == (len(triangles), 6)
    np.testing.assert_array_equal(adjacency[:, 0::2], triangles)
    wrong = [
        (t, e, int(adjacency[t, 2 * e + 1]), sorted(allowed[t][e]))
        for t in range(len(triangles))
        for e in range(3)
        if int(adjacency[t, 2 * e + 1]) not in allowed[t][e]
    ]
    assert not wrong, f"{len(wrong)} wrong slots, first (triangle, edge, got, allowed): {wrong[:5]}"
    # Non-manifold edges: a slot naming a neighbour must be named back by exactly one candidate.
    by_edge: dict[frozenset, list[tuple[int, int]]] = defaultdict(list)
    for t, corners in enumerate(triangles.tolist()):
        if not degenerate[t]:
            for e in range(3):
                by_edge[frozenset((keys[corners[e]], keys[corners[(e + 1) % 3]]))].append((t, e))
    for fan in by_edge.values():
        if len(fan) < 3:
            continue
        for t, e in fan:
            value = int(adjacency[t, 2 * e + 1])
            own = triangles[t, (e + 2) % 3] if border == "opposite" else triangles[t, e]
            mine = int(triangles[t, (e + 2) % 3])  # what a neighbour that names t holds in its slot
            start = keys[triangles[t, (e + 1) % 3]]  # a neighbour runs the edge the other way: it starts here
            named_back = [
                (n, f)
                for n, f in fan
                if n != t
                and keys[triangles[n, f]] == start
                and int(triangles[n, (f + 2) % 3]) == value
                and int(adjacency[n, 2 * f + 1]) == mine
            ]
            assert named_back or value == own, f"triangle {t} edge {e} names a neighbour that does not name it back"


def adjacency_of(doc, prim) -> np.ndarray:
    entry = prim.json["extras"]["toonprep"]["adjacency"]
    return doc.read_accessor(entry["accessor"]).reshape(-1, 6).astype(np.int64)


def sliver_strip() -> tuple[np.ndarray, np.ndarray]:
    """Two proper faces with a zero-area sliver between them: the sliver's corners 1 and 4 are one position.

    Face A (0, 1, 2) and face B (4, 3, 2) share the edge between positions P1 = (1, 0, 0) and P2 = (0, 1, 0),
    but B reaches P1 through vertex 4, a second copy of it; the sliver (1, 4, 5) holds both copies.
    """
    positions = np.array(
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [1, 0, 0], [2, 0, 0]], dtype=np.float32
    )
    triangles = np.array([[0, 1, 2], [4, 3, 2], [1, 4, 5]], dtype=np.uint32)
    return positions, triangles


@pytest.mark.parametrize("tolerance", [0.0, 1e-3])  # above 0 too: bit-identical positions are never split
@pytest.mark.parametrize("border", ["opposite", "repeat"])
def test_sliver_between_two_faces_keeps_their_adjacency(tmp_path, border, tolerance):
    positions, triangles = sliver_strip()
    doc = new_document()
    add_mesh(doc, "strip", {"POSITION": positions}, triangles)
    report = build_adjacency.apply(doc, build_adjacency.Options(border=border, weld_tolerance=tolerance))
    doc.save(tmp_path / "strip.glb")
    saved = load(tmp_path / "strip.glb")
    adjacency = adjacency_of(saved, saved.primitives()[0])
    # A runs P1->P2 (edge 1), B runs P2->P1 (edge 2, through vertex 4): each names the other's opposite corner.
    assert adjacency[0, 3] == 3 and adjacency[1, 5] == 0
    sliver_border = [1, 4, 5] if border == "repeat" else [5, 1, 4]  # repeat: the start vertex of each edge
    np.testing.assert_array_equal(adjacency[2, 1::2], sliver_border)
    check_primitive(positions, triangles, adjacency, border)
    assert report["totals"]["degenerate_triangles"] == 1


def test_sliver_is_no_false_border_in_extract_edges():
    positions, triangles = sliver_strip()
    doc = new_document()
    add_mesh(doc, "strip", {"POSITION": positions}, triangles)
    edges, counts = extract_edges.mesh_edges(doc.primitives(), ("border",), extract_edges.Options(types=("border",)))
    # The open outline of the two faces is the square's 4 sides; the shared diagonal P1-P2 is no border.
    outline = {frozenset(positions[v].tobytes() for v in pair) for pair in edges[0]["border"].tolist()}
    assert frozenset((positions[1].tobytes(), positions[2].tobytes())) not in outline
    assert counts["border"] == 4


@pytest.mark.parametrize("border", ["opposite", "repeat"])
@pytest.mark.parametrize("path", corpus_params())
def test_every_corpus_adjacency_slot_matches_the_definition(tmp_path, path, border):
    doc = load(path)
    build_adjacency.apply(doc, build_adjacency.Options(border=border))
    doc.save(tmp_path / "out.glb")
    saved = load(tmp_path / "out.glb")
    checked = 0
    for prim in saved.primitives(triangles_only=True):
        if "POSITION" not in prim.attributes or len(prim.triangles) == 0:
            continue
        check_primitive(prim.positions, prim.triangles, adjacency_of(saved, prim), border)
        checked += 1
    if checked == 0:
        pytest.skip(f"{path.name} has no triangle primitive")


def with_slivers(positions: np.ndarray, triangles: np.ndarray, count: int, seed: int):
    """The mesh made ugly as exporters make it: in ``count`` random triangles one corner is replaced by a new copy
    of its vertex (same position bits), and a zero-area sliver joins the copy, the original and a third corner.

    Returns ``(positions, triangles, original_vertex)`` where ``original_vertex[v]`` maps every vertex of the ugly
    mesh to the vertex it copies (itself for the old ones); the first ``len(triangles)`` triangles are the old ones.
    """
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(triangles), size=min(count, len(triangles)), replace=False)
    corner = rng.integers(0, 3, size=len(chosen))
    ugly = triangles.astype(np.int64).copy()
    copies = ugly[chosen, corner]
    new_ids = len(positions) + np.arange(len(chosen))
    ugly[chosen, corner] = new_ids
    third = triangles[chosen, (corner + 1) % 3]
    slivers = np.column_stack([copies, new_ids, third])
    original = np.concatenate([np.arange(len(positions)), copies])
    return (
        np.concatenate([positions, positions[copies]]),
        np.concatenate([ugly, slivers]).astype(np.uint32),
        original,
    )


def adjacency_via_step(positions: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, dict]:
    doc = new_document()
    add_mesh(doc, "ugly", {"POSITION": positions.astype(np.float32)}, triangles.astype(np.uint32))
    report = build_adjacency.apply(doc, build_adjacency.Options())
    return adjacency_of(doc, doc.primitives()[0]), report["totals"]


def assert_slivers_change_no_neighbour(positions: np.ndarray, triangles: np.ndarray, seed: int) -> None:
    clean, _ = adjacency_via_step(positions, triangles)
    ugly_positions, ugly_triangles, original = with_slivers(positions, triangles, 200, seed)
    ugly, totals = adjacency_via_step(ugly_positions, ugly_triangles)
    check_primitive(ugly_positions.astype(np.float32), ugly_triangles, ugly, "opposite")
    # The old triangles see the same neighbours as before (slot values mapped back to the vertex they copy).
    np.testing.assert_array_equal(original[ugly[: len(triangles)]], clean)
    assert totals["degenerate_triangles"] == 200 + int(_degenerate_count(positions, triangles))


def _degenerate_count(positions: np.ndarray, triangles: np.ndarray) -> int:
    return sum(brute_force_slots(positions.astype(np.float32), triangles, "opposite")[1])


def test_slivers_inserted_into_a_sphere_change_no_neighbour():
    from toonprep.geometry.shapes import uv_sphere

    positions, _, _, triangles = uv_sphere(1.0, 16, 24)  # seam column and poles: many exact duplicate positions
    assert_slivers_change_no_neighbour(positions.astype(np.float32), triangles, seed=1)


@pytest.mark.parametrize("name", ["Duck.glb", "LeePerrySmith.glb", "DamagedHelmet.glb", "CesiumMan.glb"])
def test_slivers_inserted_into_real_meshes_change_no_neighbour(models_dir, name):
    prim = load(models_dir / name).primitives()[0]
    assert_slivers_change_no_neighbour(prim.positions, prim.triangles, seed=len(name))


# ---------------------------------------------------------------------------------------- the tolerance weld
# A mesh split into one vertex per corner and jittered by much less than the tolerance D, D well below the gap
# between distinct positions: under D every copy of a position is that position again, and a sliver (two corners on
# one position) collapses. So the definition above, applied to the *unjittered* split mesh, is the truth for the
# jittered one, slot by slot (issue F3: near-duplicate sliver corners split poles and tore the hull).


def split_and_jitter(positions: np.ndarray, triangles: np.ndarray, amplitude: float, seed: int):
    """``(clean, jittered, triangles)``: one float32 vertex per corner, jittered by up to ``amplitude`` per
    coordinate, except the corners of collinear triangles with distinct corners (kept exact, so they stay
    zero-area)."""
    clean = positions.astype(np.float32)[triangles.reshape(-1)]
    p = clean.astype(np.float64).reshape(-1, 3, 3)
    flat = ~np.any(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]) != 0.0, axis=1)
    flat &= ~(p == p[:, [1, 2, 0]]).all(axis=2).any(axis=1)  # slivers (two equal corners) are jittered
    keep = np.repeat(flat, 3)
    rng = np.random.default_rng(seed)
    jittered = clean + rng.uniform(-amplitude, amplitude, clean.shape).astype(np.float32) * ~keep[:, None]
    return clean, jittered.astype(np.float32), np.arange(len(clean), dtype=np.uint32).reshape(-1, 3)


def position_gap(positions: np.ndarray) -> float:
    """The smallest distance between two distinct positions."""
    from scipy.spatial import cKDTree

    unique = np.unique(positions.astype(np.float64), axis=0)
    return float(cKDTree(unique).query(unique, k=2)[0][:, 1].min()) if len(unique) > 1 else np.inf


def sphere_with_pole_slivers(rings: int = 10, segments: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """A UV sphere as exporters write it: quads split in two, the pole rows keep their zero-area halves."""
    from toonprep.geometry.shapes import uv_sphere

    positions = uv_sphere(1.0, rings, segments)[0]
    r, s = np.meshgrid(np.arange(rings), np.arange(segments), indexing="ij")
    a = (r * (segments + 1) + s).reshape(-1)
    b, c, d = a + segments + 1, a + segments + 2, a + 1
    return positions, np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)])


def jittered_adjacency(jittered, triangles, border, tolerance, ignore_winding=False):
    doc = new_document()
    add_mesh(doc, "jittered", {"POSITION": jittered}, triangles)
    options = build_adjacency.Options(border=border, weld_tolerance=tolerance, ignore_winding=ignore_winding)
    totals = build_adjacency.apply(doc, options)["totals"]
    return adjacency_of(doc, doc.primitives()[0]), totals


@pytest.mark.parametrize("border", ["opposite", "repeat"])
def test_jittered_split_sphere_has_the_adjacency_of_the_unjittered_one(border):
    clean, jittered, triangles = split_and_jitter(*sphere_with_pole_slivers(), 1e-6, seed=3)
    adjacency, totals = jittered_adjacency(jittered, triangles, border, 1e-5)
    check_primitive(clean, triangles, adjacency, border)
    slivers = sum(brute_force_slots(clean, triangles, border)[1])
    assert slivers == 32  # 16 per pole
    assert totals == {"triangles": 320, "border_edges": 0, "non_manifold_edges": 0, "inconsistent_windings": 0,
                      "degenerate_triangles": slivers}


def test_jittered_split_sphere_has_no_false_edges_and_an_untorn_hull():
    from toonprep.steps import bake_outline_normals

    clean, jittered, triangles = split_and_jitter(*sphere_with_pole_slivers(), 1e-6, seed=4)
    doc = new_document()
    add_mesh(doc, "jittered", {"POSITION": jittered}, triangles)
    options = extract_edges.Options(types=("border", "crease"), weld_tolerance=1e-5)
    _, counts = extract_edges.mesh_edges(doc.primitives(), ("border", "crease"), options)
    assert counts == {"border": 0, "crease": 0}  # a closed smooth sphere (22.5 degrees between faces at most)
    bake_outline_normals.apply(doc, bake_outline_normals.Options(weld_tolerance=1e-5))
    outline = doc.primitives()[0].attribute("_OUTLINE_NORMAL").astype(np.float64)
    keys = [row.tobytes() for row in clean]
    copies = defaultdict(list)
    for v, key in enumerate(keys):
        copies[key].append(v)
    for members in copies.values():  # every copy of one position: one direction (the hull does not tear)
        assert (outline[members] == outline[members[0]]).all()
    radial = clean / np.linalg.norm(clean, axis=1, keepdims=True)
    off = np.degrees(np.arccos(np.clip((outline * radial).sum(1), -1, 1)))
    assert off.max() < 2.0  # 1.06 degrees on the rings (the tessellation's angle weighting)
    assert off[np.abs(clean[:, 1]) == 1.0].max() < 0.01  # the poles: before the fix their copies were 122 apart


@pytest.mark.parametrize("path", corpus_params())
def test_every_jittered_split_corpus_primitive_has_the_adjacency_of_the_unjittered_one(path):
    checked = 0
    for prim in load(path).primitives(triangles_only=True):
        if "POSITION" not in prim.attributes or len(prim.triangles) == 0:
            continue
        tolerance = position_gap(prim.positions) / 4
        clean, jittered, triangles = split_and_jitter(prim.positions, prim.triangles, tolerance / 8, seed=checked)
        adjacency, _ = jittered_adjacency(jittered, triangles, "opposite", tolerance)
        check_primitive(clean, triangles, adjacency, "opposite")
        checked += 1
    if checked == 0:
        pytest.skip(f"{path.name} has no triangle primitive")


def test_ignore_winding_pairs_the_flat_continuation_at_a_non_manifold_edge():
    # Spine P0-P1 shared by A (y = 0 plane, x > 0), B (y = 0 plane, x < 0, wound like A: against it) and a fin C
    # (x = 0 plane, wound consistently with A). The flattest continuation of A is B: with --ignore-winding A and B
    # pair, and C is left alone. Without it only C runs the edge the other way, so A and C pair.
    positions = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0.5], [-1, 0, 0.5], [0, 1, 0.5]], np.float32)
    triangles = np.array([[0, 2, 1], [1, 0, 3], [0, 1, 4]], np.uint32)
    for ignore_winding, partner in ((True, 3), (False, 4)):
        adjacency, totals = jittered_adjacency(positions, triangles, "opposite", 0.0, ignore_winding)
        assert adjacency[0, 5] == partner  # A's edge 2 (P1 -> P0)
        assert totals["non_manifold_edges"] == 1
    adjacency, _ = jittered_adjacency(positions, triangles, "opposite", 0.0, True)
    assert adjacency[1, 1] == 2 and adjacency[2, 1] == 4  # B names A back; C's spine edge is a border (own vertex)


def test_strip_rows_follow_the_gltf_corner_order():
    # glTF 3.7.2.1: strip triangle i is (v_i, v_i+1, v_i+2) for even i and (v_i, v_i+2, v_i+1) for odd i.
    from toonprep.gltf.primitives import TRIANGLE_STRIP

    positions = np.array([[x, y, 0] for x in range(4) for y in range(2)], np.float32)  # a zigzag ribbon
    strip = np.array([0, 1, 2, 3, 4, 5, 6, 7], np.uint16)
    doc = new_document()
    add_mesh(doc, "ribbon", {"POSITION": positions}, strip)  # the index sequence, as it is
    doc.json["meshes"][0]["primitives"][0]["mode"] = TRIANGLE_STRIP
    build_adjacency.apply(doc, build_adjacency.Options())
    adjacency = adjacency_of(doc, doc.primitives()[0])
    v = strip.tolist()
    expected = [(v[i], v[i + 1], v[i + 2]) if i % 2 == 0 else (v[i], v[i + 2], v[i + 1]) for i in range(len(v) - 2)]
    np.testing.assert_array_equal(adjacency[:, 0::2], expected)
    check_primitive(positions, np.array(expected), adjacency, "opposite")
