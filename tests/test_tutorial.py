"""The README's tutorial paths, run as a user would copy them (fewer scenes, to keep the suite fast)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow  # seconds each: skipped by the contributors' loop, pytest -m 'not slow'

ROOT = Path(__file__).resolve().parents[1]


def kbrec(*args: str, cwd: Path) -> str:
    done = subprocess.run([sys.executable, "-m", "kbrec.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, f"kbrec {' '.join(args)}\n{done.stdout}\n{done.stderr}"
    return done.stdout + done.stderr


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("tutorial")


def test_the_ontology_engineer_adds_a_class_and_sees_it_recognised(work) -> None:
    shutil.copytree(ROOT / "ontologies", work / "my-ontologies")
    subprocess.run([sys.executable, str(ROOT / "examples" / "add_saucer.py"), "my-ontologies/tabletop.owl"], cwd=work,
                   check=True, capture_output=True)
    out = kbrec("validate", "my-ontologies/tabletop.owl", cwd=work)
    assert "OK" in out and "10 classes" in out
    assert "SaucerPlate ⊑ Tableware: occurs low" in kbrec("domain", "my-ontologies/tabletop.owl", cwd=work)
    kbrec("train", "my-ontologies/tabletop.owl", "-n", "400", "--seed", "0", "-o", "saucer.npz", cwd=work)
    kbrec("synth", "my-ontologies/tabletop.owl", "-n", "150", "--seed", "9", "-o", "test.jsonl", "-q", cwd=work)
    report = kbrec("eval", "saucer.npz", "--scenes", "test.jsonl", "--ontology", "my-ontologies/tabletop.owl", cwd=work)
    row = next(line.split() for line in report.splitlines() if line.startswith("SaucerPlate"))
    assert float(row[1]) > 50 and float(row[2]) > 50  # precision and recall of the new class


def test_the_robotics_engineer_recognises_a_cloud_and_a_detectors_boxes(work) -> None:
    kbrec("train", "tabletop", "-n", "300", "-o", "tabletop.npz", cwd=work)
    kbrec("render", "tabletop", "-o", "frame.ply", "--seed", "3", cwd=work)
    out = kbrec("recognize", "tabletop.npz", "--cloud", "frame.ply", "--store", "world", cwd=work)
    assert "wrote" in out and "objects into world" in out
    kbrec("segment", "frame.ply", "--domain", "tabletop", "-o", "boxes.jsonl", cwd=work)
    assert "scene frame:" in kbrec("recognize", "tabletop.npz", "--scenes", "boxes.jsonl", cwd=work)
    rows = kbrec("query", "--store", "world", "PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#> "
                 "SELECT ?a ?p WHERE { ?a a ?cls ; kbrec:recognitionProbability ?p ; kbrec:isOn ?table }",
                 "--bind", "cls=https://w3id.org/kbrec/ontologies/tabletop#Plate", "--format", "csv", cwd=work)
    assert rows.startswith("a,p") and "https://w3id.org/kbrec/world/default/robot/" in rows


def test_a_crf_trained_with_the_point_recognisers_confidences_recognises_a_cloud(work) -> None:
    kbrec("train", "tabletop", "--recognizer", "points", "-n", "8", "--views", "1", "-o", "points.npz", cwd=work)
    out = kbrec("train", "tabletop", "--local", "points.npz", "--bank-scenes", "3", "-n", "150", "-o", "conf.npz", cwd=work)
    assert "trained a CRF with local confidences" in out and "confidence bank:" in out
    kbrec("render", "tabletop", "-o", "table.ply", "--seed", "5", cwd=work)
    assert "scene table:" in kbrec("recognize", "conf.npz", "--cloud", "table.ply", "--local", "points.npz", cwd=work)


def test_the_ontology_engineer_fits_the_ontology_to_labelled_scenes(work) -> None:
    """The refine tutorial, on labelled synthetic scenes (the real file may be absent): refine with a report,
    validate, retrain on the refined ontology."""
    kbrec("synth", "home", "-n", "40", "--seed", "4", "-o", "labelled.jsonl", "-q", cwd=work)
    out = kbrec("refine", "home", "--scenes", "labelled.jsonl", "-o", "home-refined.owl", "--report", "refine-report/",
                cwd=work)
    assert "largest changes" in out and "catalog-v001.xml" in out
    assert (work / "refine-report" / "refinement.md").is_file() and (work / "refine-report" / "Wall.png").is_file()
    assert "OK" in kbrec("validate", "home-refined.owl", cwd=work)
    kbrec("train", "home-refined.owl", "-n", "60", "--seed", "0", "-o", "home-refined.npz", cwd=work)
    assert (work / "home-refined.npz").is_file()
