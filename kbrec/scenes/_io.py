"""The versioned scene file: JSON Lines (header line, then one scene per line), read as streamed batches.

Reading validates each scene against ``scene-file.schema.json`` and then checks what a schema cannot: finite
numbers, unique ids, known class labels, edges between existing objects, proper rotation matrices. Every problem
is reported with its path (``scenes[3].objects[7].centroid: expected 3 numbers``).
"""

from __future__ import annotations

import contextlib
import functools
import json
import math
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import fastjsonschema
import jsonschema
import numpy as np

from kbrec._atomic import atomic_write
from kbrec._errors import KbrecError
from kbrec.geometry import Primitives, Supports
from kbrec.scenes._batch import SceneBatch

__all__ = ["FORMAT", "VERSION", "SceneFileError", "ReadReport", "schema", "iter_scene_batches", "read_scenes",
           "read_header", "write_scenes", "scene_dicts", "make_header"]

FORMAT, VERSION = "kbrec-scenes", 1
COORDINATE_LIMIT = 1e6
"""Metres: a coordinate farther from the origin than this (1,000 km, as ``World.observe`` drops detections) is a
unit or typing slip, refused by the reader."""
_SCHEMA_PATH = Path(__file__).with_name("scene-file.schema.json")


class SceneFileError(KbrecError, ValueError):
    """A scene file cannot be read: each problem names the file and the path inside it."""

    def __init__(self, source: str, problems: list[str], *, skippable: bool = True) -> None:
        self.source, self.problems = source, list(problems)
        shown = "\n".join(f"  - {p}" for p in self.problems[:20])
        more = f"\n  ... and {len(self.problems) - 20} more" if len(self.problems) > 20 else ""
        hint = "\n(use --skip-invalid to skip bad scenes and report them)" if self.problems and skippable else ""
        super().__init__(f"{source}: {len(self.problems)} problem(s) in the scene file:\n{shown}{more}{hint}")


@dataclass
class ReadReport:
    """What a lenient read (``skip_invalid=True``) skipped, one message per scene."""

    skipped: list[str] = field(default_factory=list)
    scenes_read: int = 0


@functools.lru_cache(maxsize=1)
def schema() -> dict[str, Any]:
    """The JSON Schema of scene files (``kbrec/scenes/scene-file.schema.json``)."""
    return json.loads(_SCHEMA_PATH.read_text(encoding="utf-8"))


@functools.lru_cache(maxsize=4)
def _validators(part: str) -> tuple[Any, jsonschema.protocols.Validator]:
    sub = {"$schema": schema()["$schema"], "$defs": schema()["$defs"], "$ref": f"#/$defs/{part}"}
    return fastjsonschema.compile(sub), jsonschema.Draft202012Validator(sub)


def _path(prefix: str, parts: Iterable[Any]) -> str:
    out = prefix
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else f".{p}"
    return out


def _explain(error: jsonschema.ValidationError, prefix: str) -> list[str]:
    # A oneOf over geometries: report the branch the object asked for by its "type".
    if error.validator == "oneOf" and error.context and isinstance(error.instance, dict):
        kind = error.instance.get("type")
        branch = {"box": 0, "patch": 1}.get(kind) if isinstance(kind, str) else None  # "type" may be a list, or a dict
        if branch is not None:
            sub = [e for e in error.context if e.relative_schema_path and e.relative_schema_path[0] == branch]
            if sub:
                return [m for e in sub for m in _explain(e, prefix)]
    where = _path(prefix, error.absolute_path)
    expected = error.schema.get("x-expected") if isinstance(error.schema, dict) else None
    if error.validator == "required":
        return [f"{where}: {error.message}"]
    if error.validator in ("additionalProperties", "enum"):
        return [f"{where}: {error.message}"]
    return [f"{where}: {expected or error.message}"]


def _schema_problems(instance: Any, part: str, prefix: str) -> list[str]:
    fast, full = _validators(part)
    try:
        fast(instance)
        return []
    except fastjsonschema.JsonSchemaException:
        pass
    problems = [m for e in sorted(full.iter_errors(instance), key=lambda e: list(map(str, e.absolute_path))) for m in _explain(e, prefix)]
    return problems or [f"{prefix}: does not match the scene schema"]


def _finite(values: Any) -> bool:
    """True when every number in a (nested) list is a finite float; pure Python, as it runs once per object.

    JSON integers have no size limit: one beyond the float range (``1`` followed by 400 zeros) is not finite either.
    """
    if isinstance(values, float):
        return math.isfinite(values)
    if isinstance(values, int):
        return abs(values) <= sys.float_info.max
    return all(_finite(v) for v in values)


def _is_rotation(m: list[list[float]]) -> bool:
    """Columns orthonormal (to 1e-3) and determinant +1, for a 3x3 matrix given as rows."""
    cols = [[m[0][k], m[1][k], m[2][k]] for k in range(3)]
    for a in range(3):
        for b in range(a, 3):
            dot = sum(cols[a][r] * cols[b][r] for r in range(3))
            if abs(dot - (1.0 if a == b else 0.0)) > 1e-3:
                return False
    x, y, z = cols
    det = x[0] * (y[1] * z[2] - y[2] * z[1]) - x[1] * (y[0] * z[2] - y[2] * z[0]) + x[2] * (y[0] * z[1] - y[1] * z[0])
    return det > 0


class _ChunkBuilder:
    """Turns validated scene dictionaries into one SceneBatch."""

    def __init__(self, classes: list[str], dynamic: bool, resolve_label: Any, max_extent: float | None = None,
                 feature_map: Any = None) -> None:
        self.classes, self.dynamic, self.resolve_label = classes, dynamic, resolve_label
        self.max_extent = max_extent
        self.feature_map = feature_map
        self.reset()

    def reset(self) -> None:
        self.scene_ids: list[str] = []
        self.sizes: list[int] = []
        self.object_ids: list[str] = []
        self.labels: list[int] = []
        self.kinds: list[bool] = []
        self.centroid: list[list[float]] = []
        self.axes: list[np.ndarray] = []
        self.extents: list[list[float]] = []
        self.area: list[float] = []
        self.measured: list[dict[str, float]] = []
        self.confidence: list[list[float] | None] = []
        self.tracks: list[str] = []
        self.edges: list[list[int]] = []
        self.any_edges_missing = False
        self.support_centre: list[list[float]] = []
        self.support_polygon: list[list[list[float]]] = []
        self.metadata: list[dict[str, object]] = []

    def label_index(self, label: str | None, where: str, problems: list[str]) -> int:
        if label is None:
            return -1
        name = self.resolve_label(label)
        if name is None:  # a label map may say "ignore this label": the object stays, unlabelled
            return -1
        if name in self.classes:
            return self.classes.index(name)
        if self.dynamic:
            self.classes.append(name)
            return len(self.classes) - 1
        problems.append(f"{where}.label: unknown class {label!r}; known: {', '.join(self.classes)} "
                        "(map foreign labels with a label map, or skip such scenes with --skip-invalid)")
        return -1

    def add(self, scene: dict[str, Any], where: str) -> list[str]:
        """Check one schema-valid scene and append it; returns its problems (nothing is appended then)."""
        problems: list[str] = []
        ids: dict[str, int] = {}
        rows = []
        for k, obj in enumerate(scene["objects"]):
            at = f"{where}.objects[{k}]"
            if obj["id"] in ids:
                problems.append(f"{at}.id: duplicate object id {obj['id']!r} (also objects[{ids[obj['id']]}])")
            ids[obj["id"]] = k
            label = self.label_index(obj.get("label"), at, problems)
            geometry = _geometry(obj["geometry"], f"{at}.geometry", problems)
            _check_magnitudes(geometry[1], geometry[3], f"{at}.geometry", self.max_extent, problems)
            features = obj.get("features") or {}
            if self.feature_map is not None:
                features = self.feature_map.apply({k: v for k, v in features.items() if v is not None and _finite(v)})
            measured = {}
            for name, value in features.items():
                if value is None:
                    continue
                if not _finite(value):
                    shown = value if isinstance(value, float) else "an integer beyond the float range"
                    problems.append(f"{at}.features.{name}: {shown} is not a finite number (leave the feature out when unknown)")
                    continue
                measured[name] = float(value)
            conf = _confidence(obj.get("confidence"), self.classes, f"{at}.confidence", problems)
            rows.append((obj["id"], label, geometry, measured, conf, str(obj.get("track", ""))))
        edges = []
        if "edges" in scene:
            for e, (a, b) in enumerate(scene["edges"]):
                for end in (a, b):
                    if end not in ids:
                        problems.append(f"{where}.edges[{e}]: no object with id {end!r} in this scene")
                if a == b:
                    problems.append(f"{where}.edges[{e}]: an edge joins an object to itself ({a!r})")
                elif a in ids and b in ids:
                    edges.append(sorted((ids[a], ids[b])))
        support = scene.get("support")
        if support is not None:
            if not _finite(support["centroid"]) or not _finite(support["polygon"]):
                problems.append(f"{where}.support: NaN or infinite coordinates")
            elif max(abs(v) for v in [*support["centroid"], *(c for p in support["polygon"] for c in p)]) > COORDINATE_LIMIT:
                problems.append(f"{where}.support: a coordinate beyond {COORDINATE_LIMIT:g} m; give lengths in metres")
        if problems:
            return problems
        offset = len(self.object_ids)
        self.scene_ids.append(scene["id"])
        self.sizes.append(len(rows))
        for oid, label, (is_patch, c, ax, ext, area), measured, conf, track in rows:
            self.object_ids.append(oid)
            self.labels.append(label)
            self.kinds.append(is_patch)
            self.centroid.append(c)
            self.axes.append(ax)
            self.extents.append(ext)
            self.area.append(area)
            self.measured.append(measured)
            self.confidence.append(conf)
            self.tracks.append(track)
        if "edges" in scene:
            self.edges += [[offset + a, offset + b] for a, b in edges]
        else:
            self.any_edges_missing = True
        if support is not None:
            self.support_centre.append(list(map(float, support["centroid"])))
            self.support_polygon.append([list(map(float, p)) for p in _counter_clockwise(support["polygon"])])
        else:
            self.support_centre.append([math.nan] * 3)
            self.support_polygon.append([[math.nan, math.nan]] * 3)
        self.metadata.append(dict(scene.get("metadata") or {}))
        return []

    def build(self) -> SceneBatch:
        n = len(self.object_ids)
        names = sorted({k for m in self.measured for k in m})
        measured = {k: np.array([m.get(k, np.nan) for m in self.measured]) for k in names}
        confidence = None
        if any(c is not None for c in self.confidence):
            confidence = np.full((n, len(self.classes)), np.nan)
            for i, c in enumerate(self.confidence):
                if c is not None:
                    confidence[i, : len(c)] = c
        max_v = max((len(p) for p in self.support_polygon), default=3)
        polygon = np.array([p + [p[-1]] * (max_v - len(p)) for p in self.support_polygon], dtype=float).reshape(-1, max_v, 2)
        prims = Primitives(np.array(self.centroid, dtype=float).reshape(n, 3), np.array(self.axes, dtype=float).reshape(n, 3, 3),
                           np.array(self.extents, dtype=float).reshape(n, 3), np.array(self.kinds, dtype=bool),
                           np.array(self.area, dtype=float))
        batch = SceneBatch(
            scene_ids=np.array(self.scene_ids, dtype=str),
            node_ptr=np.concatenate([[0], np.cumsum(self.sizes)]).astype(np.int64),
            object_ids=np.array(self.object_ids, dtype=str), labels=np.array(self.labels, dtype=np.int64),
            primitives=prims, measured=measured, confidence=confidence, track_ids=np.array(self.tracks, dtype=str),
            supports=Supports(np.array(self.support_centre, dtype=float).reshape(-1, 3), polygon),
            edges=None if self.any_edges_missing else np.array(self.edges, dtype=np.int64).reshape(-1, 2),
            class_names=tuple(self.classes), metadata=tuple(self.metadata))
        self.reset()
        return batch


def _counter_clockwise(points: list[list[float]]) -> list[list[float]]:
    pts = np.asarray(points, dtype=float)
    x, y = pts[:, 0], pts[:, 1]
    with np.errstate(over="ignore", invalid="ignore"):  # coordinates near the float limit: keep the given order
        signed = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return points if signed >= 0 else points[::-1]


_IDENTITY = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


def _geometry(g: dict[str, Any], where: str, problems: list[str]) -> tuple[bool, list[float], Any, list[float], float]:
    if not all(_finite(v) for k, v in g.items() if k != "type"):
        problems.append(f"{where}: NaN or infinite coordinates")
        return False, [0.0] * 3, _IDENTITY, [0.0] * 3, math.nan
    centroid = list(map(float, g["centroid"]))
    if g["type"] == "box":
        if "rotation" in g:
            if not _is_rotation(g["rotation"]):
                problems.append(f"{where}.rotation: not a rotation matrix (columns must be orthonormal axes with determinant +1)")
            axes = g["rotation"]
        elif "yaw" in g:
            c, s = math.cos(g["yaw"]), math.sin(g["yaw"])
            axes = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
        else:
            axes = _IDENTITY
        return False, centroid, axes, list(map(float, g["extents"])), math.nan
    normal = np.asarray(g["normal"], dtype=float)
    scale = float(np.abs(normal).max())
    unit = normal / scale if scale > 0 else normal  # scaled first: the squares of a normal of 1e300 overflow
    if scale * np.linalg.norm(unit) < 1e-9:
        problems.append(f"{where}.normal: the zero vector is not a normal")
        return True, centroid, _IDENTITY, [0.0] * 3, math.nan
    normal = unit / np.linalg.norm(unit)
    # Coordinates near the float limit overflow in the sums below; the result is checked instead.
    with np.errstate(over="ignore", invalid="ignore"):
        if "polygon" in g and "extents" not in g:  # extents and axis, when given, say the patch's rectangle exactly
            pts = np.asarray(g["polygon"], dtype=float)
            flat = pts - pts.mean(axis=0)
            flat -= np.outer(flat @ normal, normal)
            try:
                _, _, vt = np.linalg.svd(flat, full_matrices=False)
            except np.linalg.LinAlgError:
                vt = np.full((3, 3), np.nan)
            u = _in_plane_axis(vt[0], normal)  # all points identical: any in-plane axis (extents 0)
            v = np.cross(normal, u)
            uv = np.stack([flat @ u, flat @ v], axis=1)
            extents = [float(np.ptp(uv[:, 0])), float(np.ptp(uv[:, 1]))]
            area = float(0.5 * abs(np.sum(uv[:, 0] * np.roll(uv[:, 1], -1) - np.roll(uv[:, 0], -1) * uv[:, 1])))
            area = float(g.get("area", area))
        else:
            u = _in_plane_axis(np.asarray(g.get("axis", [0.0, 0.0, 0.0]), dtype=float), normal)
            v = np.cross(normal, u)
            extents = list(map(float, g["extents"]))
            area = float(g.get("area", math.nan))
            if "polygon" in g and "area" not in g:
                pts = np.asarray(g["polygon"], dtype=float)
                xy = np.stack([(pts - pts.mean(axis=0)) @ u, (pts - pts.mean(axis=0)) @ v], axis=1)
                area = float(0.5 * abs(np.sum(xy[:, 0] * np.roll(xy[:, 1], -1) - np.roll(xy[:, 0], -1) * xy[:, 1])))
    axes = np.stack([u, v, normal], axis=1)
    if not (np.isfinite(axes).all() and math.isfinite(extents[0]) and math.isfinite(extents[1]) and not math.isinf(area)):
        problems.append(f"{where}.polygon: coordinates too large to derive the patch's axes, extents and area from "
                        "(give lengths in metres)")
        return True, centroid, _IDENTITY, [0.0] * 3, math.nan
    return True, centroid, axes, [extents[0], extents[1], 0.0], area


def _check_magnitudes(centroid: list[float], extents: list[float], where: str, max_extent: float | None,
                      problems: list[str]) -> None:
    """Finite but implausible numbers: a coordinate beyond ``COORDINATE_LIMIT``, an extent beyond ``max_extent``."""
    if any(math.isfinite(c) and abs(c) > COORDINATE_LIMIT for c in centroid):
        problems.append(f"{where}.centroid: {max(map(abs, centroid)):g} m from the origin, beyond {COORDINATE_LIMIT:g} m; "
                        "give lengths in metres")
    if max_extent is not None and any(math.isfinite(e) and e > max_extent for e in extents):
        problems.append(f"{where}: an extent of {max(extents):g} m, larger than the domain's largest plausible object "
                        f"({max_extent:g} m, kbrec:maximumValue in core.owl); give lengths in metres")


def _in_plane_axis(direction: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """``direction`` projected into the plane of unit ``normal`` and normalised; when that leaves (almost) nothing, the
    horizontal in-plane direction (or x for a horizontal plane). NaN in, NaN out."""
    axis = direction - normal * (direction @ normal)
    if not np.linalg.norm(axis) >= 1e-9:
        if not np.isfinite(axis).all():
            return axis
        axis = np.cross([0.0, 0.0, 1.0], normal)
        if np.linalg.norm(axis) < 1e-9:
            axis = np.array([1.0, 0.0, 0.0])
    return axis / np.linalg.norm(axis)


def _confidence(value: Any, classes: list[str], where: str, problems: list[str]) -> list[float] | None:
    if value is None:
        return None
    if isinstance(value, dict):
        unknown = [k for k in value if k not in classes]
        if unknown:
            problems.append(f"{where}: unknown class(es) {', '.join(map(repr, unknown))}; known: {', '.join(classes)}")
            return None
        raw = [value.get(c, 0.0) for c in classes]
    else:
        if len(value) != len(classes):
            problems.append(f"{where}: {len(value)} values for {len(classes)} classes (the header's 'classes' order)")
            return None
        raw = value
    if not _finite(raw):
        problems.append(f"{where}: NaN or infinite confidence")
        return None
    values = [float(v) for v in raw]
    if any(v < 0 for v in values):
        problems.append(f"{where}: a negative confidence ({min(values):g}); confidences are scores >= 0 per class")
        return None
    if not sum(values) > 0:
        problems.append(f"{where}: the confidences sum to 0, which says nothing; leave 'confidence' out when the "
                        "recogniser gave none")
        return None
    return values


def make_header(domain: str | None = None, classes: tuple[str, ...] | list[str] | None = None, **extra: object) -> dict[str, object]:
    """A scene-file header: format, version, optional domain and class list, and any extra fields (source, seed)."""
    header: dict[str, object] = {"format": FORMAT, "version": VERSION}
    if domain:
        header["domain"] = domain
    if classes is not None:
        header["classes"] = list(classes)
    header.update({k: v for k, v in extra.items() if v is not None})
    return header


_BOM = b"\xef\xbb\xbf"


def _decode(raw: bytes, path: Path, line: int) -> str:
    """One line (``line`` > 0) or the whole file (``line`` 0) as text: scene files are UTF-8."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        where = f"line {line}" if line else f"byte {exc.start + 1}"
        raise SceneFileError(str(path), [f"{where}: not UTF-8 text (byte 0x{raw[exc.start]:02x}); a scene file is JSON "
                                         "saved as UTF-8"]) from None


def _parse(text: str, path: Path, line: int) -> Any:
    """``json.loads`` with each way it fails as a SceneFileError naming the line (``line`` 0: the whole file)."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise SceneFileError(str(path), [f"line {line or exc.lineno}: not valid JSON ({exc.msg} at column {exc.colno}); "
                                         "the file may be truncated"]) from None
    except RecursionError:
        raise SceneFileError(str(path), [f"line {line or 1}: JSON nested too deeply to read (lists or objects thousands "
                                         "of levels inside each other)"]) from None


def _header_line(raw: bytes) -> dict[str, Any] | None:
    """The first line as a JSON Lines header, or None when it is not one (a single JSON document, or no JSON)."""
    try:
        head = json.loads(raw.removeprefix(_BOM).decode("utf-8"))
    except (ValueError, RecursionError):  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        return None
    return head if isinstance(head, dict) and "format" in head else None


@contextlib.contextmanager
def _open_records(path: Path) -> Iterator[tuple[dict[str, Any], Iterator[tuple[int, Any]]]]:
    """The header and an iterator of (line number, scene) for JSON Lines or a single JSON document; the file is
    closed when the block ends, however it ends."""
    with open(path, "rb") as fh:
        first = fh.readline()
        head = _header_line(first)
        if head is not None:
            def lines() -> Iterator[tuple[int, Any]]:
                for number, raw in enumerate(fh, start=2):
                    if raw.strip():
                        yield number, _parse(_decode(raw, path, number), path, number)
            yield head, lines()
            return
        rest = (first + fh.read()).removeprefix(_BOM)
    yield _whole_document(rest, path)


def _whole_document(rest: bytes, path: Path) -> tuple[dict[str, Any], Iterator[tuple[int, Any]]]:
    doc = _parse(_decode(rest, path, 0), path, 0)
    if not isinstance(doc, dict) or "header" not in doc or "scenes" not in doc:
        raise SceneFileError(str(path), ["expected JSON Lines whose first line is a header with \"format\": \"kbrec-scenes\", "
                                         "or one JSON object with \"header\" and \"scenes\""])
    scenes = doc["scenes"]
    if not isinstance(scenes, list):
        raise SceneFileError(str(path), ["scenes: expected a list of scenes"])
    return doc["header"], iter([(0, s) for s in scenes])


def iter_scene_batches(path: str | Path, *, classes: tuple[str, ...] | list[str] | None = None, chunk_size: int = 1000,
                       skip_invalid: bool = False, report: ReadReport | None = None,
                       resolve_label: Any = None, domain: Any = None, feature_map: Any = None) -> Iterator[SceneBatch]:
    """Stream a scene file as batches of at most ``chunk_size`` scenes.

    Parameters
    ----------
    classes : sequence of str, optional
        Class names labels must belong to (a domain's ``class_names``); default: the header's ``classes``, or the
        labels in order of first appearance.
    skip_invalid : bool, default=False
        Skip scenes with problems (recorded in ``report.skipped``) instead of raising.
    resolve_label : callable, optional
        Maps a label (name or IRI) to a class name, e.g. ``lambda l: domain.resolve_class(l).name``; returning None
        keeps the object unlabelled.
    domain : DomainModel, optional
        The domain the scenes are read for: a header naming another domain is refused, and object extents beyond
        the domain's largest plausible object (``domain.max_object_size``) are problems.
    feature_map : FeatureMap, optional
        Renames and rescales the objects' measured features (``load_feature_map``).

    Raises
    ------
    SceneFileError
        The file is not a scene file, names another domain, or a scene has problems and ``skip_invalid`` is False.
    """
    path = Path(path)
    if not path.is_file():
        raise SceneFileError(str(path), ["no such file"])
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size}")
    with _open_records(path) as (header, records):
        problems = _schema_problems(header, "header", "header")
        if problems:
            raise SceneFileError(str(path), problems, skippable=False)
        if domain is not None and header.get("domain") and domain.ontology_iri:
            if str(header["domain"]).rstrip("#/") != domain.ontology_iri.rstrip("#/"):
                raise SceneFileError(str(path), [f"header.domain: the scenes are of {header['domain']}, but the model or "
                                                 f"ontology is of {domain.ontology_iri}; give scenes of that domain, or "
                                                 "a model trained for theirs"], skippable=False)
        class_list = list(classes if classes is not None else header.get("classes", []))
        dynamic = classes is None and "classes" not in header

        def default_resolve(label: str) -> str:
            return label.rsplit("#", 1)[-1] if "#" in label else label

        builder = _ChunkBuilder(class_list, dynamic, resolve_label or default_resolve,
                                getattr(domain, "max_object_size", None), feature_map)
        report = report if report is not None else ReadReport()
        seen: set[str] = set()
        errors: list[str] = []
        for index, (line, scene) in enumerate(records):
            where = f"scenes[{index}]" + (f" (line {line})" if line else "")
            problems = _schema_problems(scene, "scene", f"scenes[{index}]")
            if not problems:
                if scene["id"] in seen:
                    problems = [f"scenes[{index}].id: duplicate scene id {scene['id']!r}"]
                else:
                    seen.add(scene["id"])
                    problems = builder.add(scene, f"scenes[{index}]")
            if problems:
                if skip_invalid:
                    report.skipped.append(f"{where}: " + "; ".join(problems))
                    continue
                errors += problems
                if len(errors) >= 50:
                    break
                continue
            report.scenes_read += 1
            if len(builder.scene_ids) >= chunk_size and not errors:
                yield builder.build()
        if errors:
            raise SceneFileError(str(path), errors)
        if builder.scene_ids:
            yield builder.build()


def read_header(path: str | Path) -> dict[str, Any]:
    """The header of a scene file (format, version, domain, classes, ...), validated."""
    path = Path(path)
    if not path.is_file():
        raise SceneFileError(str(path), ["no such file"])
    with open(path, "rb") as fh:
        header = _header_line(fh.readline())
    if header is None:
        with _open_records(path) as (header, _):  # a single JSON document: its "header" member
            pass
    problems = _schema_problems(header, "header", "header")
    if problems:
        raise SceneFileError(str(path), problems)
    return header


def read_scenes(path: str | Path, **kwargs: Any) -> SceneBatch:
    """Read a whole scene file into one SceneBatch (see ``iter_scene_batches`` for the options)."""
    batches = list(iter_scene_batches(path, **kwargs))
    if not batches:
        raise SceneFileError(str(path), ["the file holds no scenes (only a header)"], skippable=False)
    return SceneBatch.concatenate(batches)


def _round(values: np.ndarray) -> list[Any]:
    return np.round(values, 6).tolist()


def scene_dicts(batch: SceneBatch) -> Iterator[dict[str, Any]]:
    """The scenes of a batch as dictionaries of the file format."""
    p = batch.primitives
    centroid, extents, axes = _round(p.centroid), _round(p.extents), _round(p.axes)
    area = p.area
    by_scene_edges: dict[int, list[list[str]]] = {}
    if batch.edges is not None and len(batch.edges):
        scene_of = batch.scene_of[batch.edges[:, 0]]
        for s, (a, b) in zip(scene_of.tolist(), batch.edges.tolist()):
            by_scene_edges.setdefault(s, []).append([str(batch.object_ids[a]), str(batch.object_ids[b])])
    measured = {k: v for k, v in batch.measured.items()}
    present = batch.supports.present
    for s in range(batch.n_scenes):
        objects = []
        for i in range(int(batch.node_ptr[s]), int(batch.node_ptr[s + 1])):
            if p.is_patch[i]:
                ax = p.axes[i]
                geometry: dict[str, Any] = {"type": "patch", "centroid": centroid[i], "normal": _round(ax[:, 2]),
                                            "axis": _round(ax[:, 0]), "extents": extents[i][:2]}
                if math.isfinite(area[i]):
                    geometry["area"] = round(float(area[i]), 6)
            else:
                geometry = {"type": "box", "centroid": centroid[i], "extents": extents[i], "rotation": axes[i]}
            obj: dict[str, Any] = {"id": str(batch.object_ids[i])}
            if batch.labels[i] >= 0:
                obj["label"] = batch.class_names[batch.labels[i]]
            obj["geometry"] = geometry
            feats = {k: round(float(v[i]), 6) for k, v in measured.items() if math.isfinite(v[i])}
            if feats:
                obj["features"] = feats
            if batch.confidence is not None and np.all(np.isfinite(batch.confidence[i])):
                obj["confidence"] = _round(batch.confidence[i])
            if batch.track_ids[i]:
                obj["track"] = str(batch.track_ids[i])
            objects.append(obj)
        scene: dict[str, Any] = {"id": str(batch.scene_ids[s]), "objects": objects}
        if batch.edges is not None:
            scene["edges"] = by_scene_edges.get(s, [])
        if present[s]:
            poly = batch.supports.polygon[s]
            keep = [0] + [k for k in range(1, len(poly)) if not np.allclose(poly[k], poly[k - 1])]
            scene["support"] = {"centroid": _round(batch.supports.centre[s]), "polygon": _round(poly[keep])}
        if batch.metadata and batch.metadata[s]:
            scene["metadata"] = batch.metadata[s]
        yield scene


def write_scene_dicts(path: str | Path, scenes: Iterable[dict[str, Any]], header: dict[str, object]) -> int:
    """Write scene dictionaries as a JSON Lines scene file, atomically (temporary file, then rename). Returns the count."""
    path = Path(path)
    problems = _schema_problems(header, "header", "header")
    if problems:
        raise ValueError("invalid scene-file header: " + "; ".join(problems))
    count = 0
    with atomic_write(path, "w", encoding="utf-8") as fh:
        fh.write(json.dumps(header, separators=(",", ":")) + "\n")
        for scene in scenes:
            fh.write(json.dumps(scene, separators=(",", ":"), allow_nan=False) + "\n")
            count += 1
    return count


def write_scenes(path: str | Path, batches: Iterable[SceneBatch], header: dict[str, object]) -> int:
    """Write batches as a JSON Lines scene file, atomically (temporary file, then rename). Returns the scene count."""
    return write_scene_dicts(path, (scene for batch in batches for scene in scene_dicts(batch)), header)
