"""kbrec query over an on-disk store written by the API: formats, bindings, errors."""

from __future__ import annotations

import json

import pytest

from kbrec import load_domain
from kbrec.anchoring import Anchor
from kbrec.cli import main
from kbrec.writeback import WorldStore

Q = "PREFIX kbrec: <https://w3id.org/kbrec/ontologies/core#> SELECT ?a ?p WHERE { ?a a ?cls ; kbrec:recognitionProbability ?p } ORDER BY ?a"


@pytest.fixture(scope="module")
def store_dir(tmp_path_factory):
    domain = load_domain("tabletop")
    names = domain.class_names
    anchors = [Anchor.from_distribution(id=f"anchor-{i:06d}", distribution={n: (0.9 if n == names[i % 9] else 0.1 / 8) for n in names},
                                        centroid=(0.1 * i, 0.0, 0.76), extents=(0.2, 0.05, 0.02), last_seen=1.0, observations=2)
               for i in range(12)]
    path = tmp_path_factory.mktemp("kb") / "world"
    WorldStore(path).write(anchors, domain)
    return path


def test_query_formats_and_bindings(store_dir, capsys) -> None:
    plate = "https://w3id.org/kbrec/ontologies/tabletop#Plate"
    assert main(["query", "--store", str(store_dir), Q, "--bind", f"cls={plate}", "--format", "json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    index = load_domain("tabletop").class_names.index("Plate")
    assert len(rows) == 1 and rows[0]["a"].endswith(f"anchor-{index:06d}") and rows[0]["p"] == 0.9
    assert main(["query", "--store", str(store_dir), Q, "--bind", f"cls={plate}", "--format", "csv"]) == 0
    assert capsys.readouterr().out.splitlines()[0] == "a,p"
    assert main(["query", "--store", str(store_dir), Q, "--bind", f"cls={plate}"]) == 0
    assert f"anchor-{index:06d}" in capsys.readouterr().out


def test_query_from_a_file(store_dir, tmp_path, capsys) -> None:
    (tmp_path / "count.rq").write_text("SELECT (COUNT(*) AS ?n) WHERE { ?s ?p ?o }")
    assert main(["query", "--store", str(store_dir), str(tmp_path / "count.rq"), "--format", "json"]) == 0
    assert json.loads(capsys.readouterr().out)[0]["n"] > 100


@pytest.mark.parametrize("argv, message", [
    (["query", "--store", "nowhere", "SELECT * {}"], "nowhere: no store there"),
    (["query", "--store", "STORE", "SELEKT * {}"], "the query is not valid SPARQL"),
    (["query", "--store", "STORE", Q, "--bind", "cls"], "write NAME=VALUE"),
])
def test_query_errors_exit_2(argv, message, store_dir, capsys, tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    argv = [str(store_dir) if a == "STORE" else a for a in argv]
    assert main(argv) == 2
    assert message in capsys.readouterr().err
