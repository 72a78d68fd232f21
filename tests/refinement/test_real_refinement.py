"""``kbrec refine home`` on the real Robot@Home development file (``../shared/data/robot-at-home/``): the refined
ontology validates clean and the report names the largest changes. Skipped, with the reason, where the data is
absent. (The grouped cross-validation with refinement, ``kbrec cv --refine``, takes 4 minutes: the README quotes it.)"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from kbrec import load_domain
from kbrec.cli import main

DATA = Path(__file__).resolve().parents[3] / "shared" / "data" / "robot-at-home" / "objects-dev.jsonl"
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not DATA.is_file(), reason=f"the real development data is not here ({DATA}); it is "
                                                            "read from ../shared/data, never copied into the repository")]


def test_refining_home_on_real_rooms_validates_and_reports(tmp_path, capsys) -> None:
    out = tmp_path / "refined.owl"
    assert main(["refine", "home", "--scenes", str(DATA), "-o", str(out), "--report", str(tmp_path / "report")]) == 0
    printed = capsys.readouterr().out
    assert printed.count(" samples; moved ") == 10  # the ten largest changes
    assert main(["validate", str(out)]) == 0, capsys.readouterr().out
    table = json.loads((tmp_path / "report" / "refinement.json").read_text())
    assert table["labelled_objects"] == 695 and len(table["typical_values"]) >= 100
    top = {(v["class"], v["property"]) for v in table["typical_values"][:3]}
    assert ("Wall", "hasPlanarity") in top  # the sensor's definition (an eigenvalue ratio): about 0.2, not 0.95
    wall = load_domain(out).typical_values_of("https://w3id.org/kbrec/ontologies/home#Wall")
    assert wall["https://w3id.org/kbrec/ontologies/core#hasPlanarity"].mean < 0.4
    # which classes stand together in real homes: a night table next to a pillow, a faucet next to a sink, far more
    # often than chance; a bottle next to a cushion far less
    refined = load_domain(out)
    a, names = refined.affinity_matrix(), refined.class_names
    assert a[names.index("NightTable"), names.index("Pillow")] > 1.0 and a[names.index("Faucet"), names.index("Sink")] > 1.0
    assert a[names.index("Bottle"), names.index("Cushion")] < -1.0
    assert any(row["first"] == "NightTable" and row["second"] == "Pillow" for row in table["neighbour_affinities"][:40])
