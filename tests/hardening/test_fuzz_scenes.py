"""Fuzzing the scene-file reader: whatever the file holds, ``read_scenes`` returns a valid SceneBatch or raises a
SceneFileError that names the file; never another exception, never a hang."""

from __future__ import annotations

import copy
import functools
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import event, example, given
from hypothesis import strategies as st

from kbrec.scenes import SceneBatch, SceneFileError, make_header, read_header, read_scenes, write_scenes
from tests.hardening.conftest import NASTY_NUMBERS, fuzz, member_paths, mutated_bytes

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

CLASSES = ["Mug", "Plate", "Fork"]
HEADER = {"format": "kbrec-scenes", "version": 1, "classes": CLASSES}

# ---------------------------------------------------------------- strategies: scene files, right and wrong
numbers = st.one_of(st.floats(-10.0, 10.0), st.floats(allow_nan=True, allow_infinity=True), st.integers(-5, 5),
                    st.sampled_from(NASTY_NUMBERS))
junk = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=4),
                    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner, max_size=3),
                    max_leaves=6)


def vector(n: int) -> st.SearchStrategy[Any]:
    """Mostly n numbers; sometimes the wrong count, sometimes not a list of numbers at all."""
    return st.one_of(st.lists(numbers, min_size=n, max_size=n), st.lists(numbers, max_size=n + 2), junk)


rotation = st.one_of(st.just([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), st.just([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
                     st.lists(vector(3), min_size=3, max_size=3), junk)
ids = st.one_of(st.sampled_from(["a", "b", "c", ""]), st.text(max_size=3), st.integers(0, 3))
labels = st.one_of(st.sampled_from([*CLASSES, "Saucer", "https://w3id.org/kbrec/ontologies/tabletop#Mug", ""]), junk)


def some_keys_dropped(strategy: st.SearchStrategy[dict[str, Any]]) -> st.SearchStrategy[dict[str, Any]]:
    """The dictionaries of ``strategy``, sometimes with required members removed."""
    @st.composite
    def drop(draw: st.DrawFn) -> dict[str, Any]:
        d = draw(strategy)
        gone = draw(st.sets(st.sampled_from(sorted(d)), max_size=2)) if d and draw(st.integers(0, 4)) == 0 else set()
        return {k: v for k, v in d.items() if k not in gone}
    return drop()


box = some_keys_dropped(st.fixed_dictionaries(
    {"type": st.just("box"), "centroid": vector(3), "extents": vector(3)}, optional={"rotation": rotation, "yaw": numbers}))
patch = some_keys_dropped(st.fixed_dictionaries(
    {"type": st.just("patch"), "centroid": vector(3), "normal": vector(3)},
    optional={"polygon": st.lists(vector(3), max_size=6) | junk, "extents": vector(2), "axis": vector(3), "area": numbers}))
obj = some_keys_dropped(st.fixed_dictionaries(
    {"id": ids, "geometry": st.one_of(box, patch, junk)},
    optional={"label": labels,
              "features": st.dictionaries(st.sampled_from(["planarity", "hue", "x"]), st.none() | numbers, max_size=3) | junk,
              "confidence": st.lists(numbers, max_size=4) | st.dictionaries(st.sampled_from([*CLASSES, "Other"]), numbers, max_size=3) | junk,
              "track": ids, "probabilities": st.dictionaries(st.sampled_from(CLASSES), numbers, max_size=2)}))
scene = some_keys_dropped(st.fixed_dictionaries(
    {"id": ids, "objects": st.lists(obj, max_size=4) | junk},
    optional={"edges": st.lists(st.lists(ids, min_size=2, max_size=2) | junk, max_size=3) | junk,
              "support": st.fixed_dictionaries({"centroid": vector(3), "polygon": st.lists(vector(2), max_size=5)}) | junk,
              "metadata": st.dictionaries(st.text(max_size=3), junk, max_size=2) | junk}))
header = st.one_of(
    st.just(HEADER), st.just({"format": "kbrec-scenes", "version": 1}),
    some_keys_dropped(st.fixed_dictionaries(
        {"format": st.sampled_from(["kbrec-scenes", "kbrec-scene", ""]) | junk, "version": st.sampled_from([1, 2, 1.0, "1"]) | junk},
        optional={"classes": st.lists(st.sampled_from([*CLASSES, "Mug"]), max_size=4) | junk, "domain": st.text(max_size=3) | junk,
                  "seed": junk})),
    junk)


def file_bytes(head: Any, scenes: list[Any], single_document: bool) -> bytes:
    if single_document:
        return json.dumps({"header": head, "scenes": scenes}).encode()
    return "\n".join(json.dumps(x) for x in [head, *scenes]).encode() + b"\n"


# Valid scene files with plausible values, for mutation one member at a time.
coordinate = st.floats(-1e6, 1e6, allow_subnormal=False) | st.sampled_from([0.0, -0.0, 1e-300])
length = st.floats(0.0, 1e3) | st.just(0.0)
point3 = st.lists(coordinate, min_size=3, max_size=3)


@st.composite
def rotations(draw: st.DrawFn) -> list[list[float]]:
    q = np.array(draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4)))
    q = q / np.linalg.norm(q) if np.linalg.norm(q) > 1e-3 else np.array([1.0, 0, 0, 0])
    w, x, y, z = q
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]


valid_box = st.fixed_dictionaries({"type": st.just("box"), "centroid": point3, "extents": st.lists(length, min_size=3, max_size=3)},
                                  optional={"rotation": rotations()}) | st.fixed_dictionaries(
    {"type": st.just("box"), "centroid": point3, "extents": st.lists(length, min_size=3, max_size=3), "yaw": st.floats(-10, 10)})
unit_normal = st.sampled_from([[0, 0, 1], [0, 1, 0], [1, 0, 0], [0.6, 0, 0.8], [0, 0, -2]])
valid_patch = st.fixed_dictionaries(
    {"type": st.just("patch"), "centroid": point3, "normal": unit_normal, "polygon": st.lists(point3, min_size=3, max_size=6)},
    optional={"axis": point3, "area": length}) | st.fixed_dictionaries(
    {"type": st.just("patch"), "centroid": point3, "normal": unit_normal, "extents": st.lists(length, min_size=2, max_size=2)},
    optional={"axis": point3, "polygon": st.lists(point3, min_size=3, max_size=5)})


@st.composite
def valid_scene(draw: st.DrawFn, index: int, labelled: bool) -> dict[str, Any]:
    n = draw(st.integers(0, 5))
    objects = []
    for i in range(n):
        o: dict[str, Any] = {"id": f"o{i}", "geometry": draw(valid_box | valid_patch)}
        if labelled and draw(st.booleans()):
            o["label"] = draw(st.sampled_from(CLASSES))
        if labelled and draw(st.booleans()):
            o["confidence"] = draw((st.lists(st.floats(0, 1), min_size=len(CLASSES), max_size=len(CLASSES))
                                    | st.dictionaries(st.sampled_from(CLASSES), st.floats(0, 1), max_size=3)).filter(
                lambda c: sum(c.values() if isinstance(c, dict) else c) > 0))  # all-zero confidences say nothing: refused
        if draw(st.booleans()):
            o["features"] = draw(st.dictionaries(st.sampled_from(["planarity", "hue"]), st.floats(-1e3, 1e3) | st.none(), max_size=2))
        if draw(st.booleans()):
            o["track"] = draw(st.sampled_from(["t1", "t2", 7]))
        objects.append(o)
    scene: dict[str, Any] = {"id": f"s{index}", "objects": objects}
    if n >= 2 and draw(st.booleans()):
        pairs = [[f"o{a}", f"o{b}"] for a in range(n) for b in range(a + 1, n)]
        scene["edges"] = draw(st.lists(st.sampled_from(pairs), max_size=4, unique_by=tuple))
    if draw(st.booleans()):
        scene["support"] = {"centroid": draw(point3), "polygon": draw(st.lists(st.lists(coordinate, min_size=2, max_size=2),
                                                                               min_size=3, max_size=6))}
    if draw(st.booleans()):
        scene["metadata"] = {"seed": draw(st.integers(0, 9))}
    return scene


@st.composite
def valid_document(draw: st.DrawFn) -> dict[str, Any]:
    labelled = draw(st.booleans())
    head = dict(HEADER) if labelled else {"format": "kbrec-scenes", "version": 1}
    return {"header": head, "scenes": [draw(valid_scene(i, labelled)) for i in range(draw(st.integers(1, 3)))]}


@st.composite
def mutated_document(draw: st.DrawFn) -> tuple[dict[str, Any], int]:
    """A valid document after 0-2 edits of single members: deleted, emptied, duplicated (duplicate ids), or replaced
    by a value of the wrong type or a nasty number."""
    doc = copy.deepcopy(draw(valid_document()))
    edits = draw(st.integers(0, 2))
    for _ in range(edits):
        path = draw(st.sampled_from([p for p in member_paths(doc) if p]))
        parent = functools.reduce(lambda node, key: node[key], path[:-1], doc)
        key = path[-1]
        op = draw(st.sampled_from(["delete", "empty", "duplicate", "number", "junk"]))
        if op == "delete":
            del parent[key]
        elif op == "empty":
            parent[key] = [] if isinstance(parent[key], list) else {} if isinstance(parent[key], dict) else ""
        elif op == "duplicate" and isinstance(parent, list):
            parent.insert(key, copy.deepcopy(parent[key]))
        elif op == "number":
            parent[key] = draw(st.sampled_from(NASTY_NUMBERS))
        else:
            parent[key] = draw(junk)
    return doc, edits


# ---------------------------------------------------------------- the property
def check_read(path: Path, data: bytes) -> SceneBatch | None:
    """Write ``data`` to ``path`` and read it: a valid batch, or a SceneFileError naming the file."""
    path.write_bytes(data)
    start = time.perf_counter()
    try:
        batch = read_scenes(path)
    except SceneFileError as exc:
        assert str(path) in str(exc) and exc.problems, str(exc)
        batch = None
    assert time.perf_counter() - start < 10.0, "reading a small scene file took more than 10 s"
    if batch is not None:
        assert_valid(batch)
        assert read_header(path)["format"] == "kbrec-scenes"
    return batch


def assert_valid(batch: SceneBatch) -> None:
    """What every later step relies on: consistent sizes, finite geometry, labels and edges in range."""
    n, k = batch.n_nodes, len(batch.class_names)
    assert batch.n_scenes >= 1 and batch.node_ptr[0] == 0 and np.all(np.diff(batch.node_ptr) >= 0)
    assert len(set(batch.class_names)) == k
    assert len(set(batch.scene_ids.tolist())) == batch.n_scenes
    p = batch.primitives
    assert p.centroid.shape == (n, 3) and p.axes.shape == (n, 3, 3) and p.extents.shape == (n, 3)
    assert np.isfinite(p.centroid).all() and np.isfinite(p.axes).all() and np.isfinite(p.extents).all()
    assert (p.extents >= 0).all()
    gram = np.einsum("nji,njk->nik", p.axes, p.axes)  # the axes are rotations: orthonormal columns, determinant +1
    assert np.allclose(gram, np.eye(3), atol=1e-3) and (np.linalg.det(p.axes) > 0).all() if n else True
    assert np.all(np.isnan(p.area) | (np.isfinite(p.area) & (p.area >= 0)))
    assert batch.labels.shape == (n,) and np.all((batch.labels >= -1) & (batch.labels < k))
    for values in batch.measured.values():
        assert values.shape == (n,) and not np.isinf(values).any()
    if batch.confidence is not None:
        assert batch.confidence.shape == (n, k)
        assert not (batch.confidence < 0).any() and not np.isinf(batch.confidence).any()
    if batch.edges is not None and len(batch.edges):
        assert batch.edges.min() >= 0 and batch.edges.max() < n
        assert np.array_equal(batch.scene_of[batch.edges[:, 0]], batch.scene_of[batch.edges[:, 1]])
    for s in range(batch.n_scenes):
        objects = batch.object_ids[batch.node_ptr[s]:batch.node_ptr[s + 1]].tolist()
        assert len(set(objects)) == len(objects)
    present = batch.supports.present
    assert np.isfinite(batch.supports.centre[present]).all() and np.isfinite(batch.supports.polygon[present]).all()


# Bugs these tests found, kept as examples (each raised an exception other than SceneFileError, or returned NaN axes).
BIG = 10**400
BOX = {"type": "box", "centroid": [0.0, 0.0, 0.5], "extents": [0.1, 0.1, 0.1]}


@fuzz(450)
@given(case=mutated_document(), single_document=st.booleans())
@example(case=({"header": {"format": "kbrec-scenes", "version": 1},  # a geometry "type" that is a list: TypeError
                "scenes": [{"id": "s0", "objects": [{"id": "o0", "geometry": {"type": [], "centroid": [0, 0, 0], "extents": [0, 0, 0]}}]}]}, 1),
         single_document=False)
def test_valid_scene_files_with_one_member_changed(tmp_path: Path, case: tuple[dict[str, Any], int], single_document: bool) -> None:
    doc, edits = case
    batch = None
    if isinstance(doc.get("scenes"), list):
        batch = check_read(tmp_path / "fuzz.jsonl", file_bytes(doc.get("header"), doc["scenes"], single_document))
    if edits == 0:  # an unchanged valid file must read, whole
        assert batch is not None and batch.n_scenes == len(doc["scenes"])
        assert batch.n_nodes == sum(len(s["objects"]) for s in doc["scenes"])
    event(f"{edits} edit(s): " + ("read" if batch is not None else "SceneFileError"))


@fuzz(150)
@given(head=header, scenes=st.lists(scene, max_size=4), single_document=st.booleans())
@example(head=HEADER, scenes=[{"id": "s", "objects": [{"id": "a", "geometry": {**BOX, "centroid": [BIG, 0, 0]}}]}], single_document=False)
@example(head=HEADER, scenes=[{"id": "s", "objects": [{"id": "a", "geometry": BOX, "features": {"x": BIG}}]}], single_document=False)
@example(head=HEADER, scenes=[{"id": "s", "objects": [{"id": "a", "label": "Mug", "geometry": BOX, "confidence": [BIG, 0, 0]}]}],
         single_document=True)
@example(head=HEADER, scenes=[{"id": "s", "objects": [{"id": "a", "geometry": {"type": "patch", "centroid": [0, 0, 0], "normal": [1, 0, 0],
                                                                             "polygon": [[1, 1, 1]] * 3}}]}], single_document=False)
@example(head=HEADER, scenes=[{"id": "s", "objects": [{"id": "a", "geometry": {"type": "patch", "centroid": [0, 0, 0], "normal": [0, 0, 1],
         "polygon": [[1e308, 1e308, 0], [1e308, -1e308, 0], [-1e308, 1e308, 0]]}}]}], single_document=False)
@example(head=HEADER, scenes=[{"id": "s", "objects": [{"id": "a", "geometry": {"type": "patch", "centroid": [0, 0, 0], "normal": [1e300, 0, 0],
                                                                             "extents": [1, 1]}}]}], single_document=False)  # axes of det 0
@example(head={**HEADER, "classes": ["Mug", "Mug"]}, scenes=[{"id": "s", "objects": [{"id": "a", "label": "Mug", "geometry": BOX}]}],
         single_document=False)
def test_scene_files_of_random_structure(tmp_path: Path, head: Any, scenes: list[Any], single_document: bool) -> None:
    batch = check_read(tmp_path / "fuzz.jsonl", file_bytes(head, scenes, single_document))
    event("read" if batch is not None else "SceneFileError")


def valid_file() -> bytes:
    """A small, valid scene file with boxes, patches, edges, a support, confidences and features."""
    patch_obj = {"id": "t", "label": "Plate", "geometry": {"type": "patch", "centroid": [0.0, 0.0, 0.75], "normal": [0, 0, 1],
                                                          "polygon": [[-0.5, -0.4, 0.75], [0.5, -0.4, 0.75], [0.5, 0.4, 0.75]]}}
    mug = {"id": "m", "label": "Mug", "geometry": {"type": "box", "centroid": [0.1, 0.1, 0.8], "extents": [0.08, 0.08, 0.1], "yaw": 0.3},
           "features": {"planarity": 0.2}, "confidence": [0.7, 0.2, 0.1], "track": 4}
    fork = {"id": "f", "label": "Fork", "geometry": {"type": "box", "centroid": [-0.2, 0.1, 0.76], "extents": [0.2, 0.03, 0.01],
                                                     "rotation": [[0, -1, 0], [1, 0, 0], [0, 0, 1]]}, "confidence": {"Fork": 1.0}}
    scenes = [{"id": f"s{i}", "objects": [patch_obj, mug, fork], "edges": [["t", "m"], ["m", "f"]],
               "support": {"centroid": [0, 0, 0.75], "polygon": [[-0.7, -0.45], [0.7, -0.45], [0.7, 0.45], [-0.7, 0.45]]},
               "metadata": {"seed": i}} for i in range(4)]
    return file_bytes(HEADER, scenes, single_document=False)


VALID = valid_file()


@fuzz(700)
@given(data=mutated_bytes(VALID))
@example(data=VALID)
@example(data=VALID[:-40])  # truncated in the last scene
@example(data=b"\xef\xbb\xbf" + VALID)  # a byte-order mark, as Windows editors write
@example(data=VALID.replace(b"0.75]", b"1" + b"0" * 400 + b"]", 1))
@example(data=b"\xff\xfe" + VALID)  # not UTF-8: raised UnicodeDecodeError
@example(data=VALID + b'{"id":"deep","objects":[],"metadata":{"x":' + b"[" * 100_000 + b"]" * 100_000 + b"}}\n")  # RecursionError
def test_mutated_scene_files(tmp_path: Path, data: bytes) -> None:
    event("read" if check_read(tmp_path / "fuzz.jsonl", data) is not None else "SceneFileError")


@fuzz(250)
@given(data=st.binary(max_size=600) | st.text(max_size=200).map(str.encode))
@example(data=b"")
@example(data=b"\x00" * 64)
@example(data=b"[" * 100_000)
@example(data=b'{"header": {"format": "kbrec-scenes", "version": 1}, "scenes": ' + b"[" * 50_000 + b"]" * 50_000 + b"}")
def test_random_bytes(tmp_path: Path, data: bytes) -> None:
    check_read(tmp_path / "fuzz.json", data)


# ---------------------------------------------------------------- sizes: huge and empty
def test_huge_polygon_and_many_objects_read_quickly(tmp_path: Path) -> None:
    angles = np.linspace(0, 2 * np.pi, 100_000, endpoint=False)
    polygon = np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1).round(6).tolist()
    objects = [{"id": f"o{i}", "geometry": {"type": "box", "centroid": [i * 0.01, 0, 0.5], "extents": [0.1, 0.1, 0.1]}} for i in range(20_000)]
    scenes = [{"id": "big-patch", "objects": [{"id": "p", "geometry": {"type": "patch", "centroid": [0, 0, 0], "normal": [0, 0, 1], "polygon": polygon}}]},
              {"id": "many", "objects": objects}, {"id": "empty", "objects": []}]
    start = time.perf_counter()
    batch = check_read(tmp_path / "big.jsonl", file_bytes(HEADER, scenes, single_document=False))
    assert time.perf_counter() - start < 15.0
    assert batch is not None and batch.n_scenes == 3 and batch.n_nodes == 20_001
    assert batch.primitives.area[0] == pytest.approx(math.pi, rel=1e-3)


def test_round_trip_survives_the_fuzz_checks(tmp_path: Path) -> None:
    """The writer's own output passes the same checks (the property is not vacuous)."""
    batch = read_scenes(_write(tmp_path / "v.jsonl", VALID))
    assert_valid(batch)
    write_scenes(tmp_path / "again.jsonl", [batch], make_header(classes=batch.class_names))
    again = check_read(tmp_path / "again2.jsonl", (tmp_path / "again.jsonl").read_bytes())
    assert again is not None and again.n_nodes == batch.n_nodes == 12


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path
