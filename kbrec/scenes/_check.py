"""What a scene file's contents must satisfy: the JSON Schema (``scene-file.schema.json``) and the rules a schema
cannot state, checked one object at a time (finite numbers, proper rotation matrices, usable patch normals,
coordinates within ``COORDINATE_LIMIT``, extents the domain finds plausible, confidences that are scores).

Every problem is reported with its path (``scenes[3].objects[7].centroid: expected 3 numbers``). Reading
(``_read``, through ``_chunks``) and writing (``_write``) both check here; this module imports neither.
"""

from __future__ import annotations

import functools
import json
import math
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import fastjsonschema
import jsonschema
import numpy as np

__all__ = ["COORDINATE_LIMIT", "FORMAT", "VERSION", "schema"]

FORMAT, VERSION = "kbrec-scenes", 1
COORDINATE_LIMIT = 1e6
"""Metres: a coordinate farther from the origin than this (1,000 km, as ``World.observe`` drops detections) is a
unit or typing slip, refused by the reader."""
_SCHEMA_PATH = Path(__file__).with_name("scene-file.schema.json")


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
