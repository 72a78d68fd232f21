"""render -> segment -> train --recognizer points -> recognize on the command line, and its errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from kbrec.cli import main
from kbrec.perception import read_cloud
from kbrec.scenes import read_scenes, schema

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("cli")


@pytest.fixture(scope="module")
def rendered(workdir):
    assert main(["render", "tabletop", "--seed", "4", "-o", str(workdir / "t.ply"), "--truth", str(workdir / "t.jsonl")]) == 0
    return workdir / "t.ply"


def test_render_writes_a_labelled_cloud_and_its_scene(rendered, workdir, capsys) -> None:
    cloud = read_cloud(rendered)
    truth = read_scenes(workdir / "t.jsonl")
    assert len(cloud) > 50_000 and cloud.colors is not None
    assert cloud.truth.max() < truth.n_nodes and (cloud.truth >= 0).any()


def test_segment_reports_quality_against_ground_truth(rendered, workdir, capsys) -> None:
    capsys.readouterr()
    assert main(["segment", str(rendered), "--domain", "tabletop", "-o", str(workdir / "s.jsonl")]) == 0
    out = capsys.readouterr().out
    assert "primitives (tabletop" in out and ") and a support surface" in out and "recovered as one primitive" in out
    scene = read_scenes(workdir / "s.jsonl")
    assert scene.n_nodes >= 5 and scene.supports.present[0]


def test_train_points_then_recognize_a_cloud(rendered, workdir, capsys) -> None:
    assert main(["train", "tabletop", "--recognizer", "points", "-n", "6", "--views", "2", "-o", str(workdir / "p.npz")]) == 0
    assert "model written to" in capsys.readouterr().out
    assert main(["train", "tabletop", "-n", "300", "-o", str(workdir / "crf.npz")]) == 0
    capsys.readouterr()
    out_file = workdir / "r.jsonl"
    assert main(["recognize", str(workdir / "crf.npz"), "--cloud", str(rendered), "--local", str(workdir / "p.npz"),
                 "-o", str(out_file)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("scene t:") and "p=" in out
    import jsonschema

    lines = out_file.read_text().splitlines()
    doc = {"header": json.loads(lines[0]), "scenes": [json.loads(x) for x in lines[1:]]}
    jsonschema.validate(doc, schema())
    for obj in doc["scenes"][0]["objects"]:
        assert obj["label"] in doc["header"]["classes"] if "unknown" not in obj else "label" not in obj
        assert abs(sum(obj["probabilities"].values()) - 1) < 1e-4
        assert len(obj["confidence"]) == len(doc["header"]["classes"])
    # Written back into a store, the objects answer SPARQL.
    assert main(["recognize", str(workdir / "crf.npz"), "--cloud", str(rendered), "--local", str(workdir / "p.npz"),
                 "--store", str(workdir / "kb"), "--robot", "waiter"]) == 0
    capsys.readouterr()
    from kbrec.writeback import WorldStore

    n = WorldStore(workdir / "kb").query("SELECT (COUNT(?a) AS ?n) WHERE { ?a a <https://w3id.org/kbrec/ontologies/core#Anchor> }")
    assert n[0]["n"] == len(doc["scenes"][0]["objects"])
    # A scene file of boxes (an external detector's output) goes through the same models.
    assert main(["recognize", str(workdir / "crf.npz"), "--scenes", str(workdir / "s.jsonl"), "--json"]) == 0
    scenes = json.loads(capsys.readouterr().out)
    assert scenes[0]["objects"] and all("probabilities" in o for o in scenes[0]["objects"])


@pytest.mark.parametrize("argv, message", [
    (["segment", "missing.ply", "-o", "x.jsonl"], "kbrec segment: missing.ply: no such point-cloud file"),
    (["segment", "MISSING", "--voxel-size", "-1", "-o", "x.jsonl"], "The 'voxel_size' segmentation parameter must be a positive number"),
    (["recognize", "nope.npz", "--cloud", "x.ply"], "kbrec recognize: nope.npz: no such model file"),
])
def test_bad_input_exits_2_and_says_why(argv, message, capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_a_millimetre_cloud_is_refused_with_the_fix(tmp_path, rendered, capsys) -> None:
    from kbrec.perception import Cloud, write_cloud

    cloud = read_cloud(rendered)
    write_cloud(tmp_path / "mm.ply", Cloud(cloud.points * 1000.0))
    assert main(["segment", str(tmp_path / "mm.ply"), "-o", str(tmp_path / "s.jsonl")]) == 2
    assert "m (scale=0.001, --scale 0.001)" in capsys.readouterr().err
    assert main(["segment", str(tmp_path / "mm.ply"), "--scale", "0.001", "-o", str(tmp_path / "s.jsonl")]) == 0
    assert np.isfinite(read_scenes(tmp_path / "s.jsonl").primitives.centroid).all()
