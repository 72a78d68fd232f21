"""The shortened demo end to end: every artefact of the report exists and is valid, and the knowledge base's answer
about incomplete place settings matches the simulated table's own geometry."""

from __future__ import annotations

import json
import subprocess
import sys

import jsonschema
import matplotlib.image
import numpy as np
import pytest
from rdflib import Graph

from kbrec import load_domain
from kbrec._random import check_random_state
from kbrec.demo import REPORT_SCHEMA, run_demo
from kbrec.synth import SceneGenerator, relation_holds

from .conftest import requires_java

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("demo")
    lines: list[str] = []
    assert run_demo("tabletop", report=folder, stops=4, quick=True, out=lines.append) == 0
    return folder, "\n".join(lines), json.loads((folder / "report.json").read_text())


def test_the_story_is_told_frame_by_frame(report) -> None:
    _, text, data = report
    for step in range(1, 6):
        assert f"[{step}/5]" in text
    assert text.count("out-of-view anchors as context") == 4 == len(data["frames"])
    assert "local recogniser alone" in text and "full system" in text


def test_the_report_validates_and_its_files_are_what_they_claim(report) -> None:
    folder, _, data = report
    jsonschema.validate(data, json.loads(REPORT_SCHEMA.read_text()))
    pngs = [name for name in data["files"] if name.endswith(".png")]
    assert {"confusion.png", "local/confusion.png"} <= set(pngs) and any(n.startswith("frame-") for n in pngs)
    for name in pngs:
        image = matplotlib.image.imread(folder / name)
        assert image.ndim == 3 and image.shape[0] > 200 and image.std() > 0.01  # decodes, and is not blank
    owl = Graph().parse(folder / "world.owl", format="xml")
    assert len(owl) > 100
    assert (folder / "queries" / "incomplete-place-settings.rq").read_text().lstrip().startswith("#")
    assert 0.0 <= data["accuracy"]["local"] <= 1.0 and 0.0 <= data["accuracy"]["full"] <= 1.0


def test_the_answer_names_the_settings_the_simulation_left_incomplete(report) -> None:
    """The truth side of the report, recomputed straight from the simulated table's geometry (no store, no SPARQL)."""
    _, _, data = report
    domain = load_domain("tabletop")
    batch = SceneGenerator(domain, random_state=check_random_state(7)).sample(1)  # the story's table (seed 7)
    names = [domain.class_names[k] for k in batch.labels]
    ids = [str(i) for i in batch.object_ids]
    expected = []
    for j in (k for k, n in enumerate(names) if n == "Plate"):
        for cls, side, reverse, what in (("Fork", "left", "right", "a fork to its left"),
                                         ("Knife", "right", "left", "a knife to its right")):
            others = np.array([i for i, n in enumerate(names) if n == cls], dtype=np.int64)
            kw = dict(context_range=domain.context_range, contact_tolerance=domain.contact_tolerance)
            found = len(others) and (relation_holds(batch, others, np.full(len(others), j), np.full(len(others), side), **kw).any()
                                     or relation_holds(batch, np.full(len(others), j), others, np.full(len(others), reverse), **kw).any())
            if not found:
                expected.append({"object": ids[j], "lacks": what})
    truth = data["incomplete_place_settings"]["truth"]
    assert expected, "the story's table (seed 7) has an incomplete setting; a new seed must keep one"
    assert sorted(truth, key=str) == sorted(expected, key=str)
    assert data["incomplete_place_settings"]["python_agrees"]


def test_kbrec_query_on_the_demo_store_gives_the_reported_answer(report) -> None:
    folder, _, data = report
    done = subprocess.run([sys.executable, "-m", "kbrec.cli", "query", "--store", str(folder / "store"),
                           str(folder / "queries" / "incomplete-place-settings.rq"), "--format", "json"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    rows = json.loads(done.stdout)
    got = sorted((r["plate"].rsplit("/", 1)[1], r["lacks"]) for r in rows)
    assert got == sorted((r["anchor"], r["lacks"]) for r in data["incomplete_place_settings"]["sparql"])
    complete = subprocess.run([sys.executable, "-m", "kbrec.cli", "query", "--store", str(folder / "store"),
                               "PREFIX t: <https://w3id.org/kbrec/ontologies/tabletop#> SELECT ?plate WHERE "
                               "{ ?plate a t:CompletePlaceSetting }", "--format", "json"],
                              capture_output=True, text=True, timeout=120)  # the reasoner's entailments, stored
    assert complete.returncode == 0, complete.stderr
    if data["reasoner"]["reasoner"] is not None:
        assert (sorted(r["plate"].rsplit("/", 1)[1] for r in json.loads(complete.stdout))
                == data["reasoner"]["complete_place_settings"])


@requires_java
def test_the_exported_world_is_consistent_for_hermit(report) -> None:
    from kbrec.kb import check_consistency, load_ontology
    from kbrec._resources import shipped_ontology

    folder, _, data = report
    assert data["reasoner"]["consistent"] is True
    result = check_consistency(load_ontology(shipped_ontology("tabletop")), reasoner="hermit",
                               extra=Graph().parse(folder / "world.owl", format="xml"))
    assert result.consistent


def test_the_office_story_writes_its_report(tmp_path) -> None:
    lines: list[str] = []
    assert run_demo("office", report=tmp_path, stops=2, quick=True, reasoner="none", out=lines.append) == 0
    data = json.loads((tmp_path / "report.json").read_text())
    jsonschema.validate(data, json.loads(REPORT_SCHEMA.read_text()))
    assert len(data["frames"]) == 2 and (tmp_path / "room.png").stat().st_size > 10_000
    assert "incomplete_place_settings" not in data
