"""The scene file: round trips, streaming, and a clear error with a path for every kind of bad content."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kbrec import load_domain
from kbrec.scenes import ReadReport, SceneFileError, iter_scene_batches, make_header, read_scenes, schema, write_scenes
from kbrec.synth import generate_scenes

CLASSES = ("Mug", "Plate")


def box(oid: str = "a", label: str | None = "Mug", centroid=(0.0, 0.0, 0.8), extents=(0.1, 0.08, 0.1), **extra) -> dict:
    obj = {"id": oid, "geometry": {"type": "box", "centroid": list(centroid), "extents": list(extents)}, **extra}
    if label is not None:
        obj["label"] = label
    return obj


def write_jsonl(path: Path, scenes: list, header: dict | None = None) -> Path:
    lines = [json.dumps(header or make_header(classes=CLASSES))] + [json.dumps(s) for s in scenes]
    path.write_text("\n".join(lines) + "\n")
    return path


def problems(path: Path, **kwargs) -> str:
    with pytest.raises(SceneFileError) as info:
        read_scenes(path, **kwargs)
    return str(info.value)


@pytest.mark.parametrize("domain", ["office", "tabletop", "home"])
def test_round_trip_of_synthetic_scenes(tmp_path: Path, domain: str) -> None:
    model = load_domain(domain)
    batch = generate_scenes(model, 50, random_state=2)
    path = tmp_path / "s.jsonl"
    assert write_scenes(path, [batch], make_header(model.ontology_iri, model.class_names, source="synthetic", seed=2)) == 50
    again = read_scenes(path, classes=model.class_names)
    assert again.n_scenes == 50 and np.array_equal(again.labels, batch.labels)
    assert np.allclose(again.primitives.centroid, batch.primitives.centroid, atol=1e-6)
    assert np.allclose(again.primitives.extents, batch.primitives.extents, atol=1e-6)
    assert np.allclose(np.abs(again.primitives.axes[:, :, 2]), np.abs(batch.primitives.axes[:, :, 2]), atol=1e-5)
    assert np.array_equal(again.edges, batch.edges)
    assert np.array_equal(again.supports.present, batch.supports.present)
    for name, values in batch.measured.items():
        assert np.allclose(again.measured[name], values, atol=1e-6, equal_nan=True)


def test_streams_in_chunks(tmp_path: Path) -> None:
    office = load_domain("office")
    path = tmp_path / "s.jsonl"
    write_scenes(path, [generate_scenes(office, 1000, random_state=0)], make_header(classes=office.class_names))
    sizes = [b.n_scenes for b in iter_scene_batches(path, chunk_size=300)]
    assert sizes == [300, 300, 300, 100]


def test_single_json_document_and_dynamic_classes(tmp_path: Path) -> None:
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"header": {"format": "kbrec-scenes", "version": 1},
                                "scenes": [{"id": "s", "objects": [box("a", "Cup"), box("b", "https://example.org/x#Saucer"), box("c", None)]}]}))
    batch = read_scenes(path)
    assert batch.class_names == ("Cup", "Saucer") and batch.labels.tolist() == [0, 1, -1]
    assert batch.edges is None  # no edges given: the context range decides later


def test_patch_from_polygon(tmp_path: Path) -> None:
    polygon = [[0, 0, 0.7], [2, 0, 0.7], [2, 1, 0.7], [0, 1, 0.7]]
    obj = {"id": "t", "label": "Plate", "geometry": {"type": "patch", "centroid": [1, 0.5, 0.7], "normal": [0, 0, 2], "polygon": polygon}}
    batch = read_scenes(write_jsonl(tmp_path / "p.jsonl", [{"id": "s", "objects": [obj]}]))
    assert sorted(batch.primitives.extents[0]) == pytest.approx([0.0, 1.0, 2.0])
    assert batch.primitives.area[0] == pytest.approx(2.0)
    assert batch.primitives.is_patch[0]


def test_confidence_as_list_or_dict(tmp_path: Path) -> None:
    scenes = [{"id": "s", "objects": [box("a", confidence=[0.7, 0.3]), box("b", confidence={"Plate": 0.9})]}]
    batch = read_scenes(write_jsonl(tmp_path / "c.jsonl", scenes))
    assert batch.confidence.tolist() == [[0.7, 0.3], [0.0, 0.9]]


def test_schema_problem_has_its_path(tmp_path: Path) -> None:
    scenes = [{"id": "s0", "objects": [box()]}, {"id": "s1", "objects": [box("a"), box("b", centroid=[0.0, 1.0])]}]
    text = problems(write_jsonl(tmp_path / "bad.jsonl", scenes))
    assert "bad.jsonl" in text and "scenes[1].objects[1].geometry.centroid: expected 3 numbers" in text


def test_missing_fields(tmp_path: Path) -> None:
    text = problems(write_jsonl(tmp_path / "bad.jsonl", [{"id": "s", "objects": [{"id": "a", "label": "Mug"}]}]))
    assert "scenes[0].objects[0]: 'geometry' is a required property" in text
    text = problems(write_jsonl(tmp_path / "bad2.jsonl", [{"objects": []}]))
    assert "scenes[0]: 'id' is a required property" in text


@pytest.mark.parametrize("value", ["NaN", "Infinity"])
def test_nan_and_infinite_coordinates(tmp_path: Path, value: str) -> None:
    path = tmp_path / "nan.jsonl"
    write_jsonl(path, [{"id": "s", "objects": [box()]}])
    path.write_text(path.read_text().replace('"centroid": [0.0, 0.0, 0.8]', f'"centroid": [0.0, {value}, 0.8]'))
    assert "scenes[0].objects[0].geometry: NaN or infinite coordinates" in problems(path)


def test_duplicate_ids_unknown_labels_and_bad_edges(tmp_path: Path) -> None:
    scenes = [{"id": "s", "objects": [box("a"), box("a", "Plate")]},
              {"id": "s", "objects": [box("b")]},
              {"id": "t", "objects": [box("c", "Teapot")]},
              {"id": "u", "objects": [box("d")], "edges": [["d", "zz"]]}]
    text = problems(write_jsonl(tmp_path / "bad.jsonl", scenes))
    assert "scenes[0].objects[1].id: duplicate object id 'a'" in text
    assert "scenes[1].id: duplicate scene id 's'" in text
    assert "scenes[2].objects[0].label: unknown class 'Teapot'; known: Mug, Plate" in text
    assert "scenes[3].edges[0]: no object with id 'zz'" in text


def test_skip_invalid_reports_what_it_skipped(tmp_path: Path) -> None:
    scenes = [{"id": "s0", "objects": [box()]}, {"id": "s1", "objects": [box("x", "Teapot")]}, {"id": "s2", "objects": [box()]}]
    report = ReadReport()
    batch = read_scenes(write_jsonl(tmp_path / "mixed.jsonl", scenes), skip_invalid=True, report=report)
    assert batch.scene_ids.tolist() == ["s0", "s2"]
    assert len(report.skipped) == 1 and report.skipped[0].startswith("scenes[1] (line 3): scenes[1].objects[0].label: unknown class")


def test_truncated_file(tmp_path: Path) -> None:
    path = write_jsonl(tmp_path / "cut.jsonl", [{"id": "s0", "objects": [box()]}, {"id": "s1", "objects": [box()]}])
    text = path.read_text()
    path.write_text(text[: len(text) - 25])
    assert "line 3: not valid JSON" in problems(path) and "truncated" in problems(path)


def test_not_a_scene_file(tmp_path: Path) -> None:
    path = tmp_path / "x.json"
    path.write_text('{"hello": 1}')
    assert "expected JSON Lines whose first line is a header" in problems(path)
    assert "no such file" in problems(tmp_path / "missing.jsonl")
    bad_header = write_jsonl(tmp_path / "h.jsonl", [], header={"format": "kbrec-scenes", "version": 7})
    assert "header.version: expected version 1" in problems(bad_header)


def test_wrong_confidence_and_rotation(tmp_path: Path) -> None:
    skew = {"id": "r", "geometry": {"type": "box", "centroid": [0, 0, 0], "extents": [1, 1, 1], "rotation": [[1, 0, 0], [0, 2, 0], [0, 0, 1]]}}
    scenes = [{"id": "s", "objects": [box("a", confidence=[0.2, 0.3, 0.5]), box("b", confidence={"Cup": 1.0}), skew]}]
    text = problems(write_jsonl(tmp_path / "bad.jsonl", scenes))
    assert "scenes[0].objects[0].confidence: 3 values for 2 classes" in text
    assert "scenes[0].objects[1].confidence: unknown class(es) 'Cup'" in text
    assert "scenes[0].objects[2].geometry.rotation: not a rotation matrix" in text


def test_writing_is_atomic_and_refuses_nan(tmp_path: Path) -> None:
    office = load_domain("office")
    batch = generate_scenes(office, 5, random_state=0)
    path = tmp_path / "out.jsonl"
    write_scenes(path, [batch], make_header(classes=office.class_names))
    before = path.read_bytes()
    broken = batch.primitives.centroid.copy()
    broken[0, 0] = np.nan
    from dataclasses import replace
    bad = replace(batch, primitives=replace(batch.primitives, centroid=broken))
    with pytest.raises(ValueError):
        write_scenes(path, [bad], make_header(classes=office.class_names))
    assert path.read_bytes() == before and list(tmp_path.iterdir()) == [path]


def test_schema_file_is_valid_json_schema() -> None:
    import jsonschema

    jsonschema.Draft202012Validator.check_schema(schema())


def test_readme_example_reads(tmp_path: Path) -> None:
    readme = (Path(__file__).parents[2] / "README.md").read_text()
    block = readme.split("```json\n", 1)[1].split("```", 1)[0].strip().splitlines()
    header = json.loads(block[0].replace('"..."', '"Glass", "Knife", "MilkPot", "Mug", "Plate", "Spoon", "Vase"'))
    path = tmp_path / "readme.jsonl"
    path.write_text(json.dumps(header) + "\n" + json.dumps(json.loads(" ".join(block[1:]))) + "\n")
    batch = read_scenes(path, classes=tuple(header["classes"]))
    assert batch.n_nodes == 3 and batch.edges.tolist() == [[0, 1]] and batch.supports.present.all()
    assert batch.confidence[1, header["classes"].index("Fork")] == 0.6
