"""Reading the versioned scene file: JSON Lines (header line, then one scene per line) or a single JSON document
with ``header`` and ``scenes``, streamed as batches.

Each line is decoded and parsed as it is read, then checked (``_check``) and assembled (``_chunks``); a file that
cannot be read raises ``SceneFileError``, which names the file and each problem's path. Writing (``_write``) does
not import this module.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from kbrec._errors import KbrecError
from kbrec.scenes._batch import SceneBatch
from kbrec.scenes._check import _schema_problems
from kbrec.scenes._chunks import _ChunkBuilder

__all__ = ["ReadReport", "SceneFileError", "iter_scene_batches", "read_header", "read_scenes"]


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
